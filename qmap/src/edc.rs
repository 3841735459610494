//! The Extended Double Cross (EDC): 20 qualitative states of a point C relative to
//! the oriented baseline A→B.
//!
//! In the AB frame (translate, rotate and scale so that A = (0,0) and B = (0,1)),
//! with dA = |C−A|, dB = |C−B| ("near" means ≤ 1, within one baseline):
//!
//! | state | band | side | distances |
//! |---|---|---|---|
//! | 1, 2 | y ≥ 1 | left, right | dB > 1 |
//! | 3, 4 | y ≥ 1 | left, right | dB ≤ 1 |
//! | 5 / 10 | 0.5 ≤ y < 1 | left / right | dA > 1, dB > 1 |
//! | 6 / 9 | 0.5 ≤ y < 1 | left / right | dA > 1, dB ≤ 1 |
//! | 7 / 8 | 0.5 ≤ y < 1 | left / right | dA ≤ 1, dB ≤ 1 |
//! | 11 / 16 | 0 ≤ y < 0.5 | left / right | dA > 1, dB > 1 |
//! | 12 / 15 | 0 ≤ y < 0.5 | left / right | dA ≤ 1, dB > 1 |
//! | 13 / 14 | 0 ≤ y < 0.5 | left / right | dA ≤ 1, dB ≤ 1 |
//! | 17, 18 | y < 0 | left, right | dA ≤ 1 |
//! | 19, 20 | y < 0 | left, right | dA > 1 |
//!
//! Tie rules: left means x < 0, so x = 0 counts as right; a boundary value of y belongs
//! to the band above it; a distance of exactly 1 is near. (In the band 0.5 ≤ y < 1,
//! dB ≤ dA, so dA ≤ 1 forces dB ≤ 1; in 0 ≤ y < 0.5, dA < dB: the table is complete.)

use crate::error::QmapError;
use serde::{Deserialize, Serialize};

/// Number of EDC states.
pub const NUM_STATES: usize = 20;

/// An EDC state, numbered 1..=20 as in the table of the module docs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub struct State(pub(crate) u8);

impl TryFrom<u8> for State {
    type Error = QmapError;
    fn try_from(k: u8) -> Result<State, QmapError> {
        State::new(k)
    }
}

