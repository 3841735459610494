//! `qexplore triplet ...`: single-triplet estimation (see INTERFACE.md).

use super::{CliError, CliResult, emit_json, parse_json, read_file};
use qmap::estimate::{EstimatorParams, Method, Noise, TripletEstimator, View};
use std::path::PathBuf;

/// Estimation method on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// Sample-based with the motion model.
    Full,
    /// Geometry-only fast approximation.
    Fast,
    /// Each view alone, product fusion (Padgett-style).
    Baseline,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Method {
        match m {
            MethodArg::Full => Method::Full,
            MethodArg::Fast => Method::Fast,
            MethodArg::Baseline => Method::Baseline,
        }
    }
}

/// Subcommands of `qexplore triplet`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Estimate P(state of C in the AB frame) from views of A, B, C.
    Estimate {
        /// Input JSON: `{"views": [{"a", "b", "c", "heading"}], "azimuth_noise_deg",
        /// "heading_noise_deg"}` (noise defaults 2 and 5; optional `params`).
        #[arg(long)]
        input: PathBuf,
        /// Estimation method.
        #[arg(long, value_enum, default_value = "full")]
        method: MethodArg,
        /// Seed of every random draw.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    views: Vec<View>,
    #[serde(default = "default_az")]
    azimuth_noise_deg: f64,
    #[serde(default = "default_hd")]
    heading_noise_deg: f64,
    #[serde(default)]
    params: Option<EstimatorParams>,
}

fn default_az() -> f64 {
    2.0
}

fn default_hd() -> f64 {
    5.0
}

#[derive(serde::Serialize)]
struct Output {
    distribution: qmap::dist::Dist,
    map_state: u8,
    method: &'static str,
    camera_states: Vec<qmap::dist::Dist>,
    hypotheses: usize,
    /// Views the distribution rests on (all, unless a fallback left some out).
    views_used: Vec<usize>,
    /// Whether the tolerances had to be widened.
    widened: bool,
    /// `null`, `"widened"`, `"fewer_views"` or `"prior"`.
    fallback: Option<qmap::estimate::Fallback>,
    elapsed_ms: f64,
}

/// Run the subcommand.
pub fn run(cmd: Cmd) -> CliResult {
    let Cmd::Estimate {
        input,
        method,
        seed,
    } = cmd;
    let text = read_file(&input)?;
    let inp: Input = parse_json(&text, &input.display().to_string())?;
    for (name, v) in [
        ("azimuth_noise_deg", inp.azimuth_noise_deg),
        ("heading_noise_deg", inp.heading_noise_deg),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(CliError::bad(format!(
                "{name} must be a finite number >= 0, got {v}"
            )));
        }
    }
    let n = inp.views.len();
    for (i, v) in inp.views.iter().enumerate() {
        if i + 1 < n && v.heading.is_none() {
            return Err(CliError::bad(format!(
                "views[{i}].heading is missing (needed to chain views[{}])",
                i + 1
            )));
        }
    }
    let noise = Noise::from_deg(inp.azimuth_noise_deg, inp.heading_noise_deg);
    let params = inp.params.unwrap_or_default();
    let t0 = std::time::Instant::now();
    let mut est = TripletEstimator::new(method.into(), noise, params, seed)
        .map_err(|e| CliError::bad(e.to_string()))?;
    for (i, v) in inp.views.iter().enumerate() {
        est.add_view(*v)
            .map_err(|e| CliError::bad(format!("views[{i}]: {e}")))?;
    }
    let e = est.estimate().clone();
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    emit_json(&Output {
        map_state: e.map_state.number(),
        distribution: e.distribution,
        method: Method::from(method).name(),
        camera_states: e.camera_states,
        hypotheses: e.hypotheses,
        views_used: e.views_used,
        widened: e.widened,
        fallback: e.fallback,
        elapsed_ms,
    })
}
