//! `idrag.open` and the `Model` it returns: a procedural model, a mesh or a
//! checkpoint at a code, opened as `idrag --model … [--shape | --latent | --param]`
//! opens it, with its values and derivatives at points, its mesh, its picture and
//! its edits.

use crate::errors::{OrRaise, choice};
use crate::points::{Input, in_chunks};
use crate::watch::Watch;
use idrag_app::probe::{ProbePath, ProbeReport};
use idrag_app::view::{RenderOptions, Renderer};
use idrag_app::{Editable, ModelSource, Opened, bundle};
use idrag_drag::{Method, SolveOptions};
use idrag_mesh::{MeshOptions, MeshProgress, ZeroSet};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use std::path::{Path, PathBuf};

/// An opened model: procedural (parameters θ), neural (a checkpoint's decoder at a
/// latent code θ) or a mesh (a signed distance, no θ).
#[pyclass(module = "idrag", frozen)]
pub struct Model {
    opened: Opened,
    title: String,
}

/// Opens a model, as the command line's `--model` with `--shape`, `--latent` and
/// `--param`/`--params` opens it.
///
/// model: a built-in model name (`idrag.models()`), a model JSON file, a mesh
///     (.obj), or a checkpoint directory (`checkpoints/tables`; the shipped names
///     work from any directory).
/// shape: a checkpoint's training shape.
/// latent: a checkpoint's latent code: a file (`{"latent": [...]}`, e.g. an edit's
///     result.json) or the numbers themselves.
/// params: a procedural model's parameters: a dict of overrides
///     (`{"radius": 0.3}`) or a result.json of an earlier edit.
///
/// Raises ValueError for a bad input, OSError for a file that cannot be read.
#[pyfunction]
#[pyo3(signature = (model, shape=None, latent=None, params=None))]
pub fn open(
    py: Python<'_>,
    model: PathBuf,
    shape: Option<&Bound<'_, PyAny>>,
    latent: Option<&Bound<'_, PyAny>>,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<Model> {
    let mut source = ModelSource {
        model: path_text(&model, "model")?,
        shape: shape.map(shape_index).transpose()?,
        ..Default::default()
    };
    match params {
        None => {}
        Some(p) if p.is_instance_of::<PyDict>() => {
            for (k, v) in p.cast::<PyDict>()?.iter() {
                let value: f64 = v.extract().map_err(|_| {
                    PyTypeError::new_err(format!("params[{k}] must be a number, not {v}"))
                })?;
                source.params.push(format!("{k}={value}"));
            }
        }
        Some(p) => source.params_file = Some(p.extract::<PathBuf>()?),
    }
    match latent {
        None => {}
        Some(l) if l.is_instance_of::<PyString>() || l.hasattr("__fspath__")? => {
            source.latent = Some(l.extract::<PathBuf>()?);
        }
        Some(l) => source.code = Some(latent_numbers(l)?),
    }
    let opened = py.detach(|| idrag_app::open(&source)).or_raise()?;
    Ok(Model {
        opened,
        title: source.title(),
    })
}

/// A training shape's index: a whole number ≥ 0 (not a bool, which Python would
/// take for 0 or 1).
fn shape_index(shape: &Bound<'_, PyAny>) -> PyResult<usize> {
    let index = if shape.is_instance_of::<pyo3::types::PyBool>() {
        None
    } else {
        shape.call_method0("__index__").ok()
    };
    let Some(index) = index else {
        return Err(PyTypeError::new_err(format!(
            "shape must be a whole number (a training shape's index), not {}",
            shape.repr()?
        )));
    };
    index.extract::<usize>().map_err(|_| {
        PyValueError::new_err(format!(
            "shape must be a training shape's index, 0 or more, not {index}"
        ))
    })
}

