//! Distributions over the 20 EDC states.

use crate::edc::{NUM_STATES, State};
use crate::error::QmapError;
use serde::{Deserialize, Serialize};

/// A probability distribution over the 20 EDC states (index 0 = state 1).
///
/// Invariant (kept by every constructor, including deserialisation): every entry is
/// finite and ≥ 0 and the entries sum to 1 (to rounding). Serialises as a plain JSON
/// array of 20 numbers; deserialising validates and normalises.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<f64>", into = "Vec<f64>")]
pub struct Dist {
    p: [f64; NUM_STATES],
}

impl TryFrom<Vec<f64>> for Dist {
    type Error = QmapError;
    fn try_from(v: Vec<f64>) -> Result<Dist, QmapError> {
        Dist::from_weights(&v)
    }
}

impl From<Dist> for Vec<f64> {
    fn from(d: Dist) -> Vec<f64> {
        d.p.to_vec()
    }
}

impl Default for Dist {
    fn default() -> Dist {
        Dist::uniform()
    }
}

/// ln 20, the entropy of the uniform distribution.
pub fn max_entropy() -> f64 {
    (NUM_STATES as f64).ln()
}

impl Dist {
    /// The uniform distribution (entropy ln 20, ISC 0).
    pub fn uniform() -> Dist {
        Dist {
            p: [1.0 / NUM_STATES as f64; NUM_STATES],
        }
    }

    /// All mass on one state (entropy 0, ISC 1).
    pub fn one_hot(s: State) -> Dist {
        let mut p = [0.0; NUM_STATES];
        p[s.index()] = 1.0;
        Dist { p }
    }

    /// Normalise non-negative weights (index 0 = state 1). O(20).
    ///
    /// Errors: length ≠ 20, a NaN/infinite or negative weight, or all weights zero.
    pub fn from_weights(w: &[f64]) -> Result<Dist, QmapError> {
        if w.len() != NUM_STATES {
            return Err(QmapError::WrongLength {
                what: "distribution".into(),
                expected: NUM_STATES,
                got: w.len(),
            });
        }
        let mut max = 0.0_f64;
        for (i, &v) in w.iter().enumerate() {
            if !v.is_finite() {
                return Err(QmapError::NonFinite {
                    field: format!("distribution weight {i}"),
                });
            }
            if v < 0.0 {
                return Err(QmapError::NegativeWeight { index: i, value: v });
            }
            max = max.max(v);
        }
        if max <= 0.0 {
            return Err(QmapError::ZeroMass("all 20 weights are zero".into()));
        }
        // Divide by the maximum first so the sum cannot overflow.
        let mut p = [0.0; NUM_STATES];
        let mut sum = 0.0;
        for (pi, &v) in p.iter_mut().zip(w) {
            *pi = v / max;
            sum += *pi;
        }
        for pi in p.iter_mut() {
            *pi /= sum;
        }
        Ok(Dist { p })
    }

    /// The 20 probabilities, index 0 = state 1.
    pub fn probs(&self) -> &[f64; NUM_STATES] {
        &self.p
    }

    /// Probability of state `s`.
    pub fn p(&self, s: State) -> f64 {
        self.p[s.index()]
    }

    /// Shannon entropy with the natural log (0·ln 0 = 0); uniform gives ln 20 ≈ 2.996. O(20).
    pub fn entropy(&self) -> f64 {
        let h: f64 = self
            .p
            .iter()
            .filter(|&&v| v > 0.0)
            .map(|&v| -v * v.ln())
            .sum();
        h.max(0.0)
    }

    /// Information score ISC = 1 − H / ln 20, clamped to [0, 1] (0 uniform, 1 certain).
    pub fn isc(&self) -> f64 {
        (1.0 - self.entropy() / max_entropy()).clamp(0.0, 1.0)
    }

    /// Total-variation distance `½·Σ|pᵢ − qᵢ|` to `other` (0 equal, 1 disjoint). O(20).
    pub fn total_variation(&self, other: &Dist) -> f64 {
        0.5 * self
            .p
            .iter()
            .zip(other.p.iter())
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
    }

    /// The most probable state; ties go to the lowest state number. O(20).
    pub fn argmax(&self) -> State {
        let mut best = 0;
        for i in 1..NUM_STATES {
            if self.p[i] > self.p[best] {
                best = i;
            }
        }
        State(best as u8 + 1)
    }

