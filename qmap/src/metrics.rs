//! Scores of a distribution against a ground-truth state g (the seed's metrics).
//!
//! - DMSE = √Σᵢ(Pᵢ − [i = g])² (0 perfect, √(19/20) ≈ 0.975 for uniform, √2 worst);
//! - gmd = Σᵢ Pᵢ·‖cᵢ − c_g‖, cᵢ the centroid of state i inside the box x∈[−2,2],
//!   y∈[−2,3] (see [`crate::geometry`]); uniform gives ≈ 2.2 for g ∈ {1, 2, 19, 20};
//! - GT rating = rank of g when the states are sorted by decreasing probability
//!   (1 = most probable), with ties at g's probability shared: the rating is
//!   1 + #{i : Pᵢ > P_g} + #{i ≠ g : Pᵢ = P_g}/2, i.e. the expected rank under a
//!   uniformly random order of tied states (uniform gives 10.5);
//! - GT likelihood = P_g.
//!
//! Proper scores and calibration (the yardsticks of probability quality; median DMSE alone
//! rewards overconfidence, since a point mass on the MAP state scores 0 whenever it is
//! right):
//! - Brier = Σᵢ(Pᵢ − [i = g])² = DMSE² (uniform 0.95);
//! - log score = ln P_g, floored at ln 10⁻⁶ (uniform ln 0.05 ≈ −3.0);
//! - expected calibration error (ECE) over a set of estimates: bin every estimate by its
//!   top probability into 10 equal bins of [0, 1]; ECE = Σ_b (n_b/N)·|acc_b − conf_b|
//!   with conf_b the mean top probability and acc_b the fraction whose top state is the
//!   truth ([`Reliability`]).
//!
//! All per-estimate scores are O(20).

use crate::dist::Dist;
use crate::edc::State;
use crate::geometry::centroid;

