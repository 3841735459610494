//! The composition table `T[i][j][k] = P(AB:D = k | AB:C = i, BC:D = j)`.
//!
//! C is uniform in state `i` intersected with the box (AB frame: A = (0,0), B = (0,1)),
//! D is uniform in state `j` intersected with the box of the BC frame (B = (0,0),
//! C = (0,1)); D is mapped back to the AB frame by the similarity transform fixed by B
//! and C and classified there. The table is estimated by Monte Carlo: every pair `(i, j)`
//! draws its own samples from its own seeded `ChaCha8Rng` (so the result does not depend
//! on the thread count), pairs run in parallel with rayon, and, when the box is symmetric
//! in x, mirror symmetry is enforced by pooling the counts of `(i, j, k)` and
//! `(m(i), m(j), m(k))`. Counts are kept as integers, so the shipped table
//! (`data/compose_table.bin`, 7 bytes per non-zero) reproduces the estimate exactly.
//!
//! Composing two distributions: `P(t = k) = Σ_ij P1(i)·P2(j)·T[i][j][k]`, over the sparse
//! rows (zero inputs and zero entries skipped).

use std::sync::{Arc, OnceLock};

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dist::Dist;
use crate::edc::{NUM_STATES, State, classify_frame};
use crate::error::QmapError;
use crate::propagate::Potential;

const N: usize = NUM_STATES;

/// The default sampling box `[xmin, xmax, ymin, ymax]`, in baselines.
pub const DEFAULT_BOX: [f64; 4] = [-2.0, 2.0, -2.0, 3.0];

/// Parameters of [`CompositionTable::generate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableParams {
    /// Samples per `(i, j)` pair (before mirror pooling, which doubles them).
    pub samples: u32,
    /// Seed of the per-pair random streams.
    pub seed: u64,
    /// Sampling box `[xmin, xmax, ymin, ymax]` (in baselines of each frame).
    pub bbox: [f64; 4],
}

impl Default for TableParams {
    fn default() -> Self {
        TableParams {
            samples: 20_000,
            seed: 0,
            bbox: DEFAULT_BOX,
        }
    }
}

impl TableParams {
    /// Check every field: `samples` ≥ 1; `bbox` finite with `xmin < xmax`, `ymin < ymax`.
    /// `seed` is free. O(1).
    ///
    /// # Errors
    /// [`QmapError::InvalidParam`] / [`QmapError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), QmapError> {
        if self.samples == 0 {
            return Err(QmapError::param("samples", "must be at least 1"));
        }
        if let Some(i) = self.bbox.iter().position(|v| !v.is_finite()) {
            return Err(QmapError::NonFinite {
                field: format!("bbox[{i}]"),
            });
        }
        let b = self.bbox;
        if !(b[0] < b[1] && b[2] < b[3]) {
            return Err(QmapError::param(
                "bbox",
                "needs xmin < xmax and ymin < ymax",
            ));
        }
        Ok(())
    }
}

/// Rejection sampler of points uniform in one EDC state intersected with a box.
///
/// Proposals are drawn uniformly in the state's own bounding rectangle intersected with
/// the box and accepted when [`classify_frame`] returns the state; every state's
/// rectangle contains the whole state, so accepted points are exactly uniform. The
/// acceptance rate is at least about 1/3 in the default box.
#[derive(Debug, Clone, Copy)]
pub struct StateSampler {
    state: State,
    rect: [f64; 4],
}

/// Bounding rectangle `[xmin, xmax, ymin, ymax]` of each state in the AB frame.
fn state_rect(s: State) -> [f64; 4] {
    const INF: f64 = f64::INFINITY;
    let h = 0.75_f64.sqrt(); // √(1 − 0.5²)
    // left-side rectangles; right ones mirror x
    let left = |k: u8| -> [f64; 4] {
        match k {
            1 => [-INF, 0.0, 1.0, INF],
            3 => [-1.0, 0.0, 1.0, 2.0],
            5 => [-INF, 0.0, 0.5, 1.0],
            6 => [-1.0, 0.0, 0.5, 1.0],
            7 => [-h, 0.0, 0.5, 1.0],
            11 => [-INF, 0.0, 0.0, 0.5],
            12 => [-1.0, 0.0, 0.0, 0.5],
            13 => [-h, 0.0, 0.0, 0.5],
            17 => [-1.0, 0.0, -1.0, 0.0],
            _ => [-INF, 0.0, -INF, 0.0], // 19
        }
    };
    if s.is_left() {
        left(s.number())
    } else {
        let r = left(s.mirror().number());
        [-r[1], -r[0], r[2], r[3]]
    }
}