/// A latent code given as numbers: a 1-D sequence of real numbers (a complex one
/// is refused: its imaginary part would be lost).
fn latent_numbers(latent: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
    let py = latent.py();
    let refuse = || PyTypeError::new_err("latent must be a file or a sequence of real numbers");
    let array = py
        .import("numpy")?
        .call_method1("asarray", (latent,))
        .map_err(|_| refuse())?;
    let kind: String = array.getattr("dtype")?.getattr("kind")?.extract()?;
    if kind == "c" {
        return Err(PyTypeError::new_err(
            "latent holds complex numbers; a latent code is real (its imaginary part would be lost)",
        ));
    }
    if !matches!(kind.as_str(), "f" | "i" | "u") || array.getattr("ndim")?.extract::<usize>()? != 1
    {
        return Err(refuse());
    }
    let values: Vec<f64> = array
        .call_method1("astype", ("float64",))?
        .call_method0("tolist")?
        .extract()?;
    if let Some(i) = values.iter().position(|v| !(*v as f32).is_finite()) {
        let v = values[i];
        return Err(PyValueError::new_err(if v.is_finite() {
            format!("latent[{i}] holds {v:e}, beyond float32, in which a decoder's code is held")
        } else {
            format!("latent[{i}] holds a NaN or infinite number")
        }));
    }
    Ok(values.into_iter().map(|v| v as f32).collect())
}

/// The built-in procedural models: name, dimension, description and parameters
/// (default, min, max, meaning), as `idrag models --json` prints them.
#[pyfunction]
pub fn models(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let all = idrag_app::source::builtin_models(None).or_raise()?;
    let v: Vec<serde_json::Value> = all.iter().map(idrag_app::source::model_json).collect();
    to_python(py, &serde_json::Value::Array(v))
}

/// The shipped example edits (the paper's figures and more) as `idrag examples
/// --json` lists them: name, figure, model (with shape or params), what it shows.
/// `Model.edit` takes a name as its spec.
#[pyfunction]
pub fn examples(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let all = idrag_app::examples::EXAMPLES
        .iter()
        .map(|e| e.to_json())
        .collect();
    to_python(py, &serde_json::Value::Array(all))
}

#[pymethods]
impl Model {
    /// 2 or 3.
    #[getter]
    fn dim(&self) -> usize {
        self.opened.dim()
    }