    /// Product fusion: p_i·q_i normalised (independent evidence). O(20).
    ///
    /// Errors: [`QmapError::ZeroMass`] when the two distributions share no state (the
    /// product is all zero, including by underflow) — reported, not hidden.
    pub fn fuse(&self, other: &Dist) -> Result<Dist, QmapError> {
        let mut w = [0.0; NUM_STATES];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = self.p[i] * other.p[i];
        }
        Dist::from_weights(&w).map_err(|_| {
            QmapError::ZeroMass("fusion of two distributions with disjoint support".into())
        })
    }

    /// Mixture `(1 − w)·self + w·other`, `w` clamped to [0, 1] (NaN counts as 0). O(20).
    pub fn mix(&self, other: &Dist, w: f64) -> Dist {
        let w = if w.is_nan() { 0.0 } else { w.clamp(0.0, 1.0) };
        let mut p = [0.0; NUM_STATES];
        for (i, pi) in p.iter_mut().enumerate() {
            *pi = (1.0 - w) * self.p[i] + w * other.p[i];
        }
        Dist::from_weights(&p).unwrap_or_else(|_| self.clone())
    }

    /// The distribution of the relabelled state `f(s)` (e.g. `State::mirror`,
    /// `State::swap`): mass of `s` moves to `f(s)`. O(20).
    pub fn map_states(&self, f: impl Fn(State) -> State) -> Dist {
        let mut p = [0.0; NUM_STATES];
        for s in State::all() {
            p[f(s).index()] += self.p[s.index()];
        }
        Dist { p }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_one_hot() {
        let u = Dist::uniform();
        assert!((u.entropy() - 20f64.ln()).abs() < 1e-12);
        assert!(u.isc().abs() < 1e-12);
        assert_eq!(u.argmax().number(), 1);
        let s = State::new(7).unwrap();
        let o = Dist::one_hot(s);
        assert_eq!(o.entropy(), 0.0);
        assert_eq!(o.isc(), 1.0);
        assert_eq!(o.argmax(), s);
    }

    #[test]
    fn from_weights_rejects_bad() {
        assert!(Dist::from_weights(&[1.0; 19]).is_err());
        let mut w = [1.0; 20];
        w[3] = f64::NAN;
        assert!(Dist::from_weights(&w).is_err());
        w[3] = -1.0;
        assert!(matches!(
            Dist::from_weights(&w),
            Err(QmapError::NegativeWeight { index: 3, .. })
        ));
        assert!(Dist::from_weights(&[0.0; 20]).is_err());
        let big = Dist::from_weights(&[1e308; 20]).unwrap();
        assert!((big.p(State::new(5).unwrap()) - 0.05).abs() < 1e-15);
    }

    #[test]
    fn fuse_reports_disjoint() {
        let a = Dist::one_hot(State::new(1).unwrap());
        let b = Dist::one_hot(State::new(2).unwrap());
        assert!(matches!(a.fuse(&b), Err(QmapError::ZeroMass(_))));
        let f = a.fuse(&Dist::uniform()).unwrap();
        assert_eq!(f, a);
    }

    #[test]
    fn serde_round_trip_validates() {
        let d = Dist::from_weights(&(1..=20).map(f64::from).collect::<Vec<_>>()).unwrap();
        let s = serde_json::to_string(&d).unwrap();
        assert!(s.starts_with('['));
        let back: Dist = serde_json::from_str(&s).unwrap();
        for (x, y) in back.probs().iter().zip(d.probs()) {
            assert!((x - y).abs() < 1e-15);
        }
        assert!(serde_json::from_str::<Dist>("[1,2,3]").is_err());
        assert!(serde_json::from_str::<Dist>(&format!("[-1{}]", ",1".repeat(19))).is_err());
    }

    #[test]
    fn map_states_mirror() {
        let d = Dist::from_weights(&(1..=20).map(f64::from).collect::<Vec<_>>()).unwrap();
        let m = d.map_states(State::mirror);
        assert_eq!(m.p(State::new(2).unwrap()), d.p(State::new(1).unwrap()));
        assert_eq!(m.map_states(State::mirror), d);
    }
}
