//! `estimate_triplet`: `qexplore triplet estimate` from Python, through the same
//! library function (`qexplore::commands::triplet`).

use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;
use pyo3::types::{PyMapping, PySequence};
use qexplore::commands::triplet::{
    TripletInput, default_azimuth_noise, default_heading_noise, estimate_triplet as run,
    parse_method,
};
use qmap::estimate::{EstimatorParams, View};

use crate::convert::{
    array_f64, bad, command_err, from_py, given, repr, shape_text, to_f64, to_py, to_str, to_u64,
};

/// Estimate P(state of C in the AB frame) from camera views of landmarks A, B, C — the
/// input and output of ``qexplore triplet estimate``.
///
/// ``views`` is a sequence of views, each a dict ``{"a": φA, "b": φB, "c": φC,
/// "heading": ψ}`` (or a sequence ``(φA, φB, φC[, ψ])``): the azimuths of A, B, C
/// (radians, counter-clockwise from the camera's forward axis) and the direction of
/// the move to the next view in this view's frame (required on every view but the
/// last); a dict may add ``"move_length": {"length": ℓ, "rel_sd": σ}``, the move's
/// measured length, which ``fast`` scores when every move has one, and ``"heading_sd": σ``,
/// the standard deviation of its ``heading``, which ``fast`` uses when every move has one.
/// Noise in degrees; ``method`` is ``"full"``, ``"fast"`` or ``"baseline"``;
/// ``params`` the estimator parameters (a dict, as the input file's ``params``).
///
/// Returns the CLI's document as a dict: ``distribution`` (20 floats), ``map_state``,
/// ``method``, ``camera_states`` (one list of 20 per view), ``hypotheses``,
/// ``views_used``, ``widened``, ``fallback``, ``fit`` (``fast``'s ``{"chi2", "dof",
/// "temper"}``, else ``None``), ``elapsed_ms``. The same seed gives bit-identical numbers to the CLI. Releases the
/// GIL while estimating.
#[pyfunction]
#[pyo3(
    signature = (views, azimuth_noise_deg=None, heading_noise_deg=None, method=None, seed=None, params=None),
    text_signature = "(views, azimuth_noise_deg=2.0, heading_noise_deg=5.0, method='full', seed=0, params=None)"
)]
pub fn estimate_triplet<'py>(
    py: Python<'py>,
    views: &Bound<'py, PyAny>,
    azimuth_noise_deg: Option<&Bound<'py, PyAny>>,
    heading_noise_deg: Option<&Bound<'py, PyAny>>,
    method: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let seq = views.cast::<PySequence>().map_err(|_| {
        bad(format!(
            "views must be a sequence of views {{a, b, c, heading}}, got {}",
            repr(views)
        ))
    })?;
    let mut vs: Vec<View> = Vec::new();
    for i in 0..seq.len()? {
        let item = seq.get_item(i)?;
        let name = format!("views[{i}]");
        if item.cast::<PyMapping>().is_ok() {
            vs.push(from_py(&item, &name)?);
        } else {
            let a = array_f64(&item, &name)?;
            let v: Vec<f64> = a.as_array().iter().copied().collect();
            match (a.shape(), v.as_slice()) {
                ([3], &[a, b, c]) => vs.push(View {
                    a,
                    b,
                    c,
                    heading: None,
                    move_length: None,
                    heading_sd: None,
                }),
                ([4], &[a, b, c, h]) => vs.push(View {
                    a,
                    b,
                    c,
                    heading: Some(h),
                    move_length: None,
                    heading_sd: None,
                }),
                (shape, _) => {
                    return Err(bad(format!(
                        "{name} must be a dict {{a, b, c, heading}} or (a, b, c[, heading]), got shape {}",
                        shape_text(shape)
                    )));
                }
            }
        }
    }
    let input = TripletInput {
        views: vs,
        azimuth_noise_deg: match given(azimuth_noise_deg) {
            Some(o) => to_f64(o, "azimuth_noise_deg")?,
            None => default_azimuth_noise(),
        },
        heading_noise_deg: match given(heading_noise_deg) {
            Some(o) => to_f64(o, "heading_noise_deg")?,
            None => default_heading_noise(),
        },
        params: match given(params) {
            Some(o) => Some(crate::convert::params_from_py::<EstimatorParams>(
                o, "params",
            )?),
            None => None,
        },
    };
    let method = match given(method) {
        Some(o) => parse_method(&to_str(o, "method")?).map_err(command_err)?,
        None => qmap::estimate::Method::Full,
    };
    let seed = match given(seed) {
        Some(o) => to_u64(o, "seed")?,
        None => 0,
    };
    let out = py
        .detach(|| run(&input, method, seed))
        .map_err(command_err)?;
    to_py(py, &out)
}
