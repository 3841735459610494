//! Argument conversion shared by the bindings: every failure is a `ValueError` naming
//! the argument, so that a bad argument of any kind (wrong type, out of range, NaN,
//! wrong shape) surfaces the same way.

use numpy::ndarray::{Array2, ArrayView2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use qexplore::commands::CommandError;

/// A `ValueError` with `msg`.
pub fn bad(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A `RuntimeError` with `msg` (a fault of a layer below on well-formed input).
pub fn internal(msg: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(msg.into())
}

/// A command's error: bad input as `ValueError`, anything else as `RuntimeError`.
pub fn command_err(e: CommandError) -> PyErr {
    match e {
        CommandError::BadInput(m) => bad(m),
        CommandError::Internal(m) => internal(m),
        other => internal(other.to_string()),
    }
}

/// `repr(obj)`, or a placeholder when even that fails.
pub fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "<object>".into())
}

/// An optional argument that was given (not omitted, not `None`).
pub fn given<'a, 'py>(o: Option<&'a Bound<'py, PyAny>>) -> Option<&'a Bound<'py, PyAny>> {
    o.filter(|o| !o.is_none())
}

/// A non-negative integer below 2⁶⁴ (`seed`, counts).
pub fn to_u64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    obj.extract::<u64>().map_err(|_| {
        bad(format!(
            "{name} must be an integer in [0, 2**64), got {}",
            repr(obj)
        ))
    })
}

/// An optional positive count (`max_steps`): `None` stays `None`.
pub fn to_count(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<u64>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => to_u64(o, name).map(Some),
    }
}

/// A float (NaN and infinities pass: the Rust side names them).
pub fn to_f64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    obj.extract::<f64>()
        .map_err(|_| bad(format!("{name} must be a number, got {}", repr(obj))))
}

/// A string.
pub fn to_str(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
    obj.extract::<String>()
        .map_err(|_| bad(format!("{name} must be a string, got {}", repr(obj))))
}

/// A value deserialised with serde from Python data (dicts, lists, numbers), naming
/// `name` on failure.
pub fn from_py<T: serde::de::DeserializeOwned>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<T> {
    pythonize::depythonize::<T>(obj).map_err(|e| bad(format!("{name}: {e}")))
}

/// A parameter struct from a Python dict, read strictly as a `--params` file is: an
/// unknown key or a value of the wrong type at any depth is a `ValueError` naming its
/// full path (`params: qualmap.typo_field: unknown field ...`).
pub fn params_from_py<T: serde::de::DeserializeOwned>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<T> {
    // JSON has no NaN or infinity: name a non-finite float before the conversion.
    if let Some(path) = non_finite_at(obj, "") {
        return Err(bad(format!(
            "{name}: invalid parameter {path}: must be a finite number"
        )));
    }
    let value: serde_json::Value =
        pythonize::depythonize(obj).map_err(|e| bad(format!("{name}: {e}")))?;
    eval::params::from_value_at(value, "").map_err(|e| bad(format!("{name}: {e}")))
}

/// The path (`a.b[2]`) of the first non-finite float inside dicts and lists, if any.
fn non_finite_at(obj: &Bound<'_, PyAny>, path: &str) -> Option<String> {
    use pyo3::types::{PyDict, PyFloat, PyList};
    if let Ok(d) = obj.cast::<PyDict>() {
        for (k, v) in d.iter() {
            let key = k.str().map(|s| s.to_string()).unwrap_or_default();
            let p = if path.is_empty() {
                key
            } else {
                format!("{path}.{key}")
            };
            if let Some(found) = non_finite_at(&v, &p) {
                return Some(found);
            }
        }
    } else if let Ok(l) = obj.cast::<PyList>() {
        for (i, v) in l.iter().enumerate() {
            if let Some(found) = non_finite_at(&v, &format!("{path}[{i}]")) {
                return Some(found);
            }
        }
    } else if let Ok(f) = obj.cast::<PyFloat>()
        && !f.value().is_finite()
    {
        return Some(path.to_string());
    }
    None
}

/// A serialisable value as the Python data `json.loads` would make of its JSON (dicts,
/// lists, floats, ints, strings, `None` — non-finite floats become `None` as in JSON),
/// so that outputs equal the command-line tool's documents.
pub fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let value =
        serde_json::to_value(v).map_err(|e| internal(format!("conversion to JSON: {e}")))?;
    pythonize::pythonize(py, &value).map_err(|e| internal(format!("conversion to Python: {e}")))
}

/// Any array-like of numbers as a float64 array (copied only when it is not one).
pub fn array_f64<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<PyArrayLikeDyn<'py, f64, AllowTypeChange>> {
    obj.extract::<PyArrayLikeDyn<'py, f64, AllowTypeChange>>()
        .map_err(|e| bad(format!("{name}: not an array of numbers ({e})")))
}

/// The shape of an array as `(a, b)` text.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A vector of exactly `n` numbers (shape `(n,)`), naming `name` otherwise.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<f64>> {
    let a = array_f64(obj, name)?;
    if a.shape() != [n] {
        return Err(bad(format!(
            "{name} must have shape ({n},), got {}",
            shape_text(a.shape())
        )));
    }
    Ok(a.as_array().iter().copied().collect())
}

/// A matrix of shape `(rows, cols)` (`rows` free when `None`), naming `name` otherwise.
pub fn matrix(
    obj: &Bound<'_, PyAny>,
    name: &str,
    rows: Option<usize>,
    cols: usize,
) -> PyResult<Array2<f64>> {
    let a = array_f64(obj, name)?;
    let shape = a.shape();
    let ok = shape.len() == 2 && shape[1] == cols && rows.is_none_or(|r| shape[0] == r);
    if !ok {
        let want = match rows {
            Some(r) => format!("({r}, {cols})"),
            None => format!("(N, {cols})"),
        };
        return Err(bad(format!(
            "{name} must have shape {want}, got {}",
            shape_text(shape)
        )));
    }
    let view = a.as_array();
    let m: ArrayView2<f64> = view
        .into_dimensionality()
        .map_err(|e| internal(format!("{name}: {e}")))?;
    Ok(m.to_owned())
}

/// Rows of `cols` numbers as an `(n, cols)` numpy array.
pub fn rows_array<'py, const C: usize>(
    py: Python<'py>,
    rows: &[[f64; C]],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    Array2::from_shape_vec((rows.len(), C), flat)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| internal(format!("array shape: {e}")))
}
