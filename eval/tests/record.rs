//! Run records: canonical triplets, truth, scoring; map and bench plots.

use eval::plot::{MapPlot, Series, bench_svg, landmark_knowledge, map_png, map_svg};
use eval::record::{
    Estimate, Source, TfgEdge, canonical_triplets, isc_at_length, score_estimates, truth_table,
};
use eval::world::World;
use qmap::dist::Dist;

#[test]
fn canonical_triplet_count_and_truth() {
    for n in World::builtin_names() {
        let w = World::builtin(n).unwrap();
        let l = w.landmarks.len();
        let c = canonical_triplets(&w);
        assert_eq!(c.len(), l * (l - 1) * (l - 2) / 6);
        assert!(c.iter().all(|t| t[0] < t[1] && t[1] < t[2]));
        let truth = truth_table(&w).unwrap();
        assert_eq!(truth.len(), c.len());
    }
}

#[test]
fn scoring_perfect_uniform_and_mixed() {
    let w = World::builtin("arena").unwrap();
    let truth = truth_table(&w).unwrap();
    let total = truth.len();
    // Perfect one-hot estimates on the first 10 triplets.
    let est: Vec<Estimate> = truth
        .iter()
        .take(10)
        .map(|(id, g)| Estimate {
            id: *id,
            p: Dist::one_hot(*g).probs().to_vec(),
            source: Source::Observed,
        })
        .collect();
    let s = score_estimates(&truth, &est).unwrap();
    assert_eq!(s.triplets_total, total);
    assert_eq!(s.triplets_estimated, 10);
    assert_eq!(s.triplets_observed, 10);
    assert_eq!(s.map_accuracy, 1.0);
    assert_eq!(s.observed_accuracy, 1.0);
    assert!((s.mean_isc - 10.0 / total as f64).abs() < 1e-12);
    assert!(s.mean_dmse.abs() < 1e-12);
    // Uniform composed estimates: ISC 0, DMSE ≈ 0.975; argmax of uniform is state 1.
    let est: Vec<Estimate> = truth
        .keys()
        .map(|id| Estimate {
            id: *id,
            p: vec![0.05; 20],
            source: Source::Composed,
        })
        .collect();
    let s = score_estimates(&truth, &est).unwrap();
    assert_eq!(s.triplets_estimated, total);
    assert_eq!(s.triplets_observed, 0);
    assert!(s.mean_isc.abs() < 1e-12);
    assert!((s.mean_dmse - 0.9747).abs() < 1e-3);
    // Non-canonical ids are ignored; duplicates are an error.
    let mut est = vec![Estimate {
        id: [3, 2, 1],
        p: vec![0.05; 20],
        source: Source::Observed,
    }];
    assert_eq!(score_estimates(&truth, &est).unwrap().triplets_estimated, 0);
    est.push(Estimate {
        id: [1, 2, 3],
        p: vec![0.05; 20],
        source: Source::Observed,
    });
    est.push(est[1].clone());
    assert!(score_estimates(&truth, &est).is_err());
}

#[test]
fn isc_interpolation() {
    use eval::record::StepRecord;
    let step = |l: f64, i: f64| StepRecord {
        t: 0.0,
        tick: 0,
        path_length: l,
        landmarks_observed: 0,
        triplets_estimated: 0,
        triplets_observed: 0,
        mean_isc: i,
        map_accuracy: 0.0,
        goal: None,
        score: None,
        reason: String::new(),
        planning_ms: 0.0,
    };
    let steps = vec![step(0.0, 0.0), step(2.0, 0.4)];
    assert!((isc_at_length(&steps, 4.0, 0.6, 1.0) - 0.2).abs() < 1e-12);
    assert!((isc_at_length(&steps, 4.0, 0.6, 3.0) - 0.5).abs() < 1e-12);
    assert!((isc_at_length(&steps, 4.0, 0.6, 9.0) - 0.6).abs() < 1e-12);
}

#[test]
fn map_and_bench_plots_render() {
    let w = World::builtin("office").unwrap();
    let traj = vec![[1.0, 5.0, 0.0], [2.0, 5.0, 0.0], [3.0, 5.2, 0.3]];
    let edges = vec![TfgEdge {
        a: [3.0, 4.0],
        b: [7.5, 4.0],
    }];
    let est = vec![Estimate {
        id: [1, 2, 3],
        p: Dist::one_hot(qmap::edc::State::new(4).unwrap())
            .probs()
            .to_vec(),
        source: Source::Observed,
    }];
    let know = landmark_knowledge(&w, &est);
    let per = (14 * 13 / 2) as f64;
    assert!((know[&1] - 1.0 / per).abs() < 1e-12);
    assert_eq!(know[&9], 0.0);
    let plot = MapPlot {
        world: &w,
        trajectory: &traj,
        tfg_edges: &edges,
        landmark_knowledge: know,
        observed: &[1, 2, 3],
        title: "office test".into(),
    };
    let svg = map_svg(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("office test"));
    let dir = std::env::temp_dir().join(format!("eval-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("m.png");
    map_png(&plot, &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    std::fs::remove_dir_all(&dir).unwrap();
    let s = bench_svg(
        &[Series {
            name: "nbv".into(),
            points: vec![(0.0, 0.0, 0.0), (5.0, 0.3, 0.8)],
        }],
        "bench",
    )
    .unwrap();
    assert!(s.contains("nbv"));
}
