//! Single-triplet estimation as a document in, a document out.
//!
//! Input ([`TripletInput`]): the views of landmarks A, B, C — azimuths `a`, `b`, `c`
//! (radians, counter-clockwise from the camera's forward axis) and the `heading` of the
//! move to the next view in this view's frame (required on every view but the last) —
//! the azimuth and heading noise in degrees (defaults 2 and 5) and optional estimator
//! parameters. Output ([`TripletOutput`]): the distribution over the 20 EDC states of C
//! in the AB frame, its most probable state, the per-view camera states, the number of
//! hypotheses and the wall time. Every random draw comes from `seed`.

use qmap::dist::Dist;
use qmap::estimate::{EstimatorParams, Method, Noise, TripletEstimator, View};
use serde::{Deserialize, Serialize};

use super::CommandError;

/// The input document of `qexplore triplet estimate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TripletInput {
    /// The views, in the order they were taken.
    pub views: Vec<View>,
    /// Azimuth noise (standard deviation, degrees).
    #[serde(default = "default_azimuth_noise")]
    pub azimuth_noise_deg: f64,
    /// Heading noise (standard deviation, degrees).
    #[serde(default = "default_heading_noise")]
    pub heading_noise_deg: f64,
    /// Estimator parameters (defaults when absent).
    #[serde(default)]
    pub params: Option<EstimatorParams>,
}

/// The default azimuth noise (degrees).
pub fn default_azimuth_noise() -> f64 {
    2.0
}

/// The default heading noise (degrees).
pub fn default_heading_noise() -> f64 {
    5.0
}

/// The output document of `qexplore triplet estimate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TripletOutput {
    /// P(state of C in the AB frame), index 0 = state 1.
    pub distribution: Dist,
    /// The most probable state (1..=20).
    pub map_state: u8,
    /// The method's name.
    pub method: &'static str,
    /// Per view, the distribution of the camera's state.
    pub camera_states: Vec<Dist>,
    /// Hypotheses the estimator kept.
    pub hypotheses: usize,
    /// Views the distribution rests on (all, unless a fallback left some out).
    pub views_used: Vec<usize>,
    /// Whether the tolerances had to be widened.
    pub widened: bool,
    /// `null`, `"widened"`, `"fewer_views"` or `"prior"`.
    pub fallback: Option<qmap::estimate::Fallback>,
    /// `fast`'s fit of the joint model (`{"chi2", "dof", "temper"}`, see
    /// [`qmap::estimate::Fit`]); `null` for the other methods and before three views.
    pub fit: Option<qmap::estimate::Fit>,
    /// Wall time of the estimation (ms).
    pub elapsed_ms: f64,
}

/// Parse a method name (`full`, `fast`, `baseline`).
///
/// # Errors
/// [`CommandError::BadInput`] naming the unknown method.
pub fn parse_method(s: &str) -> Result<Method, CommandError> {
    s.parse::<Method>()
        .map_err(|_| CommandError::bad(format!("method: `{s}` is not one of full, fast, baseline")))
}

/// Validate `input` and estimate the triplet with `method` and `seed`. Deterministic
/// for a given input, method and seed (apart from `elapsed_ms`). `O(views · cost of the
/// method)`.
///
/// # Errors
/// [`CommandError::BadInput`] for negative or non-finite noise, a missing heading on a
/// view that is not the last, or a view the estimator rejects (`views[i]: ...`).
pub fn estimate_triplet(
    input: &TripletInput,
    method: Method,
    seed: u64,
) -> Result<TripletOutput, CommandError> {
    for (name, v) in [
        ("azimuth_noise_deg", input.azimuth_noise_deg),
        ("heading_noise_deg", input.heading_noise_deg),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(CommandError::bad(format!(
                "{name} must be a finite number >= 0, got {v}"
            )));
        }
    }
    let n = input.views.len();
    for (i, v) in input.views.iter().enumerate() {
        if i + 1 < n && v.heading.is_none() {
            return Err(CommandError::bad(format!(
                "views[{i}].heading is missing (needed to chain views[{}])",
                i + 1
            )));
        }
    }
    let noise = Noise::from_deg(input.azimuth_noise_deg, input.heading_noise_deg);
    let params = input.params.unwrap_or_default();
    let t0 = std::time::Instant::now();
    let mut est = TripletEstimator::new(method, noise, params, seed).map_err(CommandError::from)?;
    for (i, v) in input.views.iter().enumerate() {
        est.add_view(*v)
            .map_err(|e| CommandError::bad(format!("views[{i}]: {e}")))?;
    }
    let e = est.estimate().clone();
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(TripletOutput {
        map_state: e.map_state.number(),
        distribution: e.distribution,
        method: method.name(),
        camera_states: e.camera_states,
        hypotheses: e.hypotheses,
        views_used: e.views_used,
        widened: e.widened,
        fallback: e.fallback,
        fit: e.fit,
        elapsed_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(views: &str) -> TripletInput {
        serde_json::from_str(&format!("{{\"views\": {views}}}")).unwrap()
    }

    #[test]
    fn same_seed_same_estimate() {
        let inp = input(
            r#"[{"a": 0.6, "b": -0.4, "c": 0.1, "heading": 1.2}, {"a": 0.9, "b": -0.2, "c": 0.5}]"#,
        );
        assert_eq!((inp.azimuth_noise_deg, inp.heading_noise_deg), (2.0, 5.0));
        for m in Method::ALL {
            let a = estimate_triplet(&inp, m, 7).unwrap();
            let b = estimate_triplet(&inp, m, 7).unwrap();
            assert_eq!(a.distribution, b.distribution);
            assert_eq!(a.camera_states.len(), 2);
            assert_eq!(a.method, m.name());
        }
    }

    #[test]
    fn bad_input_is_named() {
        let mut inp =
            input(r#"[{"a": 0.6, "b": -0.4, "c": 0.1}, {"a": 0.9, "b": -0.2, "c": 0.5}]"#);
        let e = estimate_triplet(&inp, Method::Fast, 0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "views[0].heading is missing (needed to chain views[1])"
        );
        inp.views[0].heading = Some(1.0);
        inp.azimuth_noise_deg = -1.0;
        let e = estimate_triplet(&inp, Method::Fast, 0).unwrap_err();
        assert!(matches!(e, CommandError::BadInput(_)));
        assert_eq!(
            e.to_string(),
            "azimuth_noise_deg must be a finite number >= 0, got -1"
        );
        assert_eq!(
            parse_method("slow").unwrap_err().to_string(),
            "method: `slow` is not one of full, fast, baseline"
        );
    }
}
