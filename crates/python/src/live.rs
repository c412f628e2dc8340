//! `Model.live(spec)`: a live drag steered from Python ([`idrag_app::live::LiveDrag`],
//! the studio's loop on a thread of its own).

use crate::errors::OrRaise;
use crate::model::{EditResult, Model};
use idrag_app::live::{LiveOptions, LiveSurface};
use idrag_drag::Method;
use numpy::PyArray1;
use numpy::prelude::*;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Mutex;

/// A live drag: each `move` retargets the solver, which goes on from where it is;
/// `frame()` is the newest surface (the last exact mesh carried to the newest θ,
/// as the studio shows it); `release()` solves the drag once more from its start,
/// as one edit (what `idrag edit` replays), and returns it like `Model.edit`.
/// A drag that hears nothing for 60 s is cancelled.
#[pyclass(module = "idrag")]
pub struct LiveDrag {
    drag: Mutex<Option<idrag_app::live::LiveDrag>>,
    model: Py<Model>,
    start: idrag_app::Editable,
    what: String,
    method: Method,
}

impl LiveDrag {
    pub(crate) fn start(
        model: Bound<'_, Model>,
        spec: &Bound<'_, PyAny>,
        drag: usize,
        method: Method,
    ) -> PyResult<LiveDrag> {
        let m = model.borrow();
        let (editable, spec, what) = m.read_spec(spec)?;
        let start = editable.at(&editable.theta());
        let live =
            idrag_app::live::LiveDrag::start(editable, spec, drag, method, LiveOptions::default())
                .or_raise()?;
        drop(m);
        Ok(LiveDrag {
            drag: Mutex::new(Some(live)),
            model: model.unbind(),
            start,
            what,
            method,
        })
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut idrag_app::live::LiveDrag) -> PyResult<T>,
    ) -> PyResult<T> {
        let mut guard = idrag_files::lock(&self.drag);
        match guard.as_mut() {
            Some(d) => f(d),
            None => Err(PyValueError::new_err(
                "this live drag has ended (released or cancelled)",
            )),
        }
    }

    fn take(&self) -> PyResult<idrag_app::live::LiveDrag> {
        let mut guard = idrag_files::lock(&self.drag);
        guard.take().ok_or_else(|| {
            PyValueError::new_err("this live drag has ended (released or cancelled)")
        })
    }
}

#[pymethods]
impl LiveDrag {
    /// Moves the drag's target to `target` (dim numbers).
    #[pyo3(name = "move")]
    fn move_to(&self, target: Vec<f64>) -> PyResult<()> {
        self.with(|d| d.retarget(target).or_raise())
    }

    /// The newest surface: `(vertices, faces)` as (V, 3) float32 and (F, 3) uint32
    /// arrays in 3D, the field image as an (H, W, 3) uint8 array in 2D; `None`
    /// before the first frame.
    fn frame<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some((surface, _)) = self.with(|d| Ok(d.latest()))? else {
            return Ok(None);
        };
        match surface {
            LiveSurface::Mesh(m) => {
                let n = m.vertices.len();
                let v = PyArray1::from_vec(py, m.vertices.into_iter().flatten().collect())
                    .reshape([n, 3])?;
                let k = m.faces.len();
                let f = PyArray1::from_vec(py, m.faces.into_iter().flatten().collect())
                    .reshape([k, 3])?;
                Ok(Some((v, f).into_pyobject(py)?.into_any()))
            }
            LiveSurface::Image(img) => {
                let (w, h) = (img.width() as usize, img.height() as usize);
                Ok(Some(
                    PyArray1::from_vec(py, img.into_raw())
                        .reshape([h, w, 3])?
                        .into_any(),
                ))
            }
        }
    }

    /// θ of the newest frame (float64), `None` before the first.
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        Ok(self
            .with(|d| Ok(d.theta()))?
            .map(|theta| theta.into_pyarray(py)))
    }

    /// The newest frame's measured error: the median `|f|` of the vertices it
    /// evaluated (about their distance from the exact surface; `None` for exact
    /// frames and images).
    #[getter]
    fn error(&self) -> PyResult<Option<f64>> {
        self.with(|d| Ok(d.remarks().0))
    }

    /// What the newest frame says of itself: a preview off the surface by more than
    /// 0.003, no surface at θ, a failed refresh (`None`: nothing).
    #[getter]
    fn note(&self) -> PyResult<Option<String>> {
        self.with(|d| Ok(d.remarks().1))
    }

    /// Frames made so far.
    #[getter]
    fn frames(&self) -> PyResult<usize> {
        self.with(|d| Ok(d.frames()))
    }

    /// Ends the drag at `target` (the last one moved to when omitted) and solves it
    /// as one edit from its start: the `EditResult`, as `Model.edit` returns.
    #[pyo3(signature = (target=None))]
    fn release(&self, py: Python<'_>, target: Option<Vec<f64>>) -> PyResult<EditResult> {
        let drag = self.take()?;
        let released = py.detach(|| drag.release(target)).or_raise()?;
        let r = released.ok_or_else(|| PyValueError::new_err("the live drag was cancelled"))?;
        self.model
            .borrow(py)
            .edit_result(py, &self.start, &self.what, self.method, &r.result)
    }

    /// Stops the drag; nothing is solved.
    fn cancel(&self, py: Python<'_>) -> PyResult<()> {
        let drag = self.take()?;
        py.detach(|| drag.cancel()).or_raise()
    }

    fn __repr__(&self) -> String {
        let state = match idrag_files::lock(&self.drag).as_ref() {
            Some(d) => format!("{} frames", d.frames()),
            None => "ended".into(),
        };
        format!("<idrag.LiveDrag {} ({state})>", self.what)
    }
}