impl From<State> for u8 {
    fn from(s: State) -> u8 {
        s.0
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Mirror map x → −x on state numbers (index = number − 1).
const MIRROR: [u8; NUM_STATES] = [
    2, 1, 4, 3, 10, 9, 8, 7, 6, 5, 16, 15, 14, 13, 12, 11, 18, 17, 20, 19,
];

impl State {
    /// The state with number `k` (1..=20).
    pub fn new(k: u8) -> Result<State, QmapError> {
        if (1..=NUM_STATES as u8).contains(&k) {
            Ok(State(k))
        } else {
            Err(QmapError::InvalidStateNumber(k))
        }
    }

    /// The state with 0-based index `i` (0..=19); index = number − 1.
    pub fn from_index(i: usize) -> Result<State, QmapError> {
        if i < NUM_STATES {
            Ok(State(i as u8 + 1))
        } else {
            Err(QmapError::InvalidStateIndex(i))
        }
    }

    /// The state number, 1..=20.
    pub fn number(self) -> u8 {
        self.0
    }

    /// The 0-based index, `number() - 1`.
    pub fn index(self) -> usize {
        self.0 as usize - 1
    }

    /// The state of the mirrored point (x → −x in the AB frame): 1↔2, 3↔4, 5↔10, 6↔9,
    /// 7↔8, 11↔16, 12↔15, 13↔14, 17↔18, 19↔20. (Exact away from x = 0, where the tie
    /// rule makes a point its own mirror.)
    pub fn mirror(self) -> State {
        State(MIRROR[self.index()])
    }

    /// The state of C in the BA frame (A and B swapped): s → 21 − s. (Exact away from
    /// the band boundaries, whose tie rule is not symmetric.)
    pub fn swap(self) -> State {
        State(21 - self.0)
    }

    /// Whether the state lies left of A→B (x < 0).
    pub fn is_left(self) -> bool {
        const LEFT: [bool; NUM_STATES] = [
            true, false, true, false, true, true, true, false, false, false, true, true, true,
            false, false, false, true, false, true, false,
        ];
        LEFT[self.index()]
    }

    /// All 20 states in order 1..=20.
    pub fn all() -> impl Iterator<Item = State> {
        (1..=NUM_STATES as u8).map(State)
    }
}

/// Classify a point already expressed in the AB frame (A = (0,0), B = (0,1)).
///
/// Follows the table and tie rules of the module docs. A NaN coordinate makes every
/// comparison false, which yields some state without panicking; call [`try_classify_frame`]
/// to reject non-finite input instead. The five comparisons (left of A→B, within the
/// unit distance of A and of B, and the band of y) index a 32-entry table built from the
/// rules, so the hot samplers classify without branches. O(1).
pub fn classify_frame(x: f64, y: f64) -> State {
    let dy = y - 1.0;
    let band = usize::from(y >= 0.0) + usize::from(y >= 0.5) + usize::from(y >= 1.0);
    let i = band << 3
        | usize::from(x < 0.0) << 2
        | usize::from(x * x + y * y <= 1.0) << 1
        | usize::from(x * x + dy * dy <= 1.0);
    State(STATE_TABLE[i])
}

/// [`classify_frame`]'s table: the state number for each outcome of its comparisons, at
/// `band·8 + left·4 + a_near·2 + b_near`.
const STATE_TABLE: [u8; 32] = {
    let mut t = [0u8; 32];
    let mut i = 0;
    while i < 32 {
        t[i] = state_of_tests(i >> 3, i & 4 != 0, i & 2 != 0, i & 1 != 0);
        i += 1;
    }
    t
};

/// The EDC state number from the outcome of the tests of a point in the AB frame: the
/// band of y (0: y < 0 or NaN, 1: 0 ≤ y < ½, 2: ½ ≤ y < 1, 3: y ≥ 1), whether it is left
/// of A→B (x < 0), and whether its distance to A and to B is at most |AB|.
const fn state_of_tests(band: usize, left: bool, a_near: bool, b_near: bool) -> u8 {
    match band {
        3 => match (b_near, left) {
            (false, true) => 1,
            (false, false) => 2,
            (true, true) => 3,
            (true, false) => 4,
        },
        2 => {
            let l = if a_near {
                7
            } else if b_near {
                6
            } else {
                5
            };
            if left { l } else { 15 - l }
        }
        1 => {
            let l = if a_near && b_near {
                13
            } else if a_near {
                12
            } else {
                11
            };
            if left { l } else { 27 - l }
        }
        _ => match (a_near, left) {
            (true, true) => 17,
            (true, false) => 18,
            (false, true) => 19,
            (false, false) => 20,
        },
    }
}

/// [`classify_frame`] that rejects NaN or infinite coordinates.
pub fn try_classify_frame(x: f64, y: f64) -> Result<State, QmapError> {
    if !x.is_finite() || !y.is_finite() {
        return Err(QmapError::NonFinite {
            field: "point in the AB frame".into(),
        });
    }
    Ok(classify_frame(x, y))
}

/// The similarity transform from world coordinates to the AB frame of a baseline A→B
/// (A ↦ (0,0), B ↦ (0,1), lengths divided by |AB|; left of A→B ↦ x < 0).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    a: [f64; 2],
    /// Unit vector along A→B (the frame's y axis) in world coordinates.
    u: [f64; 2],
    /// |AB| in world units.
    len: f64,
}

impl Frame {
    /// The AB frame of world points `a` and `b`.
    ///
    /// Errors: non-finite input, or A and B coincident to within a few ulps of their
    /// magnitude (`|AB| ≤ 16·ε·max(1, |a|∞, |b|∞)`), or |AB| overflowing.
    pub fn new(a: [f64; 2], b: [f64; 2]) -> Result<Frame, QmapError> {
        if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
            return Err(QmapError::NonFinite {
                field: "landmark A or B".into(),
            });
        }
        let dx = b[0] - a[0];
        let dy = b[1] - a[1];
        let len = dx.hypot(dy);
        if !len.is_finite() {
            return Err(QmapError::Degenerate(
                "baseline A→B is too long to represent".into(),
            ));
        }
        let scale = 1.0_f64
            .max(a[0].abs())
            .max(a[1].abs())
            .max(b[0].abs())
            .max(b[1].abs());
        if len <= 16.0 * f64::EPSILON * scale {
            return Err(QmapError::Degenerate("landmarks A and B coincide".into()));
        }
        Ok(Frame {
            a,
            u: [dx / len, dy / len],
            len,
        })
    }

