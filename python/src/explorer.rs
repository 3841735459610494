//! `Explorer`: the per-cycle exploration core (`planner::explorer::Explorer`) for a
//! host loop written in Python (a ROS 2 node, a Nav2 script, a notebook).

use std::sync::{Mutex, MutexGuard};

use nalgebra::Matrix3;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyUntypedArrayMethods};
use planner::PlannerError;
use planner::belief::{Observation, Odometry};
use planner::explorer::{
    CycleInput, Explorer as Core, ExplorerParams, ExplorerSetup, Motion, Plan, PolicyKind,
    RobotModel, SensorModel, Status,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyMapping};
use qmap::qualmap::Source;
use topo_graph::TopoError;
use topo_graph::scan::RangeScan;

use crate::convert::{
    array_f64, bad, from_py, given, internal, matrix, repr, rows_array, shape_text, to_f64, to_py,
    to_str, to_u64, vector,
};
use crate::explore::explore_params;
use crate::world::world_arg;

/// A fault of a cycle: bad input as `ValueError`, anything else as `RuntimeError`.
fn step_err(e: PlannerError) -> PyErr {
    match &e {
        PlannerError::NonFinite { .. }
        | PlannerError::InvalidParam { .. }
        | PlannerError::UnknownLandmark(_)
        | PlannerError::NotPositiveDefinite(_)
        | PlannerError::Topo(TopoError::InvalidScan { .. }) => bad(e.to_string()),
        _ => internal(e.to_string()),
    }
}

fn not_finite(field: &str, values: &[f64]) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(step_err(PlannerError::NonFinite {
            field: format!("{field}[{i}]"),
        })),
    }
}

fn policy_arg(policy: Option<&Bound<'_, PyAny>>) -> PyResult<PolicyKind> {
    match policy.filter(|p| !p.is_none()) {
        Some(p) => to_str(p, "policy")?
            .parse::<PolicyKind>()
            .map_err(|e| bad(format!("policy: {e}"))),
        None => Ok(PolicyKind::Nbv),
    }
}

fn seed_arg(seed: Option<&Bound<'_, PyAny>>) -> PyResult<u64> {
    match seed.filter(|s| !s.is_none()) {
        Some(s) => to_u64(s, "seed"),
        None => Ok(0),
    }
}

/// A mapping's item, naming `name[key]` when it is missing.
fn item<'py>(m: &Bound<'py, PyMapping>, key: &str, name: &str) -> PyResult<Bound<'py, PyAny>> {
    m.get_item(key)
        .map_err(|_| bad(format!("{name}: missing `{key}`")))
}

fn mapping<'a, 'py>(
    obj: &'a Bound<'py, PyAny>,
    name: &str,
    keys: &str,
) -> PyResult<&'a Bound<'py, PyMapping>> {
    obj.cast::<PyMapping>().map_err(|_| {
        bad(format!(
            "{name} must be a dict {{{keys}}}, got {}",
            repr(obj)
        ))
    })
}

/// A 1-d array of `n` numbers (any `n` when `None`).
fn column(obj: &Bound<'_, PyAny>, name: &str, n: Option<usize>) -> PyResult<Vec<f64>> {
    let a = array_f64(obj, name)?;
    let ok = a.shape().len() == 1 && n.is_none_or(|n| a.shape()[0] == n);
    if !ok {
        let want = n.map_or("(N,)".to_string(), |n| format!("({n},)"));
        return Err(bad(format!(
            "{name} must have shape {want}, got {}",
            shape_text(a.shape())
        )));
    }
    Ok(a.as_array().iter().copied().collect())
}

/// Detections: `{"id": (K,), "bearing": (K,), "range": (K,) | None}`; a NaN range is a
/// detection without range.
fn observations_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Observation>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Vec::new());
    };
    let m = mapping(obj, "observations", "id, bearing, range")?;
    let ids_obj = item(m, "id", "observations")?;
    let ids_f = column(&ids_obj, "observations['id']", None)?;
    let k = ids_f.len();
    let bearing = column(
        &item(m, "bearing", "observations")?,
        "observations['bearing']",
        Some(k),
    )?;
    let range = match m.get_item("range") {
        Ok(r) if !r.is_none() => Some(column(&r, "observations['range']", Some(k))?),
        _ => None,
    };
    let mut out = Vec::with_capacity(k);
    for i in 0..k {
        let v = ids_f[i];
        if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX)) {
            return Err(bad(format!(
                "observations['id'][{i}] is not a landmark id (an integer in [0, 2**32)), got {v}"
            )));
        }
        let b = bearing[i];
        if !b.is_finite() {
            return Err(step_err(PlannerError::NonFinite {
                field: format!("observations[{i}].bearing"),
            }));
        }
        let r = range.as_ref().map(|r| r[i]).filter(|r| !r.is_nan());
        if let Some(r) = r
            && !(r.is_finite() && r >= 0.0)
        {
            return Err(step_err(PlannerError::invalid(
                format!("observations[{i}].range"),
                "must be finite and non-negative",
            )));
        }
        out.push(Observation {
            id: v as u32,
            bearing: b,
            range: r,
        });
    }
    Ok(out)
}

