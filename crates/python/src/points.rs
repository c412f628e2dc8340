//! Points in: an `(N, dim)` array of float32 or float64, refused with a
//! `ValueError` (shape, NaN) or `TypeError` (dtype) that names the argument. A
//! C-contiguous float32 `(N, 3)` array is read in place; any other is converted
//! once, to the `[f32; 3]` rows the value path reads (2D points get z = 0) or to
//! the f64 rows of the derivative path.

use numpy::prelude::*;
use numpy::{PyArray2, PyReadonlyArray2, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::borrow::Cow;

/// An input array, read-only, either dtype.
pub enum Input<'py> {
    F32(PyReadonlyArray2<'py, f32>),
    F64(PyReadonlyArray2<'py, f64>),
}

impl<'py> Input<'py> {
    /// `obj` as an `(N, dim)` float array; lists and other array-likes go through
    /// `numpy.asarray` first.
    pub fn of(obj: &Bound<'py, PyAny>, dim: usize, name: &str) -> PyResult<Input<'py>> {
        let py = obj.py();
        let array = match obj.cast::<PyUntypedArray>() {
            Ok(a) => a.clone(),
            Err(_) => py
                .import("numpy")?
                .call_method1("asarray", (obj,))?
                .cast_into::<PyUntypedArray>()
                .map_err(|_| PyTypeError::new_err(format!("{name} must be an array")))?,
        };
        let shape = array.shape();
        if shape.len() != 2 || shape[1] != dim {
            return Err(PyValueError::new_err(format!(
                "{name} must have shape (N, {dim}) for this {dim}D model, not {shape:?}"
            )));
        }
        let input = if let Ok(a) = array.cast::<PyArray2<f32>>() {
            Input::F32(a.readonly())
        } else if let Ok(a) = array.cast::<PyArray2<f64>>() {
            Input::F64(a.readonly())
        } else {
            return Err(PyTypeError::new_err(format!(
                "{name} must be float32 or float64, not {}",
                array.dtype()
            )));
        };
        if let Some(i) = input.first_non_finite() {
            return Err(PyValueError::new_err(format!(
                "{name}[{i}] holds a NaN or infinite number"
            )));
        }
        Ok(input)
    }

    pub fn len(&self) -> usize {
        match self {
            Input::F32(a) => a.shape()[0],
            Input::F64(a) => a.shape()[0],
        }
    }

    fn dim(&self) -> usize {
        match self {
            Input::F32(a) => a.shape()[1],
            Input::F64(a) => a.shape()[1],
        }
    }

    /// The row of the first coordinate that is NaN or infinite.
    fn first_non_finite(&self) -> Option<usize> {
        let dim = self.dim();
        match self {
            Input::F32(a) => a.as_array().iter().position(|v| !v.is_finite()),
            Input::F64(a) => a.as_array().iter().position(|v| !v.is_finite()),
        }
        .map(|k| k / dim)
    }

    /// The rows as the value path reads them: borrowed when the array already is
    /// C-contiguous float32 `(N, 3)`.
    pub fn rows(&self) -> Cow<'_, [[f32; 3]]> {
        if let Input::F32(a) = self
            && let Ok(flat) = a.as_slice()
            && self.dim() == 3
        {
            return Cow::Borrowed(flat.as_chunks::<3>().0);
        }
        let dim = self.dim();
        let row = |v: &mut dyn Iterator<Item = f32>| {
            let mut p = [0.0; 3];
            for (k, x) in v.take(dim).enumerate() {
                p[k] = x;
            }
            p
        };
        Cow::Owned(match self {
            Input::F32(a) => a
                .as_array()
                .rows()
                .into_iter()
                .map(|r| row(&mut r.iter().copied()))
                .collect(),
            Input::F64(a) => a
                .as_array()
                .rows()
                .into_iter()
                .map(|r| row(&mut r.iter().map(|&x| x as f32)))
                .collect(),
        })
    }

    /// The rows in f64, for the derivative paths.
    pub fn rows_f64(&self) -> Vec<Vec<f64>> {
        match self {
            Input::F32(a) => a
                .as_array()
                .rows()
                .into_iter()
                .map(|r| r.iter().map(|&x| x as f64).collect())
                .collect(),
            Input::F64(a) => a
                .as_array()
                .rows()
                .into_iter()
                .map(|r| r.to_vec())
                .collect(),
        }
    }
}
