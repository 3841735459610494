//! `Sim`: the project's 2D simulator as a Python-visible robot, so that a host loop
//! written in Python can feed the exploration core exactly what `explore` feeds it.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{bad, rows_array, to_f64, to_u64};
use crate::explore::explore_params;
use crate::world::{World, world_arg};

/// The simulated robot: a unicycle disc with noisy odometry, a landmark camera and a
/// range scanner in a world (the simulator ``explore`` runs). ``params`` is the same
/// parameter dict :func:`explore` takes (only its ``sim`` part is used); ``seed`` seeds
/// the motion, camera and scanner noise as in ``explore``.
#[pyclass(module = "qexplore", name = "Sim")]
pub struct Sim {
    inner: eval::sim::Sim,
}

#[pymethods]
impl Sim {
    #[new]
    #[pyo3(
        signature = (world=None, seed=None, params=None),
        text_signature = "(world=None, seed=0, params=None)"
    )]
    fn new(
        world: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        params: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Sim> {
        let w = world_arg(world)?;
        let seed = match seed.filter(|s| !s.is_none()) {
            Some(s) => to_u64(s, "seed")?,
            None => 0,
        };
        let p = explore_params(params)?;
        let inner = eval::sim::Sim::new(&w, p.sim, seed).map_err(|e| bad(format!("world: {e}")))?;
        Ok(Sim { inner })
    }

    /// What the camera sees now, sorted by id: ``{"id": uint32 (K,), "bearing": float64
    /// (K,), "range": float64 (K,)}`` — bearings in radians counter-clockwise from the
    /// heading, ranges in metres (NaN when the camera gives none).
    fn observe_landmarks<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let obs = self.inner.observe_landmarks();
        let d = PyDict::new(py);
        d.set_item("id", PyArray1::from_iter(py, obs.iter().map(|o| o.id)))?;
        d.set_item(
            "bearing",
            PyArray1::from_iter(py, obs.iter().map(|o| o.azimuth)),
        )?;
        d.set_item(
            "range",
            PyArray1::from_iter(py, obs.iter().map(|o| o.range.unwrap_or(f64::NAN))),
        )?;
        Ok(d)
    }

    /// One range scan from the current pose: ``{"angles": float64 (N,), "ranges":
    /// float64 (N,), "max_range": float}`` — beam angles relative to the heading, ranges
    /// in metres, ``inf`` for a beam that hit nothing within ``max_range``.
    fn scan<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.scan();
        let d = PyDict::new(py);
        d.set_item("angles", PyArray1::from_slice(py, &s.angles))?;
        d.set_item(
            "ranges",
            PyArray1::from_iter(py, s.ranges.iter().map(|r| r.unwrap_or(f64::INFINITY))),
        )?;
        d.set_item("max_range", s.max_range)?;
        Ok(d)
    }

    /// Advance one tick under the command ``(v, omega)`` (clamped to the robot's
    /// limits). Returns the odometry of the tick and whether it collided:
    /// ``{"ds", "dtheta", "collided"}``.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        v: &Bound<'py, PyAny>,
        omega: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let out = self.inner.step(eval::sim::Command {
            v: to_f64(v, "v")?,
            omega: to_f64(omega, "omega")?,
        });
        let d = PyDict::new(py);
        d.set_item("ds", out.odometry.ds)?;
        d.set_item("dtheta", out.odometry.dtheta)?;
        d.set_item("collided", out.collided)?;
        Ok(d)
    }

    /// The true pose ``(x, y, theta)``.
    #[getter]
    fn pose(&self) -> (f64, f64, f64) {
        let p = self.inner.pose();
        (p.x, p.y, p.theta)
    }

    /// The dead-reckoning pose integrated from the odometry readings.
    #[getter]
    fn odom_pose(&self) -> (f64, f64, f64) {
        let p = self.inner.odom_pose();
        (p.x, p.y, p.theta)
    }

    /// Ticks executed so far.
    #[getter]
    fn ticks(&self) -> usize {
        self.inner.ticks()
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The tick (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.params().dt
    }

    /// Metres driven.
    #[getter]
    fn path_length(&self) -> f64 {
        self.inner.path_length()
    }

    /// Ticks whose motion collided.
    #[getter]
    fn collisions(&self) -> usize {
        self.inner.collisions()
    }

    /// The true pose at time 0 and after every tick: float64 array ``(ticks + 1, 3)``.
    #[getter]
    fn trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<[f64; 3]> = self
            .inner
            .trajectory()
            .iter()
            .map(|p| [p.x, p.y, p.theta])
            .collect();
        rows_array(py, &rows)
    }

    /// The world.
    #[getter]
    fn world(&self) -> World {
        World {
            inner: self.inner.world().clone(),
        }
    }

    fn __repr__(&self) -> String {
        let p = self.inner.pose();
        format!(
            "Sim(world={:?}, ticks={}, pose=({:.3}, {:.3}, {:.3}))",
            self.inner.world().name,
            self.inner.ticks(),
            p.x,
            p.y,
            p.theta
        )
    }
}