impl StateSampler {
    /// A sampler of state `s` inside `bbox = [xmin, xmax, ymin, ymax]`.
    ///
    /// Errors when the box is not finite and ordered, or the state's rectangle misses the
    /// box (the state has no area in it).
    pub fn new(s: State, bbox: [f64; 4]) -> Result<Self, QmapError> {
        check_box(bbox)?;
        let r = state_rect(s);
        let rect = [
            r[0].max(bbox[0]),
            r[1].min(bbox[1]),
            r[2].max(bbox[2]),
            r[3].min(bbox[3]),
        ];
        if !(rect[0] < rect[1] && rect[2] < rect[3]) {
            return Err(QmapError::Table(format!(
                "state {s} has no area inside the box {bbox:?}"
            )));
        }
        Ok(StateSampler { state: s, rect })
    }

    /// Draw one point; `None` after `max_tries` rejections (the state's area inside the
    /// box is negligible). Expected `O(1)` proposals.
    pub fn sample(&self, rng: &mut ChaCha8Rng, max_tries: u32) -> Option<[f64; 2]> {
        let [x0, x1, y0, y1] = self.rect;
        const SCALE: f64 = 1.0 / 4_294_967_296.0; // 2^-32
        for _ in 0..max_tries {
            // both coordinates from one 64-bit draw (32 bits each: a grid of 2^-32 of
            // the rectangle, far below any Monte Carlo error here)
            let r = rng.random::<u64>();
            let x = x0 + (x1 - x0) * ((r >> 32) as f64 * SCALE);
            let y = y0 + (y1 - y0) * ((r & 0xFFFF_FFFF) as f64 * SCALE);
            if classify_frame(x, y) == self.state {
                return Some([x, y]);
            }
        }
        None
    }
}

fn check_box(b: [f64; 4]) -> Result<(), QmapError> {
    if b.iter().any(|v| !v.is_finite()) || !(b[0] < b[1] && b[2] < b[3]) {
        return Err(QmapError::Table(format!(
            "box must be finite with xmin < xmax and ymin < ymax, got {b:?}"
        )));
    }
    Ok(())
}

/// Map a point `d` given in the BC frame (B = (0,0), C = (0,1)) to the AB frame, where
/// B = (0,1) and C = `c`. `O(1)`.
pub fn bc_to_ab(c: [f64; 2], d: [f64; 2]) -> [f64; 2] {
    // BC frame axes in AB coordinates: y' = C − B, x' = y' rotated by −90°
    let u = [c[0], c[1] - 1.0];
    [d[0] * u[1] + d[1] * u[0], 1.0 + d[1] * u[1] - d[0] * u[0]]
}

