//! The library's errors as Python exceptions, by their kind (never by their text):
//! bad input is a `ValueError`, a file that cannot be read or written an `OSError`,
//! numbers that failed (a NaN energy, a diverged training) `idrag.NumericalError`,
//! and a bug a `RuntimeError`. The message is the library's, as the CLI prints it.

use idrag_app::{AppError, ErrorKind};
use pyo3::PyErr;
use pyo3::exceptions::{PyArithmeticError, PyOSError, PyRuntimeError, PyValueError};

pyo3::create_exception!(
    idrag,
    NumericalError,
    PyArithmeticError,
    "The numbers failed (a NaN energy, a diverged training): the input may be right, but the settings do not work for it."
);

/// The exception of an application error.
pub fn to_py(e: AppError) -> PyErr {
    let message = e.to_string();
    match e.kind() {
        ErrorKind::Input => PyValueError::new_err(message),
        ErrorKind::Io => PyOSError::new_err(message),
        ErrorKind::Numerical => NumericalError::new_err(message),
        ErrorKind::Internal => PyRuntimeError::new_err(message),
    }
}

/// `Result<T, AppError>` → `PyResult<T>`.
pub trait OrRaise<T> {
    fn or_raise(self) -> pyo3::PyResult<T>;
}

impl<T, E: Into<AppError>> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> pyo3::PyResult<T> {
        self.map_err(|e| to_py(e.into()))
    }
}

/// The option `value` names among `options`, or a `ValueError` that lists them.
pub fn choice<T: Copy>(name: &str, value: &str, options: &[(&str, T)]) -> pyo3::PyResult<T> {
    match options.iter().find(|(n, _)| *n == value) {
        Some(&(_, t)) => Ok(t),
        None => {
            let names: Vec<String> = options.iter().map(|(n, _)| format!("{n:?}")).collect();
            Err(PyValueError::new_err(format!(
                "{name} must be {}, not {value:?}",
                names.join(" or ")
            )))
        }
    }
}
