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
//! All are O(20).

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
