//! Worlds: the `World` class, `load_world`, `generate_world`, and the conversion of
//! any world-like argument (a `World`, a name, a path, a `gen:` spec, a dict).

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use qmap::qualmap::{Estimate, Source};

use crate::convert::{
    bad, from_py, given, internal, matrix, repr, rows_array, to_f64, to_py, to_str, to_u64, vector,
};

/// Triplet ids `(N, 3)` and their states `(N,)`.
type IdsAndStates<'py> = (Bound<'py, PyArray2<u32>>, Bound<'py, PyArray1<i64>>);

/// A world: outer walls (bounds), polygonal obstacles, cylindrical landmarks, the start
/// pose, the robot and the sensor. Built by :func:`load_world`, :func:`generate_world`,
/// ``World.from_dict`` or ``World.from_json``; immutable.
#[pyclass(frozen, module = "qexplore", name = "World")]
#[derive(Clone)]
pub struct World {
    /// The Rust world.
    pub inner: eval::world::World,
}

#[pymethods]
impl World {
    /// A world from a dict in the world-file format (validated).
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<World> {
        let w: eval::world::World = from_py(d, "world")?;
        w.validate().map_err(|e| bad(format!("world: {e}")))?;
        Ok(World { inner: w })
    }

    /// A world from JSON text in the world-file format (validated).
    #[staticmethod]
    #[pyo3(text_signature = "(text)")]
    fn from_json(text: &Bound<'_, PyAny>) -> PyResult<World> {
        eval::world::World::from_json(&to_str(text, "text")?)
            .map(|w| World { inner: w })
            .map_err(|e| bad(format!("world: {e}")))
    }