    /// The parameters an edit moves (a procedural model's θ, a decoder's latent
    /// code), as float64; empty for a mesh.
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let theta = match &self.opened {
            Opened::Editable(e) => e.theta(),
            Opened::Mesh(_) => Vec::new(),
        };
        theta.into_pyarray(py)
    }

    /// f at `points`, an (N, dim) float array: (N,) float32, on the fast value path
    /// meshing and rendering use. Ctrl-C stops a long call within a chunk of rows.
    fn values<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let input = Input::of(points, self.dim(), "points")?;
        let rows = input.rows();
        let sdf = self.opened.sdf();
        let mut values = vec![0.0f32; rows.len()];
        let watch = Watch::new(py, None)?;
        let mut out = values.as_mut_slice();
        in_chunks(py, &watch, rows.len(), |r| {
            let (chunk, rest) = std::mem::take(&mut out).split_at_mut(r.len());
            sdf.eval_batch(&rows[r], chunk);
            out = rest;
        });
        watch.finish(py, Ok(()))?;
        Ok(PyArray1::from_vec(py, values))
    }

    /// ∇ₓf at `points`, an (N, dim) float array: (N, dim) float32 (the value
    /// path's gradients: analytic for decoders and procedural models, central
    /// differences for meshes). Ctrl-C stops a long call within a chunk of rows.
    fn gradients<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let dim = self.dim();
        let input = Input::of(points, dim, "points")?;
        let rows = input.rows();
        let n = rows.len();
        let sdf = self.opened.sdf();
        let mut gradients = Vec::with_capacity(n * dim);
        let watch = Watch::new(py, None)?;
        in_chunks(py, &watch, n, |r| {
            let mut values = vec![0.0; r.len()];
            let mut g = vec![[0.0f32; 3]; r.len()];
            sdf.gradient_batch(&rows[r], &mut values, &mut g);
            gradients.extend(g.iter().flat_map(|row| row[..dim].iter().copied()));
        });
        watch.finish(py, Ok(()))?;
        PyArray1::from_vec(py, gradients).reshape([n, dim])
    }

    /// The principal curvatures at `points` (3D: (N, 2) with κ₁ ≥ κ₂; 2D: (N, 1)),
    /// float64, convex positive, as `idrag probe` gives them (`path`: "reference",
    /// burn's autodiff; "fast", a decoder's forward-mode jets).
    #[pyo3(signature = (points, path="reference"))]
    fn curvatures<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        path: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let report = self.probe_report(py, points, path)?;
        let k = self.dim() - 1;
        let flat: Vec<f64> = report
            .points
            .iter()
            .flat_map(|p| p.curvatures.clone())
            .collect();
        PyArray1::from_vec(py, flat).reshape([report.points.len(), k])
    }

    /// Everything `idrag probe --json` reports at `points`, as arrays: `value` (N,),
    /// `gradient` (N, dim), `hessian` (N, dim, dim), `normal` (N, dim),
    /// `curvatures` (N, dim − 1), float64.
    #[pyo3(signature = (points, path="reference"))]
    fn probe<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        path: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let report = self.probe_report(py, points, path)?;
        let (n, d) = (report.points.len(), self.dim());
        let out = PyDict::new(py);
        let p = &report.points;
        let column = |f: &dyn Fn(&idrag_field::Probe) -> Vec<f64>| -> Vec<f64> {
            p.iter().flat_map(f).collect()
        };
        out.set_item("value", PyArray1::from_vec(py, column(&|q| vec![q.value])))?;
        out.set_item(
            "gradient",
            PyArray1::from_vec(py, column(&|q| q.gradient.clone())).reshape([n, d])?,
        )?;
        out.set_item(
            "hessian",
            PyArray1::from_vec(py, column(&|q| q.hessian.concat())).reshape([n, d, d])?,
        )?;
        out.set_item(
            "normal",
            PyArray1::from_vec(py, column(&|q| q.normal.clone())).reshape([n, d])?,
        )?;
        out.set_item(
            "curvatures",
            PyArray1::from_vec(py, column(&|q| q.curvatures.clone())).reshape([n, d - 1])?,
        )?;
        out.set_item("path", report.path)?;
        Ok(out)
    }

    /// The zero set by marching cubes (2D: marching squares) on a grid of
    /// `resolution` cells per side, as `idrag mesh` makes it: `(vertices, faces)`,
    /// (V, 3) float32 and (F, 3) uint32; in 2D `(points, segments)`, (V, 2) and
    /// (S, 2). `progress` (optional) is called with a dict per refinement level.
    #[pyo3(signature = (resolution=128, progress=None))]
    fn mesh<'py>(
        &self,
        py: Python<'py>,
        resolution: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        idrag_limits::GRID_RESOLUTION
            .check("resolution", resolution)
            .or_raise()?;
        let watch = Watch::new(py, progress)?;
        let sdf = self.opened.sdf();
        let meshed = py.detach(|| {
            idrag_mesh::mesh_zero_set(
                sdf.as_ref(),
                &MeshOptions::at(resolution),
                &mut |p: MeshProgress| {
                    watch.tell("mesh", |d| {
                        d.set_item("level", p.level)?;
                        d.set_item("evaluated", p.evaluated)
                    })
                },
            )
        });
        let meshed = watch.finish(py, meshed.or_raise())?;
        Ok(match meshed.zero_set {
            ZeroSet::Surface(m) => (
                rows(py, m.vertices.concat(), 3)?,
                rows(py, m.faces.concat(), 3)?,
            ),
            ZeroSet::Contour(c) => (
                rows(py, c.points.concat(), 2)?,
                rows(py, c.segments.concat(), 2)?,
            ),
        })
    }

    /// A picture, as `idrag render` draws it: (height, width, 3) uint8. 2D: the
    /// field with its contour; 3D: the adaptive mesh shaded by ∇f, from a camera
    /// orbiting `orbit` degrees about the vertical axis at `elevation` degrees.
    #[pyo3(signature = (size=(512, 512), orbit=35.0, elevation=20.0, distance=3.2))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        size: (u32, u32),
        orbit: f32,
        elevation: f32,
        distance: f32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let (width, height) = size;
        for (what, v) in [("size width", width), ("size height", height)] {
            idrag_limits::IMAGE_SIZE
                .check(what, v as usize)
                .or_raise()?;
        }
        let o = RenderOptions {
            width,
            height,
            camera: idrag_render::Camera {
                orbit_deg: orbit,
                elevation_deg: elevation,
                distance,
                ..Default::default()
            },
            renderer: Renderer::Mesh,
            resolution: None,
        };
        let img = py.detach(|| idrag_app::view::render(&self.opened, &o));
        PyArray1::from_vec(py, img.into_raw()).reshape([height as usize, width as usize, 3])
    }

    /// Runs an edit with the full method (level set, orientation, curvature, …):
    /// `spec` is an edit file's JSON as a dict, an edit file, or a shipped example's
    /// name (`idrag.examples()`). `progress` (optional) is called with a dict per
    /// iteration. Ctrl-C stops the solve and raises KeyboardInterrupt.
    #[pyo3(signature = (spec, progress=None))]
    fn edit(
        &self,
        py: Python<'_>,
        spec: &Bound<'_, PyAny>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<EditResult> {
        self.run_edit(py, spec, Method::Full, progress)
    }

    /// The same edit with the baseline: level-set terms only (libfive's drag).
    #[pyo3(signature = (spec, progress=None))]
    fn baseline(
        &self,
        py: Python<'_>,
        spec: &Bound<'_, PyAny>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<EditResult> {
        self.run_edit(py, spec, Method::Baseline, progress)
    }

    /// Starts a live drag of constraint `drag` of `spec` (a drag whose target is
    /// where the drag starts) with the full method (`baseline=True`: the level set
    /// only), the loop the studio runs, on a thread of its own: `.move(target)`,
    /// `.frame()`, `.release()`, `.cancel()` (see `LiveDrag`).
    #[pyo3(signature = (spec, drag=0, baseline=false))]
    fn live(
        slf: Bound<'_, Self>,
        spec: &Bound<'_, PyAny>,
        drag: usize,
        baseline: bool,
    ) -> PyResult<crate::live::LiveDrag> {
        crate::live::LiveDrag::start(slf, spec, drag, Method::baseline_if(baseline))
    }

    fn __repr__(&self) -> String {
        format!("<idrag.Model {} ({}D)>", self.title, self.dim())
    }
}