/// splitmix64: a well-mixed per-pair seed from the table seed.
fn mix_seed(seed: u64, pair: u64) -> u64 {
    let mut z = seed ^ pair.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Draw `samples` points per conditioning state `i` and per second state `j` and count
/// the outcome `f(c, d)`; shared by the composition and permutation tables.
/// Returns counts `[i][j][k]` flattened (`j` dimension `nj`).
pub(crate) fn sample_counts(
    params: &TableParams,
    nj: usize,
    salt: u64,
    outcome: impl Fn(State, [f64; 2], Option<[f64; 2]>) -> Option<State> + Sync,
) -> Result<Vec<u32>, QmapError> {
    check_box(params.bbox)?;
    if params.samples == 0 {
        return Err(QmapError::Table("samples must be at least 1".into()));
    }
    let samplers: Vec<StateSampler> = State::all()
        .map(|s| StateSampler::new(s, params.bbox))
        .collect::<Result<_, _>>()?;
    let pairs: Vec<(usize, usize)> = (0..N).flat_map(|i| (0..nj).map(move |j| (i, j))).collect();
    let rows: Vec<Result<[u32; N], QmapError>> = pairs
        .par_iter()
        .map(|&(i, j)| {
            let mut rng =
                ChaCha8Rng::seed_from_u64(mix_seed(params.seed ^ salt, (i * 64 + j) as u64));
            let mut counts = [0u32; N];
            let tries = 1_000_000;
            let fail = || {
                QmapError::Table(format!(
                    "state {} or {} has (almost) no area inside the box {:?}",
                    i + 1,
                    j + 1,
                    params.bbox
                ))
            };
            for _ in 0..params.samples {
                let c = samplers[i].sample(&mut rng, tries).ok_or_else(fail)?;
                let d = if nj == N {
                    Some(samplers[j].sample(&mut rng, tries).ok_or_else(fail)?)
                } else {
                    None
                };
                if let Some(k) = outcome(samplers[i].state, c, d) {
                    counts[k.index()] += 1;
                }
            }
            Ok(counts)
        })
        .collect();
    let mut out = vec![0u32; N * nj * N];
    for (r, &(i, j)) in rows.into_iter().zip(&pairs) {
        let r = r?;
        out[(i * nj + j) * N..(i * nj + j + 1) * N].copy_from_slice(&r);
    }
    Ok(out)
}

/// The composition table with its sparse rows (see the module docs).
#[derive(Debug, Clone)]
pub struct CompositionTable {
    bbox: [f64; 4],
    samples: u32,
    seed: u64,
    /// Pooled integer counts `[i][j][k]` (row sums = samples·(2 if mirrored)).
    counts: Vec<u32>,
    dense: Vec<f64>,
    row_ptr: Vec<u32>,
    row_k: Vec<u8>,
    row_v: Vec<f64>,
    potential: Arc<Potential>,
}

const MAGIC: &[u8; 8] = b"QMCT0001";

impl CompositionTable {
    /// Estimate the table by sampling (see the module docs). Deterministic in
    /// `params.seed`, independent of the thread count.
    ///
    /// Cost `O(400 · samples)` classifications, spread over the rayon pool.
    pub fn generate(params: &TableParams) -> Result<Self, QmapError> {
        params.validate()?;
        let raw = sample_counts(params, N, 0, |_, c, d| {
            let d = d?;
            let p = bc_to_ab(c, d);
            Some(classify_frame(p[0], p[1]))
        })?;
        let symmetric = params.bbox[0] == -params.bbox[1];
        let mut counts = raw.clone();
        if symmetric {
            for i in 0..N {
                for j in 0..N {
                    for k in 0..N {
                        let (mi, mj, mk) = (mirror_idx(i), mirror_idx(j), mirror_idx(k));
                        counts[(i * N + j) * N + k] =
                            raw[(i * N + j) * N + k] + raw[(mi * N + mj) * N + mk];
                    }
                }
            }
        }
        Self::from_counts(params.bbox, params.samples, params.seed, counts)
    }

    fn from_counts(
        bbox: [f64; 4],
        samples: u32,
        seed: u64,
        counts: Vec<u32>,
    ) -> Result<Self, QmapError> {
        if counts.len() != N * N * N {
            return Err(QmapError::Table(format!(
                "table needs {} counts, got {}",
                N * N * N,
                counts.len()
            )));
        }
        let mut dense = vec![0.0; N * N * N];
        let mut row_ptr = vec![0u32];
        let mut row_k = Vec::new();
        let mut row_v = Vec::new();
        for r in 0..N * N {
            let row = &counts[r * N..(r + 1) * N];
            let total: u64 = row.iter().map(|&c| c as u64).sum();
            if total == 0 {
                return Err(QmapError::Table(format!(
                    "row ({}, {}) has no samples",
                    r / N + 1,
                    r % N + 1
                )));
            }
            for (k, &c) in row.iter().enumerate() {
                if c > 0 {
                    let v = c as f64 / total as f64;
                    dense[r * N + k] = v;
                    row_k.push(k as u8);
                    row_v.push(v);
                }
            }
            row_ptr.push(row_k.len() as u32);
        }
        let potential = Arc::new(Potential::new(N, 3, dense.clone())?);
        Ok(CompositionTable {
            bbox,
            samples,
            seed,
            counts,
            dense,
            row_ptr,
            row_k,
            row_v,
            potential,
        })
    }

    /// The compact binary form: magic, samples, seed, box, number of non-zeros, then
    /// `(i, j, k: u8, count: u32)` per non-zero, little-endian. `O(nnz)`.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(64 + 7 * self.row_k.len());
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&self.samples.to_le_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        for v in self.bbox {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let nz: Vec<usize> = (0..N * N * N).filter(|&f| self.counts[f] > 0).collect();
        b.extend_from_slice(&(nz.len() as u32).to_le_bytes());
        for f in nz {
            b.extend_from_slice(&[(f / (N * N)) as u8, ((f / N) % N) as u8, (f % N) as u8]);
            b.extend_from_slice(&self.counts[f].to_le_bytes());
        }
        b
    }

    /// Decode [`CompositionTable::to_bytes`]. `O(nnz)`.
    pub fn from_bytes(b: &[u8]) -> Result<Self, QmapError> {
        let bad = |what: &str| QmapError::Table(format!("cannot decode table: {what}"));
        let mut pos = 0usize;
        let mut take = |len: usize| -> Result<&[u8], QmapError> {
            let s = b.get(pos..pos + len).ok_or_else(|| bad("truncated"))?;
            pos += len;
            Ok(s)
        };
        if take(8)? != MAGIC {
            return Err(bad("wrong magic"));
        }
        let u32_of = |s: &[u8]| u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
        let samples = u32_of(take(4)?);
        let mut s8 = [0u8; 8];
        s8.copy_from_slice(take(8)?);
        let seed = u64::from_le_bytes(s8);
        let mut bbox = [0.0; 4];
        for v in bbox.iter_mut() {
            s8.copy_from_slice(take(8)?);
            *v = f64::from_le_bytes(s8);
        }
        let nnz = u32_of(take(4)?) as usize;
        let mut counts = vec![0u32; N * N * N];
        for _ in 0..nnz {
            let e = take(7)?;
            let (i, j, k) = (e[0] as usize, e[1] as usize, e[2] as usize);
            if i >= N || j >= N || k >= N {
                return Err(bad("state index out of range"));
            }
            counts[(i * N + j) * N + k] = u32_of(&e[3..7]);
        }
        Self::from_counts(bbox, samples, seed, counts)
    }

    /// `T[i][j][k]` for 0-based indices (0 when out of range).
    pub fn get(&self, i: usize, j: usize, k: usize) -> f64 {
        if i < N && j < N && k < N {
            self.dense[(i * N + j) * N + k]
        } else {
            0.0
        }
    }

    /// `T[i][j][·]` as a distribution.
    pub fn row(&self, i: State, j: State) -> Dist {
        let r = i.index() * N + j.index();
        Dist::from_weights(&self.dense[r * N..(r + 1) * N]).unwrap_or_default()
    }

    /// Dense values, `[i][j][k]` flattened row-major.
    pub fn dense(&self) -> &[f64] {
        &self.dense
    }

    /// Nested `T[i][j][k]` (for JSON output).
    pub fn nested(&self) -> Vec<Vec<Vec<f64>>> {
        (0..N)
            .map(|i| {
                (0..N)
                    .map(|j| self.dense[(i * N + j) * N..(i * N + j + 1) * N].to_vec())
                    .collect()
            })
            .collect()
    }

    /// Number of non-zero entries.
    pub fn nnz(&self) -> usize {
        self.row_k.len()
    }

    /// Sampling box.
    pub fn bbox(&self) -> [f64; 4] {
        self.bbox
    }

    /// Samples per pair used to estimate the table.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Seed used to estimate the table.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The table as a ternary [`Potential`] over (AB:C, BC:D, AB:D), shared.
    pub fn potential(&self) -> Arc<Potential> {
        Arc::clone(&self.potential)
    }

    /// Compose two distributions: `P(t = k) = Σ_ij P1(i)·P2(j)·T[i][j][k]`.
    /// `O(nnz)` at worst; zero inputs skip their rows.
    pub fn compose(&self, p1: &Dist, p2: &Dist) -> Dist {
        let out = self.compose_probs(p1.probs(), p2.probs());
        Dist::from_weights(&out).unwrap_or_default()
    }

    /// [`CompositionTable::compose`] on raw arrays (the result sums to Σp1·Σp2).
    pub fn compose_probs(&self, p1: &[f64; N], p2: &[f64; N]) -> [f64; N] {
        let mut out = [0.0; N];
        for (i, &a) in p1.iter().enumerate() {
            if a == 0.0 {
                continue;
            }
            for (j, &b) in p2.iter().enumerate() {
                let w = a * b;
                if w == 0.0 {
                    continue;
                }
                let r = i * N + j;
                let (lo, hi) = (self.row_ptr[r] as usize, self.row_ptr[r + 1] as usize);
                for (&k, &v) in self.row_k[lo..hi].iter().zip(&self.row_v[lo..hi]) {
                    out[k as usize] += w * v;
                }
            }
        }
        out
    }

    /// Largest total-variation distance `½Σ_k |T − U|` of any row to another table.
    /// `O(8000)`.
    pub fn max_tv(&self, other: &CompositionTable) -> f64 {
        (0..N * N)
            .map(|r| {
                0.5 * (0..N)
                    .map(|k| (self.dense[r * N + k] - other.dense[r * N + k]).abs())
                    .sum::<f64>()
            })
            .fold(0.0, f64::max)
    }

    /// Mean over the 400 rows of the total-variation distance `½Σ_k |T − U|` to another
    /// table. `O(8000)`.
    pub fn mean_tv(&self, other: &CompositionTable) -> f64 {
        let mut s = 0.0;
        for r in 0..N * N {
            s += 0.5
                * (0..N)
                    .map(|k| (self.dense[r * N + k] - other.dense[r * N + k]).abs())
                    .sum::<f64>();
        }
        s / (N * N) as f64
    }
}

fn mirror_idx(i: usize) -> usize {
    State::from_index(i)
        .map(|s| s.mirror().index())
        .unwrap_or(i)
}

static DEFAULT_BYTES: &[u8] = include_bytes!("../data/compose_table.bin");

/// The library's default table (decoded on first use from `data/compose_table.bin`).
///
/// Panics never: the shipped bytes are checked by the test suite; should they ever fail
/// to decode, this falls back to regenerating with [`TableParams::default`].
pub fn default_table() -> &'static CompositionTable {
    static TABLE: OnceLock<CompositionTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        CompositionTable::from_bytes(DEFAULT_BYTES).unwrap_or_else(|_| {
            CompositionTable::generate(&TableParams::default())
                .unwrap_or_else(|e| unreachable!("default table parameters are valid: {e}"))
        })
    })
}

