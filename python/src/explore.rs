//! `explore`: one closed-loop exploration in the simulator (`qexplore explore`), run
//! without the GIL and interruptible between planning decisions.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use eval::explore::{ExploreParams, Progress, SensorMode, run_with_policy};
use planner::PlannerError;
use planner::explorer::{DecisionContext, Outcome, Policy, PolicyKind, StopReason};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{bad, given, internal, repr, to_count, to_py, to_str, to_u64};
use crate::world::world_arg;

/// Exploration parameters from a dict (the JSON of a ``--params`` file: the core's
/// fields at the top level, the simulator's under ``sim``), validated; the defaults for
/// `None`.
pub fn explore_params(params: Option<&Bound<'_, PyAny>>) -> PyResult<ExploreParams> {
    let Some(d) = params.filter(|p| !p.is_none()) else {
        return Ok(ExploreParams::default());
    };
    let p: ExploreParams = crate::convert::params_from_py(d, "params")?;
    p.validate().map_err(|e| bad(format!("params: {e}")))?;
    Ok(p)
}

/// The full default exploration parameters as a dict (what :func:`explore` uses without
/// ``params``; every field can be given in ``params``).
#[pyfunction]
pub fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &ExploreParams::default())
}

/// The landmark sensor mode (``"range-bearing"``, the default, or ``"bearing"``), as
/// the command line's ``--sensor`` reads it; a bad value is a `ValueError` with the
/// command line's message.
pub fn sensor_mode(sensor: Option<&Bound<'_, PyAny>>) -> PyResult<SensorMode> {
    match given(sensor) {
        Some(s) => to_str(s, "sensor")?
            .parse::<SensorMode>()
            .map_err(|e| bad(format!("sensor: {e}"))),
        None => Ok(SensorMode::default()),
    }
}

/// What went wrong on the Python side during a run (Ctrl-C, a failing progress
/// callback), shared between the policy wrapper and the progress hook.
type Abort = Arc<Mutex<Option<PyErr>>>;

fn aborted(abort: &Abort) -> bool {
    abort.lock().map_or(true, |a| a.is_some())
}

fn set_abort(abort: &Abort, e: PyErr) {
    if let Ok(mut a) = abort.lock() {
        a.get_or_insert(e);
    }
}

/// A policy that checks for Python signals (Ctrl-C) before every decision and stops
/// the run (`host_request`) once the Python side asked to abort; otherwise it is the
/// wrapped policy, decision for decision.
struct Interruptible {
    inner: Box<dyn Policy>,
    abort: Abort,
}

impl Policy for Interruptible {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, PlannerError> {
        if let Err(e) = Python::attach(|py| py.check_signals()) {
            set_abort(&self.abort, e);
        }
        if aborted(&self.abort) {
            return Ok(Outcome::Stop(StopReason::HostRequest));
        }
        self.inner.decide(ctx)
    }
}