    /// World point → AB frame. O(1). May be non-finite if `p` is so far away that the
    /// difference overflows.
    pub fn to_frame(&self, p: [f64; 2]) -> [f64; 2] {
        let dx = p[0] - self.a[0];
        let dy = p[1] - self.a[1];
        // x axis = u rotated by −90°: (u.y, −u.x)
        [
            (dx * self.u[1] - dy * self.u[0]) / self.len,
            (dx * self.u[0] + dy * self.u[1]) / self.len,
        ]
    }

    /// AB frame → world point (inverse of [`Frame::to_frame`]). O(1).
    pub fn from_frame(&self, q: [f64; 2]) -> [f64; 2] {
        let x = q[0] * self.len;
        let y = q[1] * self.len;
        [
            self.a[0] + x * self.u[1] + y * self.u[0],
            self.a[1] - x * self.u[0] + y * self.u[1],
        ]
    }

    /// Direction angle (radians, world, counter-clockwise from +x) → the same direction in
    /// the AB frame.
    pub fn angle_to_frame(&self, theta: f64) -> f64 {
        // The frame's y axis has world angle atan2(u.y, u.x); frame angle of the y axis is π/2.
        theta - self.u[1].atan2(self.u[0]) + std::f64::consts::FRAC_PI_2
    }

    /// Length of the baseline |AB| in world units.
    pub fn baseline(&self) -> f64 {
        self.len
    }
}

