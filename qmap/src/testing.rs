//! Property-testing support (cargo feature `testing`): [`proptest`](mod@proptest) strategies for this
//! crate's types, and the laws of the EDC calculus as reusable checks, so that a user can
//! property-test their own composition table or triplet estimator.
//!
//! **Strategies.** [`arb_dist`] (dense, sparse and one-hot distributions), [`arb_state`],
//! [`arb_triple`] (three points in general position: C clear of every state boundary of
//! the AB frame, so that its state survives the rounding of a similarity transform),
//! [`arb_scene`] (a triple and camera poses that see it) and [`arb_triplet_graph`]
//! (landmarks, a random subset of their ordered triplets with every composition factor,
//! some of them observed).
//!
//! **Laws** (each returns `Err` with a message naming the offending entry):
//! * a composition table `T[i][j][k] = P(AB:D = k | AB:C = i, BC:D = j)` ([`ComposeTable`]):
//!   every row (i, j) is a distribution ([`check_row_sums`]); mirroring the plane maps
//!   every state by its mirror, so `T[m(i)][m(j)][m(k)] = T[i][j][k]`
//!   ([`check_mirror_symmetry`]); a concrete configuration C, D never lands on a zero
//!   entry ([`check_support`]); composing two one-hot distributions gives the row
//!   ([`check_one_hot_row`]);
//! * a triplet estimator (any function from views to a distribution): mirroring the world
//!   negates every azimuth and heading and must mirror the distribution; exchanging the
//!   labels A and B exchanges the azimuths φA, φB and must map every state s to 21 − s
//!   ([`check_estimator_symmetry`], within a total-variation tolerance for Monte-Carlo
//!   estimators).
//!
//! Nothing here changes any numerics of the library: it only reads its public API.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::compose::{CompositionTable, bc_to_ab};
use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, State, classify_frame};
use crate::estimate::View;
use crate::graph::{GraphParams, TripletGraph};
use proptest::prelude::*;

/// Strategy: a state 1..=20.
pub fn arb_state() -> impl Strategy<Value = State> {
    (0..NUM_STATES).prop_map(|i| State::from_index(i).expect("index below 20"))
}

/// Strategy: a distribution over the 20 states — dense positive weights, sparse weights
/// (each entry zero with probability ½, at least one positive) or one-hot.
pub fn arb_dist() -> impl Strategy<Value = Dist> {
    let dense = proptest::collection::vec(0.001..1.0f64, NUM_STATES)
        .prop_map(|w| Dist::from_weights(&w).expect("positive weights"));
    let sparse = (
        proptest::collection::vec(0.0..1.0f64, NUM_STATES),
        proptest::collection::vec(any::<bool>(), NUM_STATES),
        0..NUM_STATES,
    )
        .prop_map(|(w, keep, one)| {
            let w: Vec<f64> = (0..NUM_STATES)
                .map(|k| {
                    if keep[k] || k == one {
                        w[k] + 1e-3
                    } else {
                        0.0
                    }
                })
                .collect();
            Dist::from_weights(&w).expect("one positive weight")
        });
    prop_oneof![dense, sparse, arb_state().prop_map(Dist::one_hot)]
}

/// Distance in baselines from frame point `(x, y)` to the nearest boundary of the EDC
/// partition (the line x = 0, the lines y = 0, ½, 1, the unit circles around A and B).
pub fn boundary_distance(x: f64, y: f64) -> f64 {
    let da = (x * x + y * y).sqrt();
    let db = (x * x + (y - 1.0) * (y - 1.0)).sqrt();
    [
        x.abs(),
        y.abs(),
        (y - 0.5).abs(),
        (y - 1.0).abs(),
        (da - 1.0).abs(),
        (db - 1.0).abs(),
    ]
    .into_iter()
    .fold(f64::INFINITY, f64::min)
}

/// Strategy: world points A, B, C in general position inside the square of half-side
/// `extent`: |AB| ≥ `extent`/10 and C at least 10⁻³ baselines from every state boundary
/// of the AB frame (in particular not on the line AB).
pub fn arb_triple(extent: f64) -> impl Strategy<Value = [[f64; 2]; 3]> {
    let e = extent.abs().max(1e-9);
    proptest::collection::vec(-e..e, 6)
        .prop_map(|v| [[v[0], v[1]], [v[2], v[3]], [v[4], v[5]]])
        .prop_filter("A, B, C in general position", move |[a, b, c]| {
            let ab = (b[0] - a[0]).hypot(b[1] - a[1]);
            if !(ab >= e / 10.0) {
                return false;
            }
            Frame::new(*a, *b).is_ok_and(|f| {
                let q = f.to_frame(*c);
                boundary_distance(q[0], q[1]) > 1e-3
            })
        })
}

