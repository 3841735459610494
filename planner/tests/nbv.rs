//! The next-best-view decision on a random scenario.

/// The two-stage scorer in a decision: the `rescore_top` best by stage A are re-scored by
/// the estimator and ranked first; the rest are marked as stage-A only; a decision is
/// deterministic; with stage B off every candidate is stage A.
#[test]
fn decision_marks_the_stage_of_each_ranked_candidate() {
    use planner::gain::GainStage;
    use planner::nbv::{NbvParams, decide};
    use planner::scenario::random_scenario;
    let sc = random_scenario(10, 3).unwrap();
    let mut params = NbvParams::default();
    params.gain.rescore_top = 4;
    params.report_top = 12;
    let mut prm = sc.roadmap(&params).unwrap();
    let ctx = sc.context();
    let d = decide(&ctx, &mut prm, &params).unwrap();
    assert!(d.ranked.len() > 4);
    let stages: Vec<GainStage> = d.ranked.iter().map(|c| c.gain.stage).collect();
    assert!(
        stages[..4].iter().all(|s| *s == GainStage::Estimator),
        "{stages:?}"
    );
    assert!(
        stages[4..].iter().all(|s| *s == GainStage::Surrogate),
        "{stages:?}"
    );
    assert_eq!(d.goal.gain.stage, GainStage::Estimator);
    assert!(
        d.ranked[..4].iter().any(|c| c.gain.triplets_estimated > 0),
        "{:?}",
        d.ranked[..4].iter().map(|c| &c.gain).collect::<Vec<_>>()
    );
    let again = decide(&ctx, &mut prm, &params).unwrap();
    assert_eq!(again.goal.pose, d.goal.pose);
    assert_eq!(
        again.ranked.iter().map(|c| c.score).collect::<Vec<_>>(),
        d.ranked.iter().map(|c| c.score).collect::<Vec<_>>()
    );
    params.gain.rescore_top = 0;
    let a_only = decide(&ctx, &mut prm, &params).unwrap();
    assert!(
        a_only
            .ranked
            .iter()
            .all(|c| c.gain.stage == GainStage::Surrogate)
    );
}
