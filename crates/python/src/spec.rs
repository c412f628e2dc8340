//! An edit spec given as a Python dict, turned into the edit file's JSON: dicts,
//! lists and tuples, numbers, strings, booleans and None, and numpy's arrays and
//! scalars (a source point is often a row of an array). A number that is NaN or
//! infinite, or a value JSON has no form for, is refused naming its place in the
//! dict (`spec["constraints"][0]["target"][1]`), not a column of text the user never
//! wrote.

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::Value;

/// Nesting deeper than any edit file has: a dict that contains itself is refused
/// rather than followed forever.
const MAX_DEPTH: usize = 64;

/// `spec` as JSON; `place` names it in errors (`spec`).
pub fn spec_json(spec: &Bound<'_, PyAny>, place: &str) -> PyResult<Value> {
    value(spec, place, 0)
}

fn value(v: &Bound<'_, PyAny>, place: &str, depth: usize) -> PyResult<Value> {
    if depth > MAX_DEPTH {
        return Err(PyValueError::new_err(format!(
            "{place} nests deeper than {MAX_DEPTH} levels (does a dict contain itself?)"
        )));
    }
    if v.is_none() {
        return Ok(Value::Null);
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return match v.extract::<i64>() {
            Ok(i) => Ok(i.into()),
            Err(_) => number(v.extract::<f64>()?, place),
        };
    }
    if v.is_instance_of::<PyFloat>() {
        return number(v.extract()?, place);
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, item) in d.iter() {
            let Ok(key) = k.extract::<String>() else {
                return Err(PyTypeError::new_err(format!(
                    "{place} has the key {}; an edit file's keys are strings",
                    k.repr()?
                )));
            };
            let inner = value(&item, &format!("{place}[{key:?}]"), depth + 1)?;
            map.insert(key, inner);
        }
        return Ok(Value::Object(map));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        return sequence(v, place, depth);
    }
    // numpy: an array becomes its nested list, a scalar its Python number.
    let numpy = v.py().import("numpy")?;
    if v.is_instance(&numpy.getattr("ndarray")?)? {
        let kind: String = v.getattr("dtype")?.getattr("kind")?.extract()?;
        if kind == "c" {
            return Err(complex(place));
        }
        return value(&v.call_method0("tolist")?, place, depth + 1);
    }
    if v.is_instance(&numpy.getattr("generic")?)? {
        if v.is_instance(&numpy.getattr("complexfloating")?)? {
            return Err(complex(place));
        }
        return value(&v.call_method0("item")?, place, depth + 1);
    }
    Err(PyTypeError::new_err(format!(
        "{place} is {}, which an edit file cannot hold (numbers, strings, lists and dicts)",
        v.get_type().name()?
    )))
}

fn sequence(v: &Bound<'_, PyAny>, place: &str, depth: usize) -> PyResult<Value> {
    let items = v
        .try_iter()?
        .enumerate()
        .map(|(i, item)| value(&item?, &format!("{place}[{i}]"), depth + 1))
        .collect::<PyResult<Vec<_>>>()?;
    Ok(Value::Array(items))
}

fn number(x: f64, place: &str) -> PyResult<Value> {
    serde_json::Number::from_f64(x)
        .map(Value::Number)
        .ok_or_else(|| PyValueError::new_err(format!("{place} is {x}: a number must be finite")))
}

fn complex(place: &str) -> PyErr {
    PyTypeError::new_err(format!(
        "{place} holds complex numbers; an edit file's numbers are real"
    ))
}