/// Samples per `(i, j)` pair of the tables [`scaled_table`] generates.
pub const SCALED_SAMPLES: u32 = 4_000;

/// The sampling box of half-size `s` baselines: `[−s, s, −s, s + 1]` (the default box is
/// `s` = 2). `O(1)`.
pub fn scaled_box(s: f64) -> [f64; 4] {
    [-s, s, -s, s + 1.0]
}

/// The composition table for C and D uniform in the box [`scaled_box`]`(s)`: the shipped
/// table for `s` = 2, otherwise generated on first use ([`SCALED_SAMPLES`] per pair,
/// seed 0; about 3·10⁶ classifications) and kept for the life of the process (one table
/// per distinct `s`). Errors when `s` is not finite or not in `[1, 64]`. `O(1)` after the
/// first call for `s`.
pub fn scaled_table(s: f64) -> Result<&'static CompositionTable, QmapError> {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    if !(s.is_finite() && (1.0..=64.0).contains(&s)) {
        return Err(QmapError::param("table scale", "must be in [1, 64]"));
    }
    if scaled_box(s) == DEFAULT_BOX {
        return Ok(default_table());
    }
    static CACHE: OnceLock<Mutex<BTreeMap<u64, &'static CompositionTable>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(BTreeMap::new()));
    let mut c = cache
        .lock()
        .map_err(|_| QmapError::Table("table cache poisoned".into()))?;
    if let Some(t) = c.get(&s.to_bits()) {
        return Ok(t);
    }
    let t = CompositionTable::generate(&TableParams {
        samples: SCALED_SAMPLES,
        seed: 0,
        bbox: scaled_box(s),
    })?;
    let t: &'static CompositionTable = Box::leak(Box::new(t));
    c.insert(s.to_bits(), t);
    Ok(t)
}

