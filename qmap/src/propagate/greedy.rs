//! The seed's single best-first passes: [`greedy`] on distributions and [`decay`] on
//! scalar composition levels.
//!
//! Both share one scaffolding ([`best_first`]): observed variables are finished; every
//! factor holding at least one finished variable proposes a candidate (a score) for each
//! of its unfinished variables; the best candidate is committed and never revisited, and
//! only the factors touching the committed variable are re-scored. The queue is a binary
//! heap with lazy invalidation: each slot `factor·3 + position` remembers the score of its
//! latest candidate, and a popped candidate whose score no longer matches is stale.

use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use super::{Marginals, Model, isc_of, normalize};
use crate::error::QmapError;

/// Heap key of a candidate: score bits (non-negative f64 bits order like the values),
/// then the lowest variable, then the lowest slot `factor·3 + position` first.
#[inline]
fn cand_key(score: f64, var: u32, slot: u32) -> u128 {
    let sc = if score > 0.0 { score } else { 0.0 };
    ((sc.to_bits() as u128) << 64) | (((!var) as u128) << 32) | ((!slot) as u128)
}

#[inline]
fn cand_unpack(key: u128) -> (u64, usize, usize) {
    (
        (key >> 64) as u64,
        !((key >> 32) as u32) as usize,
        !(key as u32) as usize,
    )
}

/// A slot score that never matches a real one (scores are finite, ≥ 0).
const NO_SCORE: u64 = u64::MAX;

fn check_slots(model: &Model) -> Result<(), QmapError> {
    if model.factors.len() >= (u32::MAX / 3) as usize || model.num_vars() >= u32::MAX as usize {
        return Err(QmapError::InvalidModel(format!(
            "too many factors ({}) or variables ({}) for the candidate queue",
            model.factors.len(),
            model.num_vars()
        )));
    }
    Ok(())
}

/// What a best-first pass computes: the score of a candidate and what committing it does.
trait Pass {
    /// Score of the candidate that factor `f` proposes for its variable at `pos`, given
    /// the finished variables `done` (at least one variable of `f` is finished); `None`
    /// when it proposes nothing.
    fn score(&mut self, model: &Model, f: usize, pos: usize, done: &[bool]) -> Option<f64>;

    /// Commit the popped candidate of `slot` (score bits `bits`) to variable `v`, still
    /// unfinished in `done`; `false` skips it (the variable stays unfinished).
    fn commit(&mut self, model: &Model, v: usize, slot: usize, bits: u64, done: &[bool]) -> bool;

    /// The first candidates: every factor scored in index order ([`push_factor`] each).
    fn push_all(
        &mut self,
        model: &Model,
        done: &[bool],
        slot_score: &mut [u64],
        heap: &mut BinaryHeap<u128>,
    ) where
        Self: Sized,
    {
        for f in 0..model.factors.len() {
            push_factor(model, self, f, done, slot_score, heap);
        }
    }
}

/// The positions and variables of factor `f` that take a candidate: its unfinished
/// variables, when at least one of its variables is finished (else none). O(arity).
fn open_slots<'m>(
    model: &'m Model,
    f: usize,
    done: &'m [bool],
) -> impl Iterator<Item = (usize, u32)> + 'm {
    let vars = model.factors[f].vars();
    let any = vars.iter().any(|&v| done[v as usize]);
    vars.iter()
        .enumerate()
        .filter(move |&(_, &v)| any && !done[v as usize])
        .map(|(pos, &v)| (pos, v))
}

/// Re-score every unfinished variable of factor `f` (nothing when none of its variables
/// is finished).
fn push_factor(
    model: &Model,
    pass: &mut impl Pass,
    f: usize,
    done: &[bool],
    slot_score: &mut [u64],
    heap: &mut BinaryHeap<u128>,
) {
    for (pos, v) in open_slots(model, f, done) {
        let score = pass.score(model, f, pos, done);
        queue_candidate(f * 3 + pos, v, score, slot_score, heap);
    }
}