/// A scan: `{"angles": (N,), "ranges": (N,), "max_range": float}`; `inf` = no return.
fn scan_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<RangeScan>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    let m = mapping(obj, "scan", "angles, ranges, max_range")?;
    let angles = column(&item(m, "angles", "scan")?, "scan['angles']", None)?;
    let ranges = column(
        &item(m, "ranges", "scan")?,
        "scan['ranges']",
        Some(angles.len()),
    )?;
    let max_range = to_f64(&item(m, "max_range", "scan")?, "scan['max_range']")?;
    let scan = RangeScan {
        angles,
        ranges: ranges
            .into_iter()
            .map(|r| (r != f64::INFINITY).then_some(r))
            .collect(),
        max_range,
    };
    scan.validate()
        .map_err(|e| step_err(PlannerError::from(e)))?;
    Ok(Some(scan))
}

/// Odometry: `{"ds", "dtheta"}` (what `Sim.step` returns) or `(ds, dtheta)`.
fn odometry_arg(obj: &Bound<'_, PyAny>) -> PyResult<Odometry> {
    let (ds, dtheta) = if let Ok(m) = obj.cast::<PyMapping>() {
        (
            to_f64(&item(m, "ds", "odometry")?, "odometry['ds']")?,
            to_f64(&item(m, "dtheta", "odometry")?, "odometry['dtheta']")?,
        )
    } else {
        let v = vector(obj, "odometry", 2)?;
        (v[0], v[1])
    };
    not_finite("odometry", &[ds, dtheta])?;
    Ok(Odometry { ds, dtheta })
}

fn plan_dict<'py>(py: Python<'py>, p: &Plan) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("goal", (p.goal[0], p.goal[1]))?;
    d.set_item("path", rows_array(py, &p.path)?)?;
    d.set_item("score", p.score)?;
    d.set_item("kind", to_py(py, &p.kind)?)?;
    Ok(d)
}

/// The exploration core for a host loop: every cycle the host hands :meth:`step` what
/// its robot sensed (odometry or its own pose, landmark detections, a range scan) and
/// gets back a velocity command, the current goal and path, or a stop reason. The core
/// never sees the world; it keeps its own belief, qualitative map, obstacle surfaces and
/// roadmap.
///
/// ``bounds`` = ``(xmin, ymin, xmax, ymax)`` of the map frame, ``start`` = ``(x, y,
/// theta)``. ``params``: the core's parameters as a dict (the top level of an
/// ``explore`` params file, e.g. ``{"suggest_only": True, "max_steps": 30}``; see
/// :func:`default_params`). ``policy``: ``"nbv"``, ``"frontier"`` or ``"random"``.
/// ``robot``: ``{"radius", "max_speed", "max_yaw_rate"}``; ``sensor``: ``{"fov_deg",
/// "max_range", "azimuth_noise_deg", "range_noise"}`` (degrees and metres; the same
/// names and units as a world's sensor, so ``sensor=world.sensor`` works).
///
/// Suggest-only mode (``params={"suggest_only": True}``): the core plans but does not
/// drive — the velocity is always zero, the host's own stack drives to the goal, and
/// the core plans anew when the pose comes within ``goal_tolerance`` of it, on the
/// period, on :meth:`fail_goal` or :meth:`request_replan`.
#[pyclass(frozen, module = "qexplore", name = "Explorer")]
pub struct Explorer {
    inner: Mutex<Core>,
}

impl Explorer {
    fn core(&self) -> PyResult<MutexGuard<'_, Core>> {
        self.inner
            .lock()
            .map_err(|_| internal("the explorer is unusable after an internal fault"))
    }
}