impl Model {
    fn editable(&self) -> PyResult<&Editable> {
        match &self.opened {
            Opened::Editable(e) => Ok(e),
            Opened::Mesh(m) => Err(PyValueError::new_err(format!(
                "`{}` is a mesh: it has no parameters to edit; edit a procedural model or a checkpoint",
                m.path.display()
            ))),
        }
    }

    fn probe_report(
        &self,
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        path: &str,
    ) -> PyResult<ProbeReport> {
        let path = choice(
            "path",
            path,
            &[
                ("reference", ProbePath::Reference),
                ("fast", ProbePath::Fast),
            ],
        )?;
        let rows = Input::of(points, self.dim(), "points")?.rows_f64();
        py.detach(|| idrag_app::probe::probe_points(&self.opened, &rows, path))
            .or_raise()
    }

    /// The model at its θ with `spec` read (a dict, an edit file or an example's
    /// name) and resolved on it, and what the spec was (for titles).
    pub(crate) fn read_spec(
        &self,
        spec: &Bound<'_, PyAny>,
    ) -> PyResult<(Editable, idrag_drag::EditSpec, String)> {
        let editable = self.editable()?;
        let (text, what) = if spec.is_instance_of::<PyDict>() {
            let json = crate::spec::spec_json(spec, "spec")?;
            (json.to_string(), "edit spec".to_string())
        } else {
            let path: PathBuf = spec.extract().map_err(|_| {
                PyTypeError::new_err(
                    "spec must be a dict (an edit file's JSON), an edit file or an example's name",
                )
            })?;
            bundle::spec_text(&path).or_raise()?
        };
        let mut model = editable.at(&editable.theta());
        let spec = bundle::parse_spec(&text, &what, &mut model).or_raise()?;
        Ok((model, spec, what))
    }

