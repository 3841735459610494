//! Extended Double Cross states and composition: `classify`, `compose`,
//! `composition_table` (and the pure-Rust timing behind the classify benchmark).

use std::time::Instant;

use numpy::ndarray::{Array3, ArrayView2, Ix2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use qexplore::commands::propagate::check_distribution;
use qmap::compose::{CompositionTable, DEFAULT_BOX, TableParams, default_table};

use crate::convert::{array_f64, bad, command_err, internal, shape_text, to_count, to_u64};

/// Points of one argument: a single point or one per row.
enum Rows<'a> {
    One(Vec<f64>),
    Many(ArrayView2<'a, f64>),
}

impl Rows<'_> {
    fn len(&self) -> Option<usize> {
        match self {
            Rows::One(_) => None,
            Rows::Many(m) => Some(m.nrows()),
        }
    }
}

/// An argument of shape `(width,)` or `(N, width)`.
fn rows<'a>(
    arr: &'a PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    name: &str,
    width: usize,
) -> PyResult<Rows<'a>> {
    let shape = arr.shape();
    let view = arr.as_array();
    match shape {
        [w] if *w == width => Ok(Rows::One(view.iter().copied().collect())),
        [_, w] if *w == width => Ok(Rows::Many(
            view.into_dimensionality::<Ix2>()
                .map_err(|e| internal(format!("{name}: {e}")))?,
        )),
        _ => Err(bad(format!(
            "{name} must have shape ({width},) or (N, {width}), got {}",
            shape_text(shape)
        ))),
    }
}

/// The common row count of arguments of shape `(w,)` or `(N, w)` (`None`: all single).
fn common_rows(args: &[(&str, &Rows<'_>)]) -> PyResult<Option<usize>> {
    let mut n: Option<(usize, &str)> = None;
    for (name, r) in args {
        if let Some(k) = r.len() {
            match n {
                None => n = Some((k, name)),
                Some((m, first)) if m != k => {
                    return Err(bad(format!("{first} has {m} rows but {name} has {k}")));
                }
                Some(_) => {}
            }
        }
    }
    Ok(n.map(|(k, _)| k))
}

fn point(r: &Rows<'_>, i: usize) -> [f64; 2] {
    match r {
        Rows::One(p) => [p[0], p[1]],
        Rows::Many(m) => [m[[i, 0]], m[[i, 1]]],
    }
}

/// The EDC state (1..20) of point ``c`` relative to the baseline from ``a`` to ``b``.
///
/// Each argument is one point, shape ``(2,)``, or one point per row, shape ``(N, 2)``;
/// single points are broadcast against the rows. Returns an ``int`` when all three are
/// single points, else an ``int64`` array of shape ``(N,)``. The loop runs in Rust.
///
/// Raises ``ValueError`` for a wrong shape, rows that disagree, a non-finite
/// coordinate or coincident ``a`` and ``b`` (the message names the row: ``row i: ...``).
#[pyfunction]
pub fn classify<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    c: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let (aa, ba, ca) = (array_f64(a, "a")?, array_f64(b, "b")?, array_f64(c, "c")?);
    let (ra, rb, rc) = (rows(&aa, "a", 2)?, rows(&ba, "b", 2)?, rows(&ca, "c", 2)?);
    match common_rows(&[("a", &ra), ("b", &rb), ("c", &rc)])? {
        None => {
            let s = qmap::edc::classify(point(&ra, 0), point(&rb, 0), point(&rc, 0))
                .map_err(|e| bad(e.to_string()))?;
            Ok(i64::from(s.number()).into_pyobject(py)?.into_any())
        }
        Some(n) => {
            let mut out = Vec::with_capacity(n);
            for i in 0..n {
                let s = qmap::edc::classify(point(&ra, i), point(&rb, i), point(&rc, i))
                    .map_err(|e| bad(format!("row {i}: {e}")))?;
                out.push(i64::from(s.number()));
            }
            Ok(PyArray1::from_vec(py, out).into_any())
        }
    }
}

/// Pure-Rust timing of :func:`classify` on the same arrays, for the benchmark script:
/// the best and the median of ``repeats`` passes over the ``N`` triples (``batch_s``,
/// ``batch_median_s``, seconds), the time of one call (``call_s``, ``call_median_s``:
/// the pass divided by ``N``) and every pass (``passes_s``).
#[pyfunction]
#[pyo3(name = "_bench_classify", signature = (a, b, c, repeats=20))]
pub fn bench_classify<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    c: &Bound<'py, PyAny>,
    repeats: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let (aa, ba, ca) = (array_f64(a, "a")?, array_f64(b, "b")?, array_f64(c, "c")?);
    let (ra, rb, rc) = (rows(&aa, "a", 2)?, rows(&ba, "b", 2)?, rows(&ca, "c", 2)?);
    let n = common_rows(&[("a", &ra), ("b", &rb), ("c", &rc)])?.unwrap_or(1);
    let triples: Vec<[[f64; 2]; 3]> = (0..n)
        .map(|i| [point(&ra, i), point(&rb, i), point(&rc, i)])
        .collect();
    let mut out = vec![0u8; n];
    let mut passes = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        for (o, t) in out.iter_mut().zip(&triples) {
            let t = std::hint::black_box(t);
            *o = qmap::edc::classify(t[0], t[1], t[2]).map_or(0, |s| s.number());
        }
        std::hint::black_box(&out);
        passes.push(t0.elapsed().as_secs_f64());
    }
    let mut sorted = passes.clone();
    sorted.sort_by(f64::total_cmp);
    let best = sorted[0];
    let median = sorted[sorted.len() / 2];
    let d = PyDict::new(py);
    d.set_item("n", n)?;
    d.set_item("batch_s", best)?;
    d.set_item("batch_median_s", median)?;
    d.set_item("call_s", best / n as f64)?;
    d.set_item("call_median_s", median / n as f64)?;
    d.set_item("passes_s", passes)?;
    Ok(d)
}