/// Make sure `dir` exists (creating it) and is writable, as the command line does.
fn prepare_out_dir(dir: &Path) -> PyResult<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(bad(format!(
            "out {}: exists and is not a directory",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| bad(format!("out {}: cannot create: {e}", dir.display())))?;
    let probe = dir.join(format!(".qexplore-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .map_err(|e| bad(format!("out {}: not writable: {e}", dir.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Run one closed-loop exploration of ``world`` in the simulator, as ``qexplore
/// explore`` does, and return the run record (the content of its ``run.json``) as a
/// dict.
///
/// ``world``: a :class:`World`, a built-in name, a ``gen:KIND:SEED[:SIZE]`` spec, a
/// world file's path or a dict (default: the built-in default world). ``policy``:
/// ``"nbv"``, ``"frontier"`` or ``"random"``. ``max_steps`` caps the planning
/// decisions. ``params``: the exploration parameters as a dict (the JSON of a
/// ``--params`` file; see :func:`default_params`). ``sensor``: ``"range-bearing"``
/// (bearing and range to every landmark seen, a depth camera) or ``"bearing"``
/// (bearings only, a monocular camera: the simulated camera reports no ranges, the
/// EKF initialises landmarks from bearings and the qualitative map uses no ranges; the
/// range scanner still maps the obstacles), as ``--sensor``. ``map``: the known-obstacle map,
/// ``"surfaces"`` or ``"tfg"``. ``out``: a directory to write ``run.json`` to (the
/// same bytes as the CLI's apart from the ``*_ms`` timings); nothing is written
/// without it. ``progress``: called with a dict (``step``, ``max_steps``, ``t``,
/// ``path_length``, ``landmarks_observed``, ``mean_isc``) after every decision.
///
/// Runs without the GIL; Ctrl-C (or an exception in ``progress``) stops the run at the
/// next decision and is raised. Same arguments, same record (apart from ``*_ms``).
#[pyfunction]
#[pyo3(
    signature = (world=None, policy=None, seed=None, max_steps=None, params=None, sensor=None, out=None, map=None, progress=None),
    text_signature = "(world=None, policy='nbv', seed=0, max_steps=None, params=None, sensor='range-bearing', out=None, map='surfaces', progress=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn explore<'py>(
    py: Python<'py>,
    world: Option<&Bound<'py, PyAny>>,
    policy: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    max_steps: Option<&Bound<'py, PyAny>>,
    params: Option<&Bound<'py, PyAny>>,
    sensor: Option<&Bound<'py, PyAny>>,
    out: Option<&Bound<'py, PyAny>>,
    map: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let w = world_arg(world)?;
    let policy = match given(policy) {
        Some(p) => to_str(p, "policy")?
            .parse::<PolicyKind>()
            .map_err(|e| bad(format!("policy: {e}")))?,
        None => PolicyKind::Nbv,
    };
    let seed = match given(seed) {
        Some(s) => to_u64(s, "seed")?,
        None => 0,
    };
    let mut params = explore_params(params)?;
    sensor_mode(sensor)?.apply(&mut params);
    if let Some(m) = to_count(max_steps, "max_steps")? {
        if m == 0 {
            return Err(bad("max_steps: must be at least 1"));
        }
        params.core.max_steps =
            Some(usize::try_from(m).map_err(|_| bad(format!("max_steps: {m} is too large")))?);
    }
    let map = match given(map) {
        Some(m) => to_str(m, "map")?,
        None => "surfaces".into(),
    };
    params.core.use_tfg = match map.as_str() {
        "surfaces" => false,
        "tfg" => true,
        m => return Err(bad(format!("map: `{m}` is not one of surfaces, tfg"))),
    };
    let out_dir: Option<PathBuf> = match given(out) {
        Some(o) => Some(
            o.extract()
                .map_err(|_| bad(format!("out must be a directory path, got {}", repr(o))))?,
        ),
        None => None,
    };
    if let Some(d) = &out_dir {
        prepare_out_dir(d)?;
    }
    let callback: Option<Py<PyAny>> = match given(progress) {
        Some(c) if c.is_callable() => Some(c.clone().unbind()),
        Some(c) => {
            return Err(bad(format!("progress must be callable, got {}", repr(c))));
        }
        None => None,
    };

    // The core's construction-time checks (the belief's parameters among them) before
    // the run, so that a bad parameter is a ValueError and not a fault of the run.
    planner::explorer::Explorer::new(
        eval::explore::setup_for(&w),
        eval::explore::core_params(&params),
        policy.build(&params.core),
        seed,
    )
    .map_err(|e| bad(format!("params: {e}")))?;

    let abort: Abort = Arc::new(Mutex::new(None));
    let wrapped = Box::new(Interruptible {
        inner: policy.build(&params.core),
        abort: Arc::clone(&abort),
    });
    let started = Instant::now();
    let result = py.detach(|| {
        let mut on_progress = |p: &Progress| {
            let r = Python::attach(|py| -> PyResult<()> {
                py.check_signals()?;
                if let Some(cb) = &callback {
                    let d = PyDict::new(py);
                    d.set_item("step", p.step)?;
                    d.set_item("max_steps", p.max_steps)?;
                    d.set_item("t", p.t)?;
                    d.set_item("path_length", p.path_length)?;
                    d.set_item("landmarks_observed", p.landmarks_observed)?;
                    d.set_item("mean_isc", p.mean_isc)?;
                    cb.call1(py, (d,))?;
                }
                Ok(())
            });
            if let Err(e) = r {
                set_abort(&abort, e);
            }
        };
        run_with_policy(&w, wrapped, seed, &params, &mut on_progress)
    });
    if let Some(e) = abort.lock().ok().and_then(|mut a| a.take()) {
        return Err(e);
    }
    let mut rec = result.map_err(|e| internal(e.to_string()))?;
    rec.elapsed_ms = started.elapsed().as_secs_f64() * 1000.0;
    if let Some(d) = &out_dir {
        let json = serde_json::to_vec_pretty(&rec).map_err(|e| internal(e.to_string()))?;
        let tmp = d.join(format!(".run.json.tmp-{}", std::process::id()));
        std::fs::write(&tmp, &json)
            .and_then(|_| std::fs::rename(&tmp, d.join("run.json")))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                internal(format!("writing {}: {e}", d.join("run.json").display()))
            })?;
    }
    to_py(py, &rec)
}