/// Strategy: a scene — A, B, C from [`arb_triple`] and `views` camera poses `[x, y, θ]`
/// in the same square, each at least `extent`/20 from every landmark and from the
/// previous camera (so every bearing and heading is defined).
pub fn arb_scene(
    extent: f64,
    views: usize,
) -> impl Strategy<Value = ([[f64; 2]; 3], Vec<[f64; 3]>)> {
    let e = extent.abs().max(1e-9);
    let poses = proptest::collection::vec(
        (-e..e, -e..e, -std::f64::consts::PI..std::f64::consts::PI),
        views,
    )
    .prop_map(|v| v.into_iter().map(|(x, y, t)| [x, y, t]).collect::<Vec<_>>());
    (arb_triple(extent), poses).prop_filter("cameras clear of landmarks", move |(l, p)| {
        let far = |q: &[f64; 3], x: [f64; 2]| (q[0] - x[0]).hypot(q[1] - x[1]) >= e / 20.0;
        p.iter().enumerate().all(|(i, q)| {
            l.iter().all(|&x| far(q, x)) && (i == 0 || far(q, [p[i - 1][0], p[i - 1][1]]))
        })
    })
}

/// Strategy: a triplet graph over `3..=max_landmarks` landmarks (ids 0..): each ordered
/// triplet of distinct landmarks is a node with probability ½, every composition factor
/// among the nodes is present ([`GraphParams::default`]), and each node is observed with
/// an [`arb_dist`] estimate with probability ¼.
pub fn arb_triplet_graph(max_landmarks: usize) -> impl Strategy<Value = TripletGraph> {
    let max = max_landmarks.max(3);
    (3..=max).prop_flat_map(|l| {
        let ids: Vec<[u32; 3]> = (0..l as u32)
            .flat_map(|a| (0..l as u32).flat_map(move |b| (0..l as u32).map(move |c| [a, b, c])))
            .filter(|[a, b, c]| a != b && a != c && b != c)
            .collect();
        let n = ids.len();
        (
            Just(ids),
            proptest::collection::vec(0u8..8, n),
            proptest::collection::vec(arb_dist(), n),
        )
            .prop_map(|(ids, pick, dists)| {
                let mut g = TripletGraph::new(GraphParams::default());
                for (k, id) in ids.iter().enumerate() {
                    if pick[k] < 4 {
                        g.add_node(*id).expect("distinct ids");
                        if pick[k] == 0 {
                            g.observe(*id, Some(dists[k].clone())).expect("a node");
                        }
                    }
                }
                g
            })
    })
}

/// A composition table the laws can check. Implemented for [`CompositionTable`].
pub trait ComposeTable {
    /// `T[i][j][k] = P(AB:D = k | AB:C = i, BC:D = j)` for state indices 0..20.
    fn entry(&self, i: usize, j: usize, k: usize) -> f64;
    /// `P(AB:D)` from `P(AB:C)` and `P(BC:D)`.
    fn compose(&self, p1: &Dist, p2: &Dist) -> Dist;
}

impl ComposeTable for CompositionTable {
    fn entry(&self, i: usize, j: usize, k: usize) -> f64 {
        self.get(i, j, k)
    }

    fn compose(&self, p1: &Dist, p2: &Dist) -> Dist {
        CompositionTable::compose(self, p1, p2)
    }
}

fn st(i: usize) -> State {
    State::from_index(i).expect("index below 20")
}

/// Every row (i, j) is a distribution: entries finite and ≥ 0, summing to 1 within `tol`.
/// O(20³).
pub fn check_row_sums(t: &impl ComposeTable, tol: f64) -> Result<(), String> {
    for i in 0..NUM_STATES {
        for j in 0..NUM_STATES {
            let mut s = 0.0;
            for k in 0..NUM_STATES {
                let v = t.entry(i, j, k);
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(format!("T[{}][{}][{}] = {v}", i + 1, j + 1, k + 1));
                }
                s += v;
            }
            if !((s - 1.0).abs() <= tol) {
                return Err(format!("row ({}, {}) sums to {s}", i + 1, j + 1));
            }
        }
    }
    Ok(())
}