    /// The world as a dict in the world-file format.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner)
    }

    /// The world as JSON text in the world-file format (pretty).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&self.inner).map_err(|e| internal(e.to_string()))
    }

    /// Name shown in reports.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Outer walls ``(xmin, ymin, xmax, ymax)``.
    #[getter]
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let b = self.inner.bounds;
        (b[0], b[1], b[2], b[3])
    }

    /// Start pose ``(x, y, theta)``.
    #[getter]
    fn start(&self) -> (f64, f64, f64) {
        let s = self.inner.start;
        (s.x, s.y, s.theta)
    }

    /// Landmark ids, uint32 array of shape ``(L,)`` (file order).
    #[getter]
    fn landmark_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        let ids: Vec<u32> = self.inner.landmarks.iter().map(|l| l.id).collect();
        PyArray1::from_vec(py, ids)
    }

    /// Landmarks as a float64 array of shape ``(L, 3)``: ``x, y, radius`` per row, in
    /// the order of :attr:`landmark_ids`.
    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<[f64; 3]> = self
            .inner
            .landmarks
            .iter()
            .map(|l| [l.x, l.y, l.radius])
            .collect();
        rows_array(py, &rows)
    }

    /// Obstacles: a list of float64 arrays of shape ``(P, 2)`` (polygon vertices).
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let polys = self
            .inner
            .obstacles
            .iter()
            .map(|o| rows_array(py, &o.polygon))
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, polys)
    }

    /// The robot: ``{"radius", "max_speed", "max_yaw_rate"}``.
    #[getter]
    fn robot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.robot)
    }

    /// The sensor: ``{"fov_deg", "max_range", "azimuth_noise_deg", "range_noise"}``.
    #[getter]
    fn sensor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.sensor)
    }

    /// The canonical triplets ``a < b < c`` of the landmark ids and their true EDC
    /// states (C in the frame of A→B, from the landmark centres): ``(ids, states)``,
    /// a uint32 array of shape ``(N, 3)`` and an int64 array of shape ``(N,)``.
    fn true_states<'py>(&self, py: Python<'py>) -> PyResult<IdsAndStates<'py>> {
        let truth = eval::record::truth_table(&self.inner).map_err(|e| internal(e.to_string()))?;
        let ids: Vec<u32> = truth.keys().flatten().copied().collect();
        let states: Vec<i64> = truth.values().map(|s| i64::from(s.number())).collect();
        let ids = numpy::ndarray::Array2::from_shape_vec((truth.len(), 3), ids)
            .map_err(|e| internal(e.to_string()))?;
        Ok((ids.into_pyarray(py), Array1::from(states).into_pyarray(py)))
    }

    /// Score a qualitative map against this world's truth, as ``explore`` scores its
    /// final map: ``qualmap`` is a dict ``{"ids": (N, 3), "p": (N, 20), "observed":
    /// (N,)}`` (what :meth:`Explorer.qualmap` returns). Returns the run record's
    /// ``final`` dict: ``triplets_estimated``, ``triplets_total``, ``map_accuracy``,
    /// ``mean_isc``, ``mean_dmse``, ``triplets_observed``, ``observed_accuracy``.
    fn score<'py>(
        &self,
        py: Python<'py>,
        qualmap: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let get = |k: &str| {
            qualmap.get_item(k).map_err(|_| {
                bad(format!(
                    "qualmap: missing `{k}` (a dict of ids, p, observed)"
                ))
            })
        };
        let ids = matrix(&get("ids")?, "qualmap['ids']", None, 3)?;
        let n = ids.nrows();
        let p = matrix(&get("p")?, "qualmap['p']", Some(n), 20)?;
        let observed: Vec<bool> = get("observed")?
            .extract()
            .map_err(|_| bad("qualmap['observed'] must be a sequence of booleans"))?;
        if observed.len() != n {
            return Err(bad(format!(
                "qualmap['observed'] has {} entries, expected {n}",
                observed.len()
            )));
        }
        // Optional `source` (the names of `qmap::qualmap::Source`); without it every
        // triplet not observed counts as composed.
        let sources: Option<Vec<Source>> = match qualmap.get_item("source") {
            Ok(v) => {
                let names: Vec<String> = v
                    .extract()
                    .map_err(|_| bad("qualmap['source'] must be a sequence of strings"))?;
                if names.len() != n {
                    return Err(bad(format!(
                        "qualmap['source'] has {} entries, expected {n}",
                        names.len()
                    )));
                }
                let mut out = Vec::with_capacity(n);
                for (i, s) in names.into_iter().enumerate() {
                    out.push(
                        serde_json::from_value(serde_json::Value::String(s.clone())).map_err(
                            |_| {
                                bad(format!(
                                    "qualmap['source'][{i}] is not a source name, got {s:?}"
                                ))
                            },
                        )?,
                    );
                }
                Some(out)
            }
            Err(_) => None,
        };
        let mut est = Vec::with_capacity(n);
        for i in 0..n {
            let mut id = [0u32; 3];
            for (k, slot) in id.iter_mut().enumerate() {
                let v = ids[[i, k]];
                if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX)) {
                    return Err(bad(format!(
                        "qualmap['ids'][{i}][{k}] is not a landmark id, got {v}"
                    )));
                }
                *slot = v as u32;
            }
            est.push(Estimate {
                id,
                p: p.row(i).to_vec(),
                source: match &sources {
                    Some(s) => s[i],
                    None if observed[i] => Source::Observed,
                    None => Source::Composed,
                },
            });
        }
        let truth = eval::record::truth_table(&self.inner).map_err(|e| internal(e.to_string()))?;
        let score = eval::record::score_estimates(&truth, &est).map_err(|e| bad(e.to_string()))?;
        to_py(py, &score)
    }

    fn __repr__(&self) -> String {
        let w = &self.inner;
        format!(
            "World(name={:?}, bounds={:?}, landmarks={}, obstacles={})",
            w.name,
            w.bounds,
            w.landmarks.len(),
            w.obstacles.len()
        )
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<World>()
            .is_ok_and(|o| o.get().inner == self.inner)
    }
}

/// Load a world by spec (the command line's ``--world``), naming it on failure.
pub fn load_spec(spec: &str) -> PyResult<eval::world::World> {
    eval::worldgen::load(spec).map_err(|e| bad(format!("world {spec}: {e}")))
}

/// Any world-like argument: a :class:`World`, a built-in name, a world file's path, a
/// ``gen:KIND:SEED[:SIZE]`` spec, or a dict in the world-file format; ``None`` is the
/// built-in default world.
pub fn world_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<eval::world::World> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(eval::world::World::default_world());
    };
    if let Ok(w) = obj.cast::<World>() {
        return Ok(w.get().inner.clone());
    }
    if obj.is_instance_of::<PyDict>() {
        return World::from_dict(obj).map(|w| w.inner);
    }
    if obj.is_instance_of::<PyString>() || obj.hasattr("__fspath__")? {
        let path: std::path::PathBuf = obj
            .extract()
            .map_err(|_| bad(format!("world: not a path: {}", repr(obj))))?;
        let spec = path.to_string_lossy();
        if eval::mapserver::is_map_yaml(&spec) {
            return Err(bad(format!(
                "world {spec}: a map_server map needs start (x, y, theta): load it with \
                 load_world(path, landmarks=..., start=...)"
            )));
        }
        return load_spec(&spec);
    }
    Err(bad(format!(
        "world must be a World, a name, a path or a dict, got {}",
        repr(obj)
    )))
}

