//! Property tests of distributions.

use proptest::prelude::*;
use qmap::dist::Dist;
use qmap::edc::{NUM_STATES, State};

fn weights() -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(0.0..10.0f64, NUM_STATES)
        .prop_filter("some mass", |w| w.iter().any(|&v| v > 1e-6))
}

proptest! {
    #[test]
    fn normalised_and_bounded(w in weights()) {
        let d = Dist::from_weights(&w).unwrap();
        let s: f64 = d.probs().iter().sum();
        prop_assert!((s - 1.0).abs() < 1e-12);
        prop_assert!(d.probs().iter().all(|&p| (0.0..=1.0).contains(&p)));
        let h = d.entropy();
        prop_assert!(h >= 0.0 && h <= (NUM_STATES as f64).ln() + 1e-12);
        prop_assert!((0.0..=1.0).contains(&d.isc()));
        let am = d.argmax();
        prop_assert!(d.probs().iter().all(|&p| p <= d.p(am)));
    }

    #[test]
    fn fuse_with_uniform_is_identity(w in weights()) {
        let d = Dist::from_weights(&w).unwrap();
        let f = d.fuse(&Dist::uniform()).unwrap();
        for s in State::all() {
            prop_assert!((f.p(s) - d.p(s)).abs() < 1e-12);
        }
    }

    #[test]
    fn fuse_commutes(w in weights(), v in weights()) {
        let a = Dist::from_weights(&w).unwrap();
        let b = Dist::from_weights(&v).unwrap();
        match (a.fuse(&b), b.fuse(&a)) {
            (Ok(x), Ok(y)) => for s in State::all() { prop_assert!((x.p(s) - y.p(s)).abs() < 1e-12) },
            (Err(_), Err(_)) => {}
            _ => prop_assert!(false, "fuse not symmetric in failure"),
        }
    }
}

#[test]
fn argmax_tie_goes_to_lowest() {
    let mut w = [0.0; NUM_STATES];
    w[4] = 1.0;
    w[11] = 1.0;
    assert_eq!(Dist::from_weights(&w).unwrap().argmax().number(), 5);
}