/// DMSE = √Σ(Pᵢ − [i = g])².
pub fn dmse(d: &Dist, g: State) -> f64 {
    State::all()
        .map(|s| {
            let t = if s == g { 1.0 } else { 0.0 };
            (d.p(s) - t).powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// Geometric mean distance gmd = Σ Pᵢ·‖cᵢ − c_g‖ with box centroids (baselines).
pub fn gmd(d: &Dist, g: State) -> f64 {
    let cg = centroid(g);
    State::all()
        .map(|s| {
            let c = centroid(s);
            d.p(s) * (c[0] - cg[0]).hypot(c[1] - cg[1])
        })
        .sum()
}

/// GT rating: 1 + #{states more probable than g} + ½·#{other states exactly as probable}.
pub fn gt_rating(d: &Dist, g: State) -> f64 {
    let pg = d.p(g);
    let mut greater = 0usize;
    let mut ties = 0usize;
    for s in State::all() {
        if s == g {
            continue;
        }
        let p = d.p(s);
        if p > pg {
            greater += 1;
        } else if p == pg {
            ties += 1;
        }
    }
    1.0 + greater as f64 + 0.5 * ties as f64
}

/// GT likelihood: the probability given to the true state, P_g.
pub fn gt_likelihood(d: &Dist, g: State) -> f64 {
    d.p(g)
}

/// Brier score Σᵢ(Pᵢ − [i = g])² (0 perfect, 0.95 uniform, 2 worst).
pub fn brier(d: &Dist, g: State) -> f64 {
    dmse(d, g).powi(2)
}

/// Floor of the log score: ln P_g is taken at least ln 10⁻⁶.
pub const LOG_SCORE_FLOOR: f64 = 1e-6;

/// Log score ln max(P_g, 10⁻⁶) (0 perfect, ln 0.05 ≈ −3.0 uniform).
pub fn log_score(d: &Dist, g: State) -> f64 {
    d.p(g).max(LOG_SCORE_FLOOR).ln()
}

/// Number of bins of [`Reliability`].
pub const ECE_BINS: usize = 10;

/// Reliability diagram of the top probability: 10 equal bins of [0, 1] (the last closed),
/// each with the count, the summed top probability and the number of estimates whose top
/// state (ties to the lowest number) is the truth. O(20) per estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reliability {
    /// Estimates per bin.
    pub count: [usize; ECE_BINS],
    /// Σ of the top probabilities per bin.
    pub confidence: [f64; ECE_BINS],
    /// Estimates per bin whose top state is the truth.
    pub correct: [usize; ECE_BINS],
}

impl Reliability {
    /// An empty diagram.
    pub fn new() -> Reliability {
        Reliability::default()
    }

    /// Add one estimate against its true state.
    pub fn add(&mut self, d: &Dist, g: State) {
        let top = d.argmax();
        let p = d.p(top);
        let b = ((p * ECE_BINS as f64) as usize).min(ECE_BINS - 1);
        self.count[b] += 1;
        self.confidence[b] += p;
        if top == g {
            self.correct[b] += 1;
        }
    }

    /// Merge another diagram into this one.
    pub fn merge(&mut self, other: &Reliability) {
        for b in 0..ECE_BINS {
            self.count[b] += other.count[b];
            self.confidence[b] += other.confidence[b];
            self.correct[b] += other.correct[b];
        }
    }

    /// Estimates added.
    pub fn total(&self) -> usize {
        self.count.iter().sum()
    }

    /// ECE = Σ_b (n_b/N)·|acc_b − conf_b| (0 when empty).
    pub fn ece(&self) -> f64 {
        let n = self.total();
        if n == 0 {
            return 0.0;
        }
        (0..ECE_BINS)
            .filter(|&b| self.count[b] > 0)
            .map(|b| (self.correct[b] as f64 - self.confidence[b]).abs())
            .sum::<f64>()
            / n as f64
    }

    /// Per non-empty bin: `[mean top probability, accuracy, count]`.
    pub fn bins(&self) -> Vec<[f64; 3]> {
        (0..ECE_BINS)
            .filter(|&b| self.count[b] > 0)
            .map(|b| {
                let n = self.count[b] as f64;
                [self.confidence[b] / n, self.correct[b] as f64 / n, n]
            })
            .collect()
    }
}

/// All four scores of `d` against `g`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scores {
    /// See [`dmse`].
    pub dmse: f64,
    /// See [`gmd`].
    pub gmd: f64,
    /// See [`gt_rating`].
    pub gt_rating: f64,
    /// See [`gt_likelihood`].
    pub gt_likelihood: f64,
    /// Entropy of `d` (natural log).
    pub entropy: f64,
}

/// Compute every score of `d` against `g`.
pub fn scores(d: &Dist, g: State) -> Scores {
    Scores {
        dmse: dmse(d, g),
        gmd: gmd(d, g),
        gt_rating: gt_rating(d, g),
        gt_likelihood: gt_likelihood(d, g),
        entropy: d.entropy(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_matches_seed_table() {
        let u = Dist::uniform();
        for k in 1..=20 {
            let g = State::new(k).unwrap();
            assert!((dmse(&u, g) - 0.95f64.sqrt()).abs() < 1e-12);
            assert_eq!(gt_rating(&u, g), 10.5);
        }
        for k in [1, 2, 19, 20] {
            let g = State::new(k).unwrap();
            assert!((gmd(&u, g) - 2.2).abs() < 0.01, "{}", gmd(&u, g));
        }
    }

    #[test]
    fn proper_scores_and_ece() {
        let u = Dist::uniform();
        let g = State::new(3).unwrap();
        assert!((brier(&u, g) - 0.95).abs() < 1e-12);
        assert!((log_score(&u, g) - 0.05f64.ln()).abs() < 1e-12);
        assert_eq!(
            log_score(&Dist::one_hot(State::new(4).unwrap()), g),
            1e-6f64.ln()
        );
        // a 0.7/0.3 forecaster right 7 times in 10 is calibrated; right 4 times it is not
        let mut w = [0.0; 20];
        w[2] = 0.7;
        w[3] = 0.3;
        let d = Dist::from_weights(&w).unwrap();
        let other = State::new(4).unwrap();
        let mut r = Reliability::new();
        for k in 0..10 {
            r.add(&d, if k < 7 { g } else { other });
        }
        assert!(r.ece() < 1e-12, "{}", r.ece());
        let bins = r.bins();
        assert_eq!(bins.len(), 1);
        assert!((bins[0][0] - 0.7).abs() < 1e-12 && (bins[0][1] - 0.7).abs() < 1e-12);
        assert_eq!(bins[0][2], 10.0);
        let mut bad = Reliability::new();
        for k in 0..10 {
            bad.add(&d, if k < 4 { g } else { other });
        }
        assert!((bad.ece() - 0.3).abs() < 1e-12);
        r.merge(&bad);
        assert_eq!(r.total(), 20);
        assert!((r.ece() - 0.15).abs() < 1e-12);
        // a one-hot estimate falls in the last bin
        let mut one = Reliability::new();
        one.add(&Dist::one_hot(g), g);
        assert_eq!(one.count[9], 1);
        assert_eq!(one.ece(), 0.0);
    }

    #[test]
    fn one_hot_truth_is_perfect() {
        let g = State::new(9).unwrap();
        let d = Dist::one_hot(g);
        assert_eq!(dmse(&d, g), 0.0);
        assert_eq!(gmd(&d, g), 0.0);
        assert_eq!(gt_rating(&d, g), 1.0);
        assert_eq!(gt_likelihood(&d, g), 1.0);
        let other = State::new(10).unwrap();
        assert!((dmse(&d, other) - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(gt_rating(&d, other), 1.0 + 1.0 + 9.0);
    }
}