#[pymethods]
impl Explorer {
    #[new]
    #[pyo3(
        signature = (bounds, start, params=None, policy=None, seed=None, robot=None, sensor=None),
        text_signature = "(bounds, start, params=None, policy='nbv', seed=0, robot=None, sensor=None)"
    )]
    fn new(
        bounds: &Bound<'_, PyAny>,
        start: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyAny>>,
        policy: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        robot: Option<&Bound<'_, PyAny>>,
        sensor: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Explorer> {
        let b = vector(bounds, "bounds", 4)?;
        let s = vector(start, "start", 3)?;
        let params: ExplorerParams = match params.filter(|p| !p.is_none()) {
            Some(d) => crate::convert::params_from_py(d, "params")?,
            None => ExplorerParams::default(),
        };
        params.validate().map_err(|e| bad(format!("params: {e}")))?;
        let setup = ExplorerSetup {
            bounds: [b[0], b[1], b[2], b[3]],
            start: planner::Pose2::new(s[0], s[1], s[2]),
            robot: match robot.filter(|r| !r.is_none()) {
                Some(r) => from_py::<RobotModel>(r, "robot")?,
                None => RobotModel::default(),
            },
            sensor: match sensor.filter(|r| !r.is_none()) {
                Some(r) => from_py::<SensorModel>(r, "sensor")?,
                None => SensorModel::default(),
            },
        };
        let policy = policy_arg(policy)?.build(&params);
        let core = Core::new(setup, params, policy, seed_arg(seed)?).map_err(step_err)?;
        Ok(Explorer {
            inner: Mutex::new(core),
        })
    }

    /// The core set up for a simulated ``world`` exactly as :func:`explore` sets it up
    /// (the world's bounds, start, robot and camera; the core's parameters from
    /// ``params``, an explore params dict, with the simulator's odometry noise), so that
    /// a host loop over :class:`Sim` makes the same decisions as ``explore``.
    #[staticmethod]
    #[pyo3(
        signature = (world=None, params=None, policy=None, seed=None),
        text_signature = "(world=None, params=None, policy='nbv', seed=0)"
    )]
    fn for_world(
        world: Option<&Bound<'_, PyAny>>,
        params: Option<&Bound<'_, PyAny>>,
        policy: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Explorer> {
        let w = world_arg(world)?;
        let p = explore_params(params)?;
        let policy = policy_arg(policy)?.build(&p.core);
        let core = Core::new(
            eval::explore::setup_for(&w),
            eval::explore::core_params(&p),
            policy,
            seed_arg(seed)?,
        )
        .map_err(step_err)?;
        Ok(Explorer {
            inner: Mutex::new(core),
        })
    }

    /// One cycle. Give the motion since the last cycle as ``odometry`` (``(ds,
    /// dtheta)`` or the dict :meth:`Sim.step` returns) for the built-in EKF, or as the
    /// host's own ``pose`` ``(x, y, theta)`` with its 3×3 ``covariance``, or neither.
    /// ``observations``: ``{"id": (K,), "bearing": (K,), "range": (K,)}`` (bearings in
    /// radians counter-clockwise from the heading; ranges optional, NaN = no range for
    /// that detection). ``scan``: ``{"angles": (N,), "ranges": (N,), "max_range"}``
    /// (``inf`` = no return). ``dt``: the cycle time (s).
    ///
    /// Returns ``{"status": "driving" | "recovering" | "waiting" | "done",
    /// "velocity": (v, omega), "replanned": reason | None, "goal": (x, y) | None,
    /// "path": (M, 2) array | None, "score", "kind", "stop_reason": code | None,
    /// "stop_detail": text | None}``; ``replanned`` is set when a new goal was chosen
    /// this cycle. Bad input raises ``ValueError`` before anything is ingested. Releases
    /// the GIL.
    #[pyo3(
        signature = (pose=None, odometry=None, covariance=None, observations=None, scan=None, dt=None),
        text_signature = "($self, pose=None, odometry=None, covariance=None, observations=None, scan=None, dt=0.1)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        pose: Option<&Bound<'py, PyAny>>,
        odometry: Option<&Bound<'py, PyAny>>,
        covariance: Option<&Bound<'py, PyAny>>,
        observations: Option<&Bound<'py, PyAny>>,
        scan: Option<&Bound<'py, PyAny>>,
        dt: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let dt = match given(dt) {
            Some(d) => to_f64(d, "dt")?,
            None => 0.1,
        };
        if !(dt.is_finite() && dt > 0.0) {
            return Err(step_err(PlannerError::invalid(
                "dt",
                "must be positive and finite",
            )));
        }
        let motion = match (given(pose), given(odometry)) {
            (Some(_), Some(_)) => {
                return Err(bad("give the motion as pose or as odometry, not both"));
            }
            (Some(p), None) => {
                let v = vector(p, "pose", 3)?;
                not_finite("host pose", &v)?;
                let c = given(covariance)
                    .ok_or_else(|| bad("covariance (3x3) is required with pose"))?;
                let c = matrix(c, "covariance", Some(3), 3)?;
                let flat: Vec<f64> = c.iter().copied().collect();
                not_finite("host pose covariance", &flat)?;
                Motion::Pose(
                    planner::Pose2::new(v[0], v[1], v[2]),
                    Matrix3::from_row_slice(&flat),
                )
            }
            (None, Some(o)) => Motion::Odometry(odometry_arg(o)?),
            (None, None) => {
                if given(covariance).is_some() {
                    return Err(bad("covariance given without pose"));
                }
                Motion::None
            }
        };
        let obs = observations_arg(observations)?;
        let scan = scan_arg(scan)?;
        let (out, plan) = py.detach(|| -> PyResult<_> {
            let mut core = self.core()?;
            let out = core
                .step(CycleInput {
                    motion,
                    observations: &obs,
                    scan: scan.as_ref(),
                    dt,
                })
                .map_err(step_err)?;
            let plan = core.plan().cloned();
            Ok((out, plan))
        })?;
        let d = PyDict::new(py);
        let (status, stop) = match &out.status {
            Status::Driving => ("driving", None),
            Status::Recovering => ("recovering", None),
            Status::Waiting => ("waiting", None),
            Status::Done(r) => ("done", Some(r)),
        };
        d.set_item("status", status)?;
        d.set_item("velocity", (out.command.v, out.command.omega))?;
        d.set_item("replanned", out.replanned.map(|r| r.code()))?;
        match plan.as_ref().filter(|_| stop.is_none()) {
            Some(p) => {
                d.set_item("goal", (p.goal[0], p.goal[1]))?;
                d.set_item("path", rows_array(py, &p.path)?)?;
                d.set_item("score", p.score)?;
                d.set_item("kind", to_py(py, &p.kind)?)?;
            }
            None => {
                for k in ["goal", "path", "score", "kind"] {
                    d.set_item(k, py.None())?;
                }
            }
        }
        d.set_item("stop_reason", stop.map(|r| r.code()))?;
        d.set_item("stop_detail", stop.map(|r| r.to_string()))?;
        Ok(d)
    }

    /// The current goal and path: ``{"goal": (x, y), "path": (M, 2), "score", "kind"}``,
    /// or ``None``.
    fn plan<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let plan = self.core()?.plan().cloned();
        plan.map(|p| plan_dict(py, &p)).transpose()
    }

    /// The qualitative map: ``{"ids": uint32 (N, 3), "p": float64 (N, 20), "observed":
    /// bool (N,)}`` — every triplet with an estimate (canonical ids ``a < b < c``, read
    /// as AB:C, in lexicographic order), its distribution over the 20 EDC states (column
    /// 0 = state 1), whether it was observed (else predicted), and ``source``: where the
    /// estimate came from (``"observed"``, ``"composed"``, ``"metric"`` or ``"fused"``).
    fn qualmap<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let est = self.core()?.qualmap().estimates();
        let n = est.len();
        let ids: Vec<u32> = est.iter().flat_map(|e| e.id).collect();
        let mut p: Vec<f64> = Vec::with_capacity(n * 20);
        for e in &est {
            if e.p.len() != 20 {
                return Err(internal(format!(
                    "estimate {:?} has {} states",
                    e.id,
                    e.p.len()
                )));
            }
            p.extend_from_slice(&e.p);
        }
        let observed: Vec<bool> = est.iter().map(|e| e.source == Source::Observed).collect();
        let mut source: Vec<String> = Vec::with_capacity(n);
        for e in &est {
            match serde_json::to_value(e.source) {
                Ok(serde_json::Value::String(s)) => source.push(s),
                _ => return Err(internal(format!("estimate {:?}: unnamed source", e.id))),
            }
        }
        let d = PyDict::new(py);
        let ids = Array2::from_shape_vec((n, 3), ids).map_err(|e| internal(e.to_string()))?;
        let p = Array2::from_shape_vec((n, 20), p).map_err(|e| internal(e.to_string()))?;
        d.set_item("ids", ids.into_pyarray(py))?;
        d.set_item("p", p.into_pyarray(py))?;
        d.set_item("observed", PyArray1::from_vec(py, observed))?;
        d.set_item("source", source)?;
        Ok(d)
    }

    /// Propagate the qualitative map now (composition to unseen triplets), e.g. before
    /// reading it back at the end of a run.
    fn propagate(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.core()?.propagate().map_err(step_err))
    }

    /// The host's stack could not reach the current goal: blacklist it and plan anew at
    /// the next cycle.
    fn fail_goal(&self) -> PyResult<()> {
        self.core()?.fail_goal();
        Ok(())
    }

    /// Ask for a new goal at the next cycle.
    fn request_replan(&self) -> PyResult<()> {
        self.core()?.request_replan();
        Ok(())
    }

    /// Ask the core to stop at the next cycle (stop reason ``host_request``).
    fn request_stop(&self) -> PyResult<()> {
        self.core()?.request_stop();
        Ok(())
    }

    /// The pose estimate ``(x, y, theta)``.
    #[getter]
    fn pose(&self) -> PyResult<(f64, f64, f64)> {
        let p = self.core()?.belief().pose();
        Ok((p.x, p.y, p.theta))
    }

    /// The pose estimate's covariance, float64 ``(3, 3)``.
    #[getter]
    fn pose_covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let c = self.core()?.belief().pose_covariance();
        let rows: Vec<[f64; 3]> = (0..3).map(|i| [c[(i, 0)], c[(i, 1)], c[(i, 2)]]).collect();
        rows_array(py, &rows)
    }

    /// The landmark estimates: ``{"id": uint32 (L,), "xy": float64 (L, 2)}``.
    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.core()?.belief().landmarks();
        let d = PyDict::new(py);
        d.set_item("id", PyArray1::from_iter(py, l.iter().map(|(id, _)| *id)))?;
        let xy: Vec<[f64; 2]> = l.iter().map(|(_, p)| *p).collect();
        d.set_item("xy", rows_array(py, &xy)?)?;
        Ok(d)
    }

    /// Ids of the landmarks detected so far, sorted: uint32 ``(L,)``.
    #[getter]
    fn landmarks_seen<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let seen: Vec<u32> = self.core()?.landmarks_seen().iter().copied().collect();
        Ok(PyArray1::from_vec(py, seen))
    }

    /// The known obstacle surfaces as segments: float64 ``(E, 4)``, ``x0, y0, x1, y1``.
    #[getter]
    fn surfaces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let e = self.core()?.surfaces().edges();
        let rows: Vec<[f64; 4]> = e.iter().map(|s| [s.a[0], s.a[1], s.b[0], s.b[1]]).collect();
        rows_array(py, &rows)
    }

    /// Planning decisions so far.
    #[getter]
    fn decisions(&self) -> PyResult<usize> {
        Ok(self.core()?.decisions())
    }

    /// Cycles so far.
    #[getter]
    fn cycles(&self) -> PyResult<usize> {
        Ok(self.core()?.cycles())
    }

    /// Core time (s, the sum of ``dt``).
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.core()?.time())
    }

    /// The decision and cycle budgets ``(max_steps, max_ticks)`` in force.
    #[getter]
    fn budget(&self) -> PyResult<(usize, usize)> {
        Ok(self.core()?.budget())
    }

    /// The policy's name.
    #[getter]
    fn policy(&self) -> PyResult<String> {
        Ok(self.core()?.policy_name().to_string())
    }

    /// Whether the core only suggests goals (the host drives).
    #[getter]
    fn suggest_only(&self) -> PyResult<bool> {
        Ok(self.core()?.params().suggest_only)
    }

    /// The core's parameters as a dict.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = self.core()?.params().clone();
        to_py(py, &p)
    }

    /// Why the core stopped (a code of ``STOP_REASONS``), ``None`` while running.
    #[getter]
    fn stop_reason(&self) -> PyResult<Option<&'static str>> {
        Ok(self.core()?.stop_reason().map(|r| r.code()))
    }

    fn __repr__(&self) -> PyResult<String> {
        let c = self.core()?;
        Ok(format!(
            "Explorer(policy={:?}, cycles={}, decisions={}, stop_reason={})",
            c.policy_name(),
            c.cycles(),
            c.decisions(),
            c.stop_reason()
                .map_or("None".to_string(), |r| format!("{:?}", r.code()))
        ))
    }
}