/// Queue the candidate of `slot` for variable `v` (its score, `None` when it proposes
/// nothing): the slot remembers the score and the heap gets its key. O(log heap).
fn queue_candidate(
    slot: usize,
    v: u32,
    score: Option<f64>,
    slot_score: &mut [u64],
    heap: &mut BinaryHeap<u128>,
) {
    match score {
        Some(score) => {
            let key = cand_key(score, v, slot as u32);
            slot_score[slot] = cand_unpack(key).0;
            heap.push(key);
        }
        None => slot_score[slot] = NO_SCORE,
    }
}

/// The shared best-first pass (see the module docs): commits candidates from the queue
/// until it is empty, marking committed variables in `done`; returns the commit order.
/// Ties go to the lowest variable index, then the lowest slot.
///
/// Complexity: each factor is re-scored at most once per finished variable it holds, so
/// `O(F·c + F log F)` with `c` the cost of one score.
fn best_first(
    model: &Model,
    pass: &mut impl Pass,
    done: &mut [bool],
) -> Result<Vec<usize>, QmapError> {
    check_slots(model)?;
    let (off, adj) = model.adjacency();
    let mut slot_score = vec![NO_SCORE; model.factors.len() * 3];
    let mut heap: BinaryHeap<u128> = BinaryHeap::new();
    pass.push_all(model, done, &mut slot_score, &mut heap);
    let mut order = Vec::new();
    while let Some(key) = heap.pop() {
        let (bits, v, slot) = cand_unpack(key);
        if done[v] || slot_score[slot] != bits {
            continue;
        }
        if !pass.commit(model, v, slot, bits, done) {
            continue;
        }
        done[v] = true;
        order.push(v);
        for &g in &adj[off[v]..off[v + 1]] {
            push_factor(model, pass, g as usize, done, &mut slot_score, &mut heap);
        }
    }
    Ok(order)
}

/// The greedy pass on distributions: a candidate is the normalised message of the factor
/// from its finished variables' marginals (unfinished ones uniform), scored by its ISC.
///
/// A candidate computed from two finished inputs (the dense `O(n³)` message) is kept
/// ([`Kept`]) until its slot is scored again, so that committing it copies it instead of
/// computing it a second time. The copy is the same message: a slot's inputs are
/// finished marginals, which never change, and a new finished input re-scores the slot.
struct Greedy {
    marg: Vec<Vec<f64>>,
    buf: Vec<f64>,
    kept: Kept,
}

/// The kept candidate messages of [`Greedy`], one after another.
struct Kept {
    /// Per slot `factor·3 + position`, the offset in `msgs` of its latest candidate
    /// (`NOT_KEPT` when its latest candidate was not kept).
    at: Vec<u32>,
    msgs: Vec<f64>,
}

/// A slot whose latest candidate is not kept.
const NOT_KEPT: u32 = u32::MAX;

impl Kept {
    /// Record the latest candidate of `slot`: its message when it is kept, else nothing
    /// (also when the offsets would no longer fit in u32). O(n).
    fn record(&mut self, slot: usize, message: Option<&[f64]>) {
        self.at[slot] = NOT_KEPT;
        if let Some(m) = message
            && self.msgs.len() + m.len() < NOT_KEPT as usize
        {
            self.at[slot] = self.msgs.len() as u32;
            self.msgs.extend_from_slice(m);
        }
    }

    /// The kept message of `slot` (`n` states), if its latest candidate was kept.
    fn get(&self, slot: usize, n: usize) -> Option<&[f64]> {
        let at = self.at[slot];
        (at != NOT_KEPT).then(|| &self.msgs[at as usize..at as usize + n])
    }
}

impl Greedy {
    /// Evaluate the candidate of `(f, pos)` into `buf`; its ISC, or `None` when the
    /// message is zero. Also returns the number of finished inputs it used.
    fn eval(&mut self, model: &Model, f: usize, pos: usize, done: &[bool]) -> (Option<f64>, usize) {
        greedy_candidate(&self.marg, model, f, pos, done, &mut self.buf)
    }
}

