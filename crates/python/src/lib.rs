//! `idrag` from Python: the application layer (`idrag-app`) behind a PyO3 module,
//! with numpy arrays in and out. Like the command line it parses its input, calls the
//! library and hands back what it made; it holds no logic of its own.
//!
//! - [`model`]: `idrag.open` and the `Model` it returns (values, gradients,
//!   curvatures, meshes, pictures, edits);
//! - [`jobs`]: the long calls (`gen`, `train`, `reconstruct`, `eval`);
//! - [`live`]: `Model.live`, a live drag steered from a script;
//! - [`watch`]: how a long call runs without the GIL, tells a progress callback and
//!   stops on Ctrl-C;
//! - [`points`]: `(N, dim)` arrays in, in any layout, with at most one conversion;
//! - [`spec`]: an edit spec given as a dict (numpy values too) as the edit file's JSON;
//! - [`errors`]: the library's errors as Python exceptions.
//!
//! The package's guide is docs/python.md; `python/idrag/__init__.pyi` gives the types.

use pyo3::prelude::*;

mod errors;
mod jobs;
mod live;
mod model;
mod points;
mod spec;
mod watch;

/// The native module, re-exported by the `idrag` package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // What the package puts in os.environ before any device survey (see
    // `idrag_app::device::absent_wayland_display`).
    m.add(
        "_absent_wayland_display",
        idrag_app::device::absent_wayland_display(),
    )?;
    m.add(
        "NumericalError",
        m.py().get_type::<errors::NumericalError>(),
    )?;
    m.add_class::<model::Model>()?;
    m.add_class::<model::EditResult>()?;
    m.add_class::<live::LiveDrag>()?;
    m.add_class::<jobs::Reconstruction>()?;
    m.add_function(wrap_pyfunction!(model::open, m)?)?;
    m.add_function(wrap_pyfunction!(model::models, m)?)?;
    m.add_function(wrap_pyfunction!(model::examples, m)?)?;
    m.add_function(wrap_pyfunction!(jobs::gen_samples, m)?)?;
    m.add_function(wrap_pyfunction!(jobs::train, m)?)?;
    m.add_function(wrap_pyfunction!(jobs::reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(jobs::evaluate, m)?)?;
    Ok(())
}