/// Mirror symmetry `T[m(i)][m(j)][m(k)] = T[i][j][k]` within `tol` (m: the mirror map of
/// the states, x → −x). O(20³).
pub fn check_mirror_symmetry(t: &impl ComposeTable, tol: f64) -> Result<(), String> {
    for i in 0..NUM_STATES {
        for j in 0..NUM_STATES {
            for k in 0..NUM_STATES {
                let (mi, mj, mk) = (st(i).mirror(), st(j).mirror(), st(k).mirror());
                let (a, b) = (
                    t.entry(i, j, k),
                    t.entry(mi.index(), mj.index(), mk.index()),
                );
                if !((a - b).abs() <= tol) {
                    return Err(format!(
                        "T[{}][{}][{}] = {a} but T[{mi}][{mj}][{mk}] = {b}",
                        i + 1,
                        j + 1,
                        k + 1
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Support: for C at frame point `c` of AB and D at frame point `d` of BC (both clear of
/// their state boundaries by more than 10⁻⁹), the entry of the states they are in and the
/// state D lands in the AB frame is positive. Configurations outside the table's own box
/// are the table's business; callers draw `c`, `d` inside it. O(1).
pub fn check_support(t: &impl ComposeTable, c: [f64; 2], d: [f64; 2]) -> Result<(), String> {
    let i = classify_frame(c[0], c[1]);
    let j = classify_frame(d[0], d[1]);
    let p = bc_to_ab(c, d);
    let k = classify_frame(p[0], p[1]);
    let v = t.entry(i.index(), j.index(), k.index());
    if v > 0.0 {
        Ok(())
    } else {
        Err(format!(
            "T[{i}][{j}][{k}] = {v} for C = ({}, {}), D = ({}, {}) in the BC frame",
            c[0], c[1], d[0], d[1]
        ))
    }
}

/// One-hot row: composing one-hot distributions of states i and j gives row (i, j)
/// within `tol`. O(20²).
pub fn check_one_hot_row(
    t: &impl ComposeTable,
    i: State,
    j: State,
    tol: f64,
) -> Result<(), String> {
    let c = t.compose(&Dist::one_hot(i), &Dist::one_hot(j));
    for k in 0..NUM_STATES {
        let want = t.entry(i.index(), j.index(), k);
        if !((c.probs()[k] - want).abs() <= tol) {
            return Err(format!(
                "compose(one_hot({i}), one_hot({j}))[{}] = {} but T[{i}][{j}][{}] = {want}",
                k + 1,
                c.probs()[k],
                k + 1
            ));
        }
    }
    Ok(())
}

/// Total-variation distance ½Σ|pᵢ − qᵢ|.
fn tv(p: &Dist, q: &Dist) -> f64 {
    p.total_variation(q)
}

/// Mirror and swap symmetry of a triplet estimator `f` on `views`: the mirrored views
/// (every azimuth and heading negated) must give the mirrored distribution, and the
/// views with φA and φB exchanged the distribution with every state s mapped to 21 − s,
/// each within total-variation distance `tol`. An error of `f` fails the check.
/// Cost: three calls of `f`.
pub fn check_estimator_symmetry<E: std::fmt::Display>(
    f: impl Fn(&[View]) -> Result<Dist, E>,
    views: &[View],
    tol: f64,
) -> Result<(), String> {
    let base = f(views).map_err(|e| format!("estimator failed on the views: {e}"))?;
    let mirrored: Vec<View> = views
        .iter()
        .map(|v| View {
            a: -v.a,
            b: -v.b,
            c: -v.c,
            heading: v.heading.map(|h| -h),
            move_length: v.move_length,
            heading_sd: v.heading_sd,
        })
        .collect();
    let swapped: Vec<View> = views
        .iter()
        .map(|v| View {
            a: v.b,
            b: v.a,
            ..*v
        })
        .collect();
    for (name, vs, map) in [
        ("mirror", &mirrored, State::mirror as fn(State) -> State),
        ("swap", &swapped, State::swap as fn(State) -> State),
    ] {
        let got = f(vs).map_err(|e| format!("estimator failed on the {name}ed views: {e}"))?;
        let want = base.map_states(map);
        let d = tv(&got, &want);
        if !(d <= tol) {
            return Err(format!(
                "{name} symmetry: TV {d} > {tol} between the estimate of the {name}ed views {:?} and the {name}ed estimate {:?}",
                got.probs(),
                want.probs()
            ));
        }
    }
    Ok(())
}