/// Whether a candidate message is kept for its commit: a non-zero one from two finished
/// inputs (the dense message; one from a single input is cheap to compute again).
fn worth_keeping(isc: Option<f64>, known: usize) -> bool {
    isc.is_some() && known >= 2
}

/// The greedy candidate of `(f, pos)` from the marginals `marg` into `buf` (see
/// [`Greedy`]): its ISC (`None` when the message is zero) and the number of finished
/// inputs it used. `O(n³)` with two finished inputs, `O(n²)` with one.
fn greedy_candidate(
    marg: &[Vec<f64>],
    model: &Model,
    f: usize,
    pos: usize,
    done: &[bool],
    buf: &mut [f64],
) -> (Option<f64>, usize) {
    let fac = &model.factors[f];
    let pot = &model.potentials[fac.potential as usize];
    let mut inputs: [Option<&[f64]>; 3] = [None, None, None];
    let mut known = 0;
    for (q, &v) in fac.vars().iter().enumerate() {
        if q != pos && done[v as usize] {
            inputs[q] = Some(&marg[v as usize]);
            known += 1;
        }
    }
    pot.message_unchecked(&inputs[..fac.arity as usize], pos, buf);
    let isc = (normalize(buf) > 0.0).then(|| isc_of(buf));
    (isc, known)
}

impl Pass for Greedy {
    fn score(&mut self, model: &Model, f: usize, pos: usize, done: &[bool]) -> Option<f64> {
        let (isc, known) = self.eval(model, f, pos, done);
        let kept = worth_keeping(isc, known).then_some(&self.buf[..]);
        self.kept.record(f * 3 + pos, kept);
        isc
    }

    /// The first candidates are independent of each other (they read only the finished
    /// variables' marginals), so they are computed in parallel, in chunks of factors, and
    /// then pushed and kept in factor order: the same queue and kept messages as the
    /// sequential loop, for any thread count.
    fn push_all(
        &mut self,
        model: &Model,
        done: &[bool],
        slot_score: &mut [u64],
        heap: &mut BinaryHeap<u128>,
    ) {
        use rayon::prelude::*;
        const CHUNK: usize = 256;
        let n = self.buf.len();
        let marg = &self.marg;
        // Per chunk: (slot, variable, score) of every candidate, and the kept messages in
        // the same order.
        type Scored = (Vec<(u32, u32, Option<f64>, bool)>, Vec<f64>);
        let parts: Vec<Scored> = (0..model.factors.len().div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut buf = vec![0.0; n];
                let mut out = Vec::new();
                let mut msgs = Vec::new();
                for f in c * CHUNK..((c + 1) * CHUNK).min(model.factors.len()) {
                    for (pos, v) in open_slots(model, f, done) {
                        let (isc, known) = greedy_candidate(marg, model, f, pos, done, &mut buf);
                        let keep = worth_keeping(isc, known);
                        if keep {
                            msgs.extend_from_slice(&buf);
                        }
                        out.push(((f * 3 + pos) as u32, v, isc, keep));
                    }
                }
                (out, msgs)
            })
            .collect();
        for (out, msgs) in parts {
            let mut at = 0;
            for (slot, v, isc, keep) in out {
                let slot = slot as usize;
                queue_candidate(slot, v, isc, slot_score, heap);
                self.kept.record(slot, keep.then(|| &msgs[at..at + n]));
                if keep {
                    at += n;
                }
            }
        }
    }

    fn commit(&mut self, model: &Model, v: usize, slot: usize, _bits: u64, done: &[bool]) -> bool {
        if let Some(m) = self.kept.get(slot, self.buf.len()) {
            self.marg[v].copy_from_slice(m);
            return true;
        }
        if self.eval(model, slot / 3, slot % 3, done).0.is_none() {
            return false;
        }
        self.marg[v].copy_from_slice(&self.buf);
        true
    }
}