/// Compose two EDC distributions with the library's composition table:
/// ``P(AB:D = k) = Σ_ij p1[i]·p2[j]·T[i][j][k]`` for ``p1`` = P(AB:C) and ``p2`` =
/// P(BC:D), renormalised.
///
/// Each argument has shape ``(20,)`` or ``(N, 20)`` (single distributions broadcast);
/// every row must be finite, non-negative and sum to 1 (±1e-9). Returns a float64
/// array of shape ``(20,)`` or ``(N, 20)``.
#[pyfunction]
pub fn compose<'py>(
    py: Python<'py>,
    p1: &Bound<'py, PyAny>,
    p2: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let (a1, a2) = (array_f64(p1, "p1")?, array_f64(p2, "p2")?);
    let (r1, r2) = (rows(&a1, "p1", 20)?, rows(&a2, "p2", 20)?);
    // Row `i` of an argument (a single distribution stands for every row).
    let dist = |r: &Rows<'_>, name: &str, i: usize| {
        let (field, v): (String, Vec<f64>) = match r {
            Rows::One(p) => (name.to_string(), p.clone()),
            Rows::Many(m) if i < m.nrows() => (format!("{name}[{i}]"), m.row(i).to_vec()),
            Rows::Many(m) => {
                return Err(internal(format!("{name}: row {i} of {}", m.nrows())));
            }
        };
        check_distribution(&field, &v).map_err(command_err)
    };
    let table = default_table();
    match common_rows(&[("p1", &r1), ("p2", &r2)])? {
        None => {
            let d = table.compose(&dist(&r1, "p1", 0)?, &dist(&r2, "p2", 0)?);
            Ok(PyArray1::from_slice(py, d.probs()).into_any())
        }
        Some(n) => {
            let mut out = Vec::with_capacity(n * 20);
            for i in 0..n {
                let d = table.compose(&dist(&r1, "p1", i)?, &dist(&r2, "p2", i)?);
                out.extend_from_slice(d.probs());
            }
            let arr = numpy::ndarray::Array2::from_shape_vec((n, 20), out)
                .map_err(|e| internal(format!("array shape: {e}")))?;
            Ok(arr.into_pyarray(py).into_any())
        }
    }
}

/// The composition table ``T[i-1][j-1][k-1] = P(AB:D = k | AB:C = i, BC:D = j)`` as a
/// float64 array of shape ``(20, 20, 20)``.
///
/// Without ``samples`` and ``box`` it is the table the library uses; otherwise it is
/// estimated anew with ``samples`` per state pair (default 20000) from ``seed``, each
/// landmark drawn uniformly in its state's region intersected with ``box`` =
/// ``(xmin, xmax, ymin, ymax)`` in baselines (default ``(-2, 2, -2, 3)``), as
/// ``qexplore compose-table`` does. Regeneration releases the GIL.
#[pyfunction]
#[pyo3(
    signature = (samples=None, seed=None, r#box=None),
    text_signature = "(samples=None, seed=0, box=None)"
)]
pub fn composition_table<'py>(
    py: Python<'py>,
    samples: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    r#box: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let samples = to_count(samples, "samples")?;
    let seed = match seed {
        Some(s) if !s.is_none() => to_u64(s, "seed")?,
        _ => 0,
    };
    let bbox = match r#box {
        Some(b) if !b.is_none() => {
            let v = crate::convert::vector(b, "box", 4)?;
            let b = [v[0], v[1], v[2], v[3]];
            qexplore::commands::check_finite("box", &b).map_err(command_err)?;
            if !(b[0] < b[1] && b[2] < b[3]) {
                return Err(bad(format!(
                    "box must have XMIN < XMAX and YMIN < YMAX, got {b:?}"
                )));
            }
            Some(b)
        }
        _ => None,
    };
    let dense: Vec<f64> = if samples.is_none() && bbox.is_none() {
        default_table().dense().to_vec()
    } else {
        let samples = samples.unwrap_or(u64::from(TableParams::default().samples));
        if samples == 0 {
            return Err(bad("samples must be at least 1"));
        }
        let samples = u32::try_from(samples).map_err(|_| {
            bad(format!(
                "samples must be at most {}, got {samples}",
                u32::MAX
            ))
        })?;
        let params = TableParams {
            samples,
            seed,
            bbox: bbox.unwrap_or(DEFAULT_BOX),
        };
        let t = py
            .detach(|| CompositionTable::generate(&params))
            .map_err(|e| bad(e.to_string()))?;
        t.dense().to_vec()
    };
    let arr = Array3::from_shape_vec((20, 20, 20), dense)
        .map_err(|e| internal(format!("array shape: {e}")))?;
    Ok(arr.into_pyarray(py).into_any())
}