    /// An edit's result as Python sees it: θ, the report, the model at θ.
    pub(crate) fn edit_result(
        &self,
        py: Python<'_>,
        model: &Editable,
        what: &str,
        method: Method,
        r: &idrag_drag::EditResult,
    ) -> PyResult<EditResult> {
        let name = if method == Method::Baseline {
            "baseline"
        } else {
            "edit"
        };
        let after = Model {
            title: format!("{} after {what}", self.title),
            opened: Opened::Editable(model.at(&r.theta)),
        };
        Ok(EditResult {
            summary: bundle::summary(name, r),
            theta: r.theta.clone().into_pyarray(py).unbind(),
            report: to_python(py, &r.report)?,
            model: Py::new(py, after)?,
        })
    }

    fn run_edit(
        &self,
        py: Python<'_>,
        spec: &Bound<'_, PyAny>,
        method: Method,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<EditResult> {
        let (model, spec, what) = self.read_spec(spec)?;
        let watch = Watch::new(py, progress)?;
        let result = py.detach(|| {
            let options = SolveOptions {
                method,
                progress: Some(&mut |i, n, e| {
                    watch.tell("edit", |d| {
                        d.set_item("iteration", i)?;
                        d.set_item("iterations", n)?;
                        d.set_item("energy", e)
                    })
                }),
                cancel: Some(&watch.stop),
            };
            bundle::run_edit(&model, &spec, options).map(|e| e.result)
        });
        let r = watch.finish(py, result.or_raise())?;
        self.edit_result(py, &model, &what, method, &r)
    }
}

/// An edit's outcome: θ after it, its report (energies, constraints, stop reason,
/// as report.json holds it) and the model at that θ.
#[pyclass(module = "idrag", frozen)]
pub struct EditResult {
    /// θ after the edit (float64).
    #[pyo3(get)]
    theta: Py<PyArray1<f64>>,
    /// The report as a dict (the edit bundle's report.json).
    #[pyo3(get)]
    report: Py<PyAny>,
    /// The model at the new θ.
    #[pyo3(get)]
    model: Py<Model>,
    /// One line: energies, iterations, why it stopped, each constraint's residual.
    #[pyo3(get)]
    summary: String,
}

#[pymethods]
impl EditResult {
    fn __repr__(&self) -> String {
        format!("<idrag.EditResult {}>", self.summary)
    }
}

impl Model {
    /// A model for a front end of this crate (a reconstruction's fitted code).
    pub fn of(editable: Editable, title: String) -> Model {
        Model {
            opened: Opened::Editable(editable),
            title,
        }
    }
}

/// A flat buffer as an (N, width) array.
fn rows<'py, T: numpy::Element>(
    py: Python<'py>,
    flat: Vec<T>,
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let n = flat.len() / width;
    Ok(PyArray1::from_vec(py, flat).reshape([n, width])?.into_any())
}

/// A path as the library takes it (text).
pub fn path_text(p: &Path, what: &str) -> PyResult<String> {
    p.to_str()
        .map(str::to_string)
        .ok_or_else(|| PyValueError::new_err(format!("{what} `{}` is not UTF-8", p.display())))
}

/// A value's JSON form as Python objects (dicts, lists, floats), through `json.loads`.
pub fn to_python(py: Python<'_>, v: &impl serde::Serialize) -> PyResult<Py<PyAny>> {
    let text = serde_json::to_string(v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}