/// The default table's decoding result (for tests and diagnostics).
pub fn decode_default() -> Result<CompositionTable, QmapError> {
    CompositionTable::from_bytes(DEFAULT_BYTES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_contain_their_states() {
        let step = 0.01;
        let mut y = -2.0;
        while y <= 3.0 {
            let mut x = -2.0;
            while x <= 2.0 {
                let s = classify_frame(x, y);
                let r = state_rect(s);
                assert!(
                    x >= r[0] && x <= r[1] && y >= r[2] && y <= r[3],
                    "({x}, {y}) in state {s} outside {r:?}"
                );
                x += step;
            }
            y += step;
        }
    }

    #[test]
    fn bc_frame_maps_b_and_c() {
        let c = [0.7, -0.4];
        assert_eq!(bc_to_ab(c, [0.0, 0.0]), [0.0, 1.0]);
        let p = bc_to_ab(c, [0.0, 1.0]);
        assert!((p[0] - c[0]).abs() < 1e-15 && (p[1] - c[1]).abs() < 1e-15);
        // left of B→C stays left: with C = (0, 2) (straight up), x' < 0 maps to x < 0
        let q = bc_to_ab([0.0, 2.0], [-1.0, 0.0]);
        assert!(q[0] < 0.0 && (q[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn shipped_table_decodes_and_round_trips() {
        let t = decode_default().unwrap();
        let again = CompositionTable::from_bytes(&t.to_bytes()).unwrap();
        assert_eq!(t.dense(), again.dense());
        assert!(t.nnz() > 1500 && t.nnz() < 3500, "nnz {}", t.nnz());
    }

    #[test]
    fn generation_is_deterministic() {
        let p = TableParams {
            samples: 50,
            seed: 3,
            bbox: DEFAULT_BOX,
        };
        let a = CompositionTable::generate(&p).unwrap();
        let b = CompositionTable::generate(&p).unwrap();
        assert_eq!(a.dense(), b.dense());
    }
}