/// The seed's greedy single pass (see the module docs).
///
/// Observed variables keep their priors; every other variable reached gets the committed
/// candidate; unreachable ones stay uniform. Ties in ISC go to the lowest variable index,
/// then the lowest factor index.
///
/// Complexity: each factor is re-evaluated at most once per finished variable it holds,
/// so `O(F·c + F log F)` with `c` the cost of one message (`O(nnz)` with two known
/// inputs, `O(n²)` with one).
pub fn greedy(model: &Model) -> Result<Marginals, QmapError> {
    let n = model.n;
    let nv = model.num_vars();
    let marg: Vec<Vec<f64>> = (0..nv)
        .map(|v| model.priors[v].clone().unwrap_or_else(|| model.uniform()))
        .collect();
    let mut done: Vec<bool> = model.priors.iter().map(|p| p.is_some()).collect();
    let mut pass = Greedy {
        marg,
        buf: vec![0.0; n],
        kept: Kept {
            at: vec![NOT_KEPT; model.factors.len() * 3],
            msgs: Vec::new(),
        },
    };
    let order = best_first(model, &mut pass, &mut done)?;
    Ok(Marginals {
        marginals: pass.marg,
        order,
        reached: done,
        iterations: 0,
        converged: true,
    })
}

/// Output of the decay model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecayLevels {
    /// Composition level per variable (0 where unreachable).
    pub level: Vec<f64>,
    /// Commit order of the unobserved variables reached.
    pub order: Vec<usize>,
}

/// The decay pass on scalars: a candidate's score is its composition level.
struct Decay {
    level: Vec<f64>,
    alpha: f64,
}

impl Pass for Decay {
    fn score(&mut self, model: &Model, f: usize, pos: usize, done: &[bool]) -> Option<f64> {
        let alpha = self.alpha;
        let fac = &model.factors[f];
        let mut known = [0.0; 2];
        let mut nk = 0;
        for (q, &v) in fac.vars().iter().enumerate() {
            if q != pos && done[v as usize] {
                known[nk] = self.level[v as usize];
                nk += 1;
            }
        }
        match nk {
            1 => Some((1.0 - alpha) * known[0]),
            2 => Some((1.0 - alpha * alpha) * 0.5 * (known[0] + known[1])),
            _ => None,
        }
    }

    fn commit(
        &mut self,
        _model: &Model,
        v: usize,
        _slot: usize,
        bits: u64,
        _done: &[bool],
    ) -> bool {
        self.level[v] = f64::from_bits(bits);
        true
    }
}

/// The seed's composition level ("decay model"): observed variables start at
/// `initial[v]` (normally their ISC); the greedy pass runs on scalars with
/// `CL = (1−α)·CL_known` when one other variable of the factor is finished and
/// `(1−α²)·(CL_1 + CL_2)/2` when both are (pairwise factors: `(1−α)·CL_other`).
/// The seed uses `α = 0.5`. Ties go to the lowest variable index.
///
/// `initial` must have one entry per variable (`None` = unobserved), each finite and
/// non-negative. Complexity `O(F log F)`.
pub fn decay(model: &Model, initial: &[Option<f64>], alpha: f64) -> Result<DecayLevels, QmapError> {
    let nv = model.num_vars();
    if initial.len() != nv {
        return Err(QmapError::InvalidModel(format!(
            "decay model needs {nv} initial levels, got {}",
            initial.len()
        )));
    }
    if !(0.0..=1.0).contains(&alpha) {
        return Err(QmapError::InvalidModel(format!(
            "decay factor alpha must be in [0, 1], got {alpha}"
        )));
    }
    if let Some(v) = initial
        .iter()
        .position(|x| x.is_some_and(|x| !x.is_finite() || x < 0.0))
    {
        return Err(QmapError::InvalidModel(format!(
            "initial level of variable {v} must be finite and non-negative"
        )));
    }
    let level: Vec<f64> = initial.iter().map(|x| x.unwrap_or(0.0)).collect();
    let mut done: Vec<bool> = initial.iter().map(|x| x.is_some()).collect();
    let mut pass = Decay { level, alpha };
    let order = best_first(model, &mut pass, &mut done)?;
    Ok(DecayLevels {
        level: pass.level,
        order,
    })
}