/// The EDC state of world point `c` relative to the baseline from `a` to `b`. O(1).
///
/// Errors: non-finite input, coincident A and B (see [`Frame::new`]), or a point so far
/// away that its frame coordinates overflow.
pub fn classify(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Result<State, QmapError> {
    if !c[0].is_finite() || !c[1].is_finite() {
        return Err(QmapError::NonFinite {
            field: "landmark C".into(),
        });
    }
    let f = Frame::new(a, b)?;
    let q = f.to_frame(c);
    try_classify_frame(q[0], q[1])
}

/// [`classify`] without the unit frame: C's frame coordinates are the cross and dot
/// products of AC with AB divided by |AB|², so no square root is taken. The hot loop of
/// the metric classifier ([`crate::qualmap::classify_gaussian`]) uses it. It gives the
/// states of [`classify`] except for a point within rounding of a state boundary, and
/// the same errors (non-finite input, A and B coincident to within
/// `16·ε·max(1, |a|∞, |b|∞)`, a baseline or frame coordinate that overflows). O(1).
pub fn classify_direct(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Result<State, QmapError> {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    let l2 = dx * dx + dy * dy;
    let scale = 1.0_f64
        .max(a[0].abs())
        .max(a[1].abs())
        .max(b[0].abs())
        .max(b[1].abs());
    let tiny = 16.0 * f64::EPSILON * scale;
    // Finite and well separated: the common case, one comparison each.
    if !(l2.is_finite() && l2 > tiny * tiny && c[0].is_finite() && c[1].is_finite()) {
        return classify(a, b, c);
    }
    let ux = c[0] - a[0];
    let uy = c[1] - a[1];
    let x = (ux * dy - uy * dx) / l2;
    let y = (ux * dx + uy * dy) / l2;
    try_classify_frame(x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_examples() {
        let cases: [((f64, f64), u8); 20] = [
            ((-1.0, 2.5), 1),
            ((1.0, 2.5), 2),
            ((-0.2, 1.2), 3),
            ((0.2, 1.2), 4),
            ((-1.5, 0.7), 5),
            ((-0.9, 0.9), 6),
            ((-0.3, 0.7), 7),
            ((0.3, 0.7), 8),
            ((0.9, 0.9), 9),
            ((1.5, 0.7), 10),
            ((-1.5, 0.2), 11),
            ((-0.9, 0.1), 12),
            ((-0.3, 0.3), 13),
            ((0.3, 0.3), 14),
            ((0.9, 0.1), 15),
            ((1.5, 0.2), 16),
            ((-0.3, -0.3), 17),
            ((0.3, -0.3), 18),
            ((-1.0, -1.0), 19),
            ((1.0, -1.0), 20),
        ];
        for ((x, y), k) in cases {
            assert_eq!(classify_frame(x, y).number(), k, "point ({x}, {y})");
        }
    }

    #[test]
    fn tie_rules() {
        assert_eq!(classify_frame(0.0, 2.5).number(), 2); // x = 0 is right
        assert_eq!(classify_frame(0.0, 2.0).number(), 4); // dB = 1 is near
        assert_eq!(classify_frame(-0.1, 1.0).number(), 3); // y = 1 belongs to top band
        assert_eq!(classify_frame(-1.0, 0.5).number(), 5); // y = 0.5 upper band; dA = dB > 1
        assert_eq!(classify_frame(-0.5, 0.5).number(), 7); // y = 0.5 upper band; near both
        assert_eq!(classify_frame(-0.5, 0.0).number(), 12); // y = 0 belongs to 0..0.5
        assert_eq!(classify_frame(-1.0, 0.0).number(), 12); // dA = 1 is near
        assert_eq!(classify_frame(0.0, 0.0).number(), 14); // A itself
        assert_eq!(classify_frame(0.0, 1.0).number(), 4); // B itself
    }

    #[test]
    fn nan_does_not_panic() {
        let _ = classify_frame(f64::NAN, 0.3);
        assert!(try_classify_frame(f64::NAN, 0.3).is_err());
        assert!(classify([0.0, 0.0], [0.0, 0.0], [1.0, 1.0]).is_err());
        assert!(classify([0.0, f64::INFINITY], [0.0, 1.0], [1.0, 1.0]).is_err());
        assert!(classify([-1e308, 0.0], [1e308, 0.0], [0.0, 1.0]).is_err());
    }

    #[test]
    fn frame_round_trip_and_orientation() {
        let f = Frame::new([1.0, 2.0], [3.0, 2.0]).unwrap();
        let q = f.to_frame([3.0, 2.0]);
        assert!((q[0]).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
        // left of A→B (east) is north
        assert!(f.to_frame([2.0, 3.0])[0] < 0.0);
        let p = [-0.7, 5.3];
        let r = f.from_frame(f.to_frame(p));
        assert!((r[0] - p[0]).abs() < 1e-12 && (r[1] - p[1]).abs() < 1e-12);
        assert!((f.angle_to_frame(0.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn state_ids() {
        assert!(State::new(0).is_err() && State::new(21).is_err());
        assert!(State::from_index(20).is_err());
        for s in State::all() {
            assert_eq!(State::from_index(s.index()).unwrap(), s);
            assert_eq!(s.mirror().mirror(), s);
            assert_eq!(s.swap().swap(), s);
            assert_ne!(s.is_left(), s.mirror().is_left());
        }
        assert_eq!(State::all().count(), NUM_STATES);
    }
}