/// Load a world: a built-in world by name (``arena``, ``office``, ``field``), a
/// generated one by spec (``gen:KIND:SEED[:SIZE]``, e.g. ``gen:maze:3:20``), a world
/// file (JSON) by path, or a ROS map_server map (``map.yaml`` and its image) with the
/// ``start`` pose ``(x, y, theta)`` and the ``landmarks`` file (a JSON list of ``{"id",
/// "x", "y", "radius"}``), as the CLI's ``--world``, ``--landmarks`` and ``--start``;
/// ``landmarks`` and ``start`` also replace those of any other world. Raises
/// ``ValueError`` naming the fault (unknown name, missing file, invalid field).
#[pyfunction]
#[pyo3(signature = (path_or_name, landmarks=None, start=None))]
pub fn load_world(
    path_or_name: &Bound<'_, PyAny>,
    landmarks: Option<&Bound<'_, PyAny>>,
    start: Option<&Bound<'_, PyAny>>,
) -> PyResult<World> {
    use eval::mapserver::{is_map_yaml, load_landmarks, map_world};
    if path_or_name.is_none() {
        return Err(bad(
            "world None: give a built-in name, a gen: spec or a path",
        ));
    }
    let landmarks: Option<std::path::PathBuf> = match given(landmarks) {
        Some(l) => Some(
            l.extract()
                .map_err(|_| bad(format!("landmarks must be a file path, got {}", repr(l))))?,
        ),
        None => None,
    };
    let start = match given(start) {
        Some(s) => {
            let v = vector(s, "start", 3)?;
            Some(eval::world::Pose {
                x: v[0],
                y: v[1],
                theta: v[2],
            })
        }
        None => None,
    };
    let spec = path_or_name
        .extract::<std::path::PathBuf>()
        .ok()
        .map(|p| p.to_string_lossy().into_owned())
        .filter(|s| is_map_yaml(s));
    if let Some(spec) = spec {
        let Some(pose) = start else {
            return Err(bad(format!(
                "world {spec}: a map_server map needs start (x, y, theta)"
            )));
        };
        return map_world(std::path::Path::new(&spec), landmarks.as_deref(), pose)
            .map(|w| World { inner: w })
            .map_err(|e| bad(format!("world: {e}")));
    }
    let mut w = world_arg(Some(path_or_name))?;
    if landmarks.is_none() && start.is_none() {
        return Ok(World { inner: w });
    }
    if let Some(p) = &landmarks {
        w.landmarks = load_landmarks(p).map_err(|e| bad(format!("landmarks: {e}")))?;
    }
    if let Some(p) = start {
        w.start = p;
    }
    w.validate().map_err(|e| {
        let opts = match &landmarks {
            Some(p) if start.is_some() => format!("landmarks {} / start", p.display()),
            Some(p) => format!("landmarks {}", p.display()),
            None => "start".to_string(),
        };
        bad(format!("{opts}: {e}"))
    })?;
    Ok(World { inner: w })
}

/// Generate a connected world of ``kind`` (``maze``, ``rooms``, ``loop``,
/// ``corridor``, ``clutter``, ``open``) from ``seed``; ``size`` is the longer side in
/// metres (8 to 60; default per kind) and ``params`` the generator's parameters (a
/// dict: ``min_passage``, ``landmark_area``, ...), as ``qexplore worlds generate``.
#[pyfunction]
#[pyo3(signature = (kind, seed, size=None, params=None))]
pub fn generate_world(
    kind: &Bound<'_, PyAny>,
    seed: &Bound<'_, PyAny>,
    size: Option<&Bound<'_, PyAny>>,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<World> {
    use eval::worldgen::{GenParams, MAX_SIZE, MIN_SIZE, WorldKind, generate_with};
    let mut p: GenParams = match params.filter(|p| !p.is_none()) {
        Some(d) => from_py(d, "params")?,
        None => GenParams::default(),
    };
    p.kind = to_str(kind, "kind")?
        .parse::<WorldKind>()
        .map_err(|e| bad(format!("kind: {e}")))?;
    p.seed = to_u64(seed, "seed")?;
    if let Some(s) = size.filter(|s| !s.is_none()) {
        let s = to_f64(s, "size")?;
        if !(s.is_finite() && (MIN_SIZE..=MAX_SIZE).contains(&s)) {
            return Err(bad(format!(
                "size: must be between {MIN_SIZE} and {MAX_SIZE} metres, got {s}"
            )));
        }
        p.size = Some(s);
    }
    p.validate().map_err(|e| bad(e.to_string()))?;
    let py = kind.py();
    let w = py
        .detach(|| generate_with(&p))
        .map_err(|e| bad(e.to_string()))?;
    Ok(World { inner: w })
}

/// Names of the built-in worlds.
#[pyfunction]
pub fn builtin_worlds() -> Vec<&'static str> {
    eval::world::World::builtin_names().to_vec()
}
