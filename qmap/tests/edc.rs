//! Property tests of the EDC calculus.

use proptest::prelude::*;
use qmap::edc::{Frame, NUM_STATES, State, classify, classify_direct, classify_frame};

/// Stay a little away from the state boundaries, where rounding after a transform may
/// legitimately flip the state.
fn off_boundary(x: f64, y: f64) -> bool {
    let da = (x * x + y * y).sqrt();
    let db = (x * x + (y - 1.0) * (y - 1.0)).sqrt();
    let m = 1e-6;
    x.abs() > m
        && (y - 1.0).abs() > m
        && (y - 0.5).abs() > m
        && y.abs() > m
        && (da - 1.0).abs() > m
        && (db - 1.0).abs() > m
}

fn rot(p: [f64; 2], th: f64) -> [f64; 2] {
    let (s, c) = th.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn invariant_under_similarity(
        ax in -5.0..5.0f64, ay in -5.0..5.0f64, bx in -5.0..5.0f64, by in -5.0..5.0f64,
        cx in -5.0..5.0f64, cy in -5.0..5.0f64,
        th in -7.0..7.0f64, tx in -100.0..100.0f64, ty in -100.0..100.0f64, k in 0.01..100.0f64,
    ) {
        let (a, b, c) = ([ax, ay], [bx, by], [cx, cy]);
        prop_assume!(((bx - ax).powi(2) + (by - ay).powi(2)).sqrt() > 0.1);
        let f = Frame::new(a, b).unwrap();
        let q = f.to_frame(c);
        prop_assume!(off_boundary(q[0], q[1]));
        let s = classify(a, b, c).unwrap();
        let t = |p: [f64; 2]| { let r = rot(p, th); [k * r[0] + tx, k * r[1] + ty] };
        prop_assert_eq!(classify(t(a), t(b), t(c)).unwrap(), s);
        // round trip of the frame
        let back = f.from_frame(q);
        prop_assert!((back[0] - c[0]).abs() < 1e-9 && (back[1] - c[1]).abs() < 1e-9);
    }

    #[test]
    fn the_direct_classifier_agrees_with_the_frame(
        ax in -50.0..50.0f64, ay in -50.0..50.0f64, bx in -50.0..50.0f64, by in -50.0..50.0f64,
        cx in -50.0..50.0f64, cy in -50.0..50.0f64,
    ) {
        let (a, b, c) = ([ax, ay], [bx, by], [cx, cy]);
        prop_assume!(((bx - ax).powi(2) + (by - ay).powi(2)).sqrt() > 1e-3);
        let q = Frame::new(a, b).unwrap().to_frame(c);
        prop_assume!(off_boundary(q[0], q[1]));
        prop_assert_eq!(classify_direct(a, b, c).unwrap(), classify(a, b, c).unwrap());
    }

    #[test]
    fn mirror_and_swap_maps(x in -3.0..3.0f64, y in -3.0..4.0f64) {
        prop_assume!(off_boundary(x, y));
        let s = classify_frame(x, y);
        prop_assert_eq!(classify_frame(-x, y), s.mirror());
        // reflection of the world (mirror) through classify
        let a = [0.3, -0.2];
        let b = [1.3, 0.8];
        let f = Frame::new(a, b).unwrap();
        let c = f.from_frame([x, y]);
        prop_assert_eq!(classify(b, a, c).unwrap(), s.swap());
        let m = |p: [f64; 2]| [-p[0], p[1]];
        prop_assert_eq!(classify(m(a), m(b), m(c)).unwrap(), s.mirror());
    }

    #[test]
    fn exactly_one_state(x in -10.0..10.0f64, y in -10.0..10.0f64) {
        // Independent re-implementation of the table as 20 predicates: exactly one holds.
        let left = x < 0.0;
        let da = x * x + y * y <= 1.0;
        let db = x * x + (y - 1.0) * (y - 1.0) <= 1.0;
        let preds: [bool; NUM_STATES] = [
            y >= 1.0 && left && !db, y >= 1.0 && !left && !db,
            y >= 1.0 && left && db, y >= 1.0 && !left && db,
            (0.5..1.0).contains(&y) && left && !da && !db,
            (0.5..1.0).contains(&y) && left && !da && db,
            (0.5..1.0).contains(&y) && left && da && db,
            (0.5..1.0).contains(&y) && !left && da && db,
            (0.5..1.0).contains(&y) && !left && !da && db,
            (0.5..1.0).contains(&y) && !left && !da && !db,
            (0.0..0.5).contains(&y) && left && !da && !db,
            (0.0..0.5).contains(&y) && left && da && !db,
            (0.0..0.5).contains(&y) && left && da && db,
            (0.0..0.5).contains(&y) && !left && da && db,
            (0.0..0.5).contains(&y) && !left && da && !db,
            (0.0..0.5).contains(&y) && !left && !da && !db,
            y < 0.0 && left && da, y < 0.0 && !left && da,
            y < 0.0 && left && !da, y < 0.0 && !left && !da,
        ];
        prop_assert_eq!(preds.iter().filter(|&&b| b).count(), 1);
        let k = preds.iter().position(|&b| b).unwrap();
        prop_assert_eq!(classify_frame(x, y), State::from_index(k).unwrap());
    }
}

#[test]
fn degenerate_inputs_are_errors() {
    assert!(classify([1.0, 1.0], [1.0, 1.0], [0.0, 0.0]).is_err());
    assert!(classify([f64::NAN, 1.0], [1.0, 2.0], [0.0, 0.0]).is_err());
    assert!(classify([0.0, 0.0], [1.0, 2.0], [f64::INFINITY, 0.0]).is_err());
    // 1e-9 apart is still a valid baseline and classifies consistently
    let s = classify([0.0, 0.0], [0.0, 1e-9], [-0.3e-9, 0.3e-9]).unwrap();
    assert_eq!(s.number(), 13);
    // huge coordinates, representable differences
    let s = classify(
        [1e150, 1e150],
        [1e150, 1e150 + 1e140],
        [1e150 - 1e141, 1e150],
    )
    .unwrap();
    assert_eq!(s.number(), 11); // x = -10, y = 0
}

#[test]
fn the_direct_classifier_has_the_frames_errors_and_boundaries() {
    // On a boundary the two agree where the frame coordinates are exact.
    for c in [
        [0.0, 0.0],
        [0.0, 1.0],
        [0.0, 2.0],
        [0.0, -1.0],
        [1.0, 0.5],
        [-1.0, 0.0],
    ] {
        let got = classify_direct([0.0, 0.0], [0.0, 1.0], c).unwrap();
        assert_eq!(got, classify([0.0, 0.0], [0.0, 1.0], c).unwrap(), "{c:?}");
    }
    let same = classify_direct([1.0, 1.0], [1.0, 1.0], [0.0, 0.0]).unwrap_err();
    assert_eq!(
        same,
        classify([1.0, 1.0], [1.0, 1.0], [0.0, 0.0]).unwrap_err()
    );
    assert!(classify_direct([f64::NAN, 0.0], [1.0, 0.0], [0.0, 0.0]).is_err());
    assert!(classify_direct([0.0, 0.0], [1.0, 0.0], [f64::INFINITY, 0.0]).is_err());
    // A baseline whose square overflows is handed to the frame, which can take it.
    let far = ([-1e200, 0.0], [1e200, 0.0], [0.0, 1e199]);
    assert_eq!(
        classify_direct(far.0, far.1, far.2),
        classify(far.0, far.1, far.2)
    );
}
