//! Points in: an `(N, dim)` array of float32 or float64, refused with a
//! `ValueError` (shape, NaN, a number float32 cannot hold) or `TypeError` (dtype)
//! that names the argument and the row. A C-ordered float32 `(N, 3)` array is read
//! in place; any other layout (Fortran order, a transpose, a slice, negative
//! strides) is read by its strides and converted once, to the `[f32; 3]` rows the
//! value path reads (2D points get z = 0) or to the f64 rows of the derivative
//! path.

use crate::watch::Watch;
use numpy::prelude::*;
use numpy::{PyArray2, PyReadonlyArray2, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::borrow::Cow;
use std::ops::Range;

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
        if let Some((i, v)) = input.first_unusable() {
            return Err(PyValueError::new_err(if v.is_finite() {
                format!(
                    "{name}[{i}] holds {v:e}, beyond what float32 holds (±{:e}), in which the model is evaluated",
                    f32::MAX
                )
            } else {
                format!("{name}[{i}] holds a NaN or infinite number")
            }));
        }
        Ok(input)
    }

    fn dim(&self) -> usize {
        match self {
            Input::F32(a) => a.shape()[1],
            Input::F64(a) => a.shape()[1],
        }
    }

    /// The row and number of the first coordinate that is NaN, infinite, or (as
    /// float64) too large to be a finite float32: the value path reads float32, so
    /// such a point would give NaN there.
    fn first_unusable(&self) -> Option<(usize, f64)> {
        let dim = self.dim();
        match self {
            Input::F32(a) => a
                .as_array()
                .iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite())
                .map(|(k, &v)| (k, v as f64)),
            Input::F64(a) => a
                .as_array()
                .iter()
                .enumerate()
                .find(|(_, v)| !(**v as f32).is_finite())
                .map(|(k, &v)| (k, v)),
        }
        .map(|(k, v)| (k / dim, v))
    }

    /// The rows as the value path reads them: borrowed when the array is C-ordered
    /// float32 `(N, 3)`, else read by its strides (numpy's Fortran order is
    /// contiguous too, but column after column).
    pub fn rows(&self) -> Cow<'_, [[f32; 3]]> {
        if let Input::F32(a) = self
            && self.dim() == 3
            && let Some(flat) = a.as_array().to_slice()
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

/// Rows evaluated between two looks at Python's signals: about a tenth of a second
/// of a decoder's value path on two cores, so that Ctrl-C stops a call on millions
/// of points at once, and the chunk is still large enough to keep every core busy.
const SIGNAL_CHUNK: usize = 1 << 15;

/// Runs `each` on consecutive ranges of `0..n` with the GIL released, looking at
/// Python's signals between ranges; a Ctrl-C stops the loop, and
/// [`Watch::finish`] then raises it.
pub fn in_chunks(
    py: Python<'_>,
    watch: &Watch,
    n: usize,
    mut each: impl FnMut(Range<usize>) + Send,
) {
    py.detach(|| {
        for start in (0..n).step_by(SIGNAL_CHUNK) {
            each(start..(start + SIGNAL_CHUNK).min(n));
            watch.tell("points", |_| Ok(()));
            if watch.stopped() {
                break;
            }
        }
    });
}
