//! The long calls: `gen` (a dataset), `train` (a run directory), `reconstruct` (a
//! code fitted to a new shape) and `eval` (decoded shapes scored against their
//! ground truth). Each is the command of the same name, run without the GIL and
//! watched ([`Watch`]): a progress callback gets a dict per step, and Ctrl-C stops
//! it cleanly.

use crate::errors::{OrRaise, choice};
use crate::model::{Model, path_text, to_python};
use crate::watch::Watch;
use idrag_app::ModelSource;
use idrag_app::data::{DatasetSource, TrainOverrides, TrainRequest};
use idrag_app::device::DeviceSpec;
use idrag_app::eval::{EvalOptions, Set};
use idrag_datasets_gen::{GenerateOptions, Shard};
use idrag_train::{ReconstructConfig, ReconstructSolver};
use numpy::PyArray1;
use numpy::prelude::*;
use pyo3::prelude::*;
use std::path::PathBuf;

/// Generates DeepSDF training samples (`idrag gen`): `count` random instances of a
/// procedural `family` (a built-in name such as "table", "vase", "glyph", or a
/// model JSON file), `samples` signed-distance samples each, into the dataset
/// directory `out` (.npz per shape + manifest.json). The same seed gives the same
/// files; a rerun resumes, skipping finished shapes. Ctrl-C stops after the shape
/// in progress (the manifest lists those made) and raises KeyboardInterrupt.
///
/// Returns the manifest as a dict.
#[pyfunction(name = "gen")]
#[pyo3(signature = (family, count, out, samples=500_000, seed=0, resolution=idrag_datasets_gen::DEFAULT_RESOLUTION, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn gen_samples(
    py: Python<'_>,
    family: PathBuf,
    count: usize,
    out: PathBuf,
    samples: usize,
    seed: u64,
    resolution: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let family = path_text(&family, "family")?;
    let watch = Watch::new(py, progress)?;
    let options = GenerateOptions {
        // The manifest's recipe as the command line that makes the same files.
        command: format!(
            "idrag gen model --model {} --count {count} --samples {samples} --seed {seed} --resolution {resolution}",
            idrag_app::shell_word(&family)
        ),
        out,
        samples,
        seed,
        resolution,
        shard: Shard::WHOLE,
        add: false,
        stop: Some(watch.stop.clone()),
    };
    let source = DatasetSource::Family {
        model: family,
        count,
    };
    let manifest = py.detach(|| {
        idrag_app::data::generate(
            &source,
            &options,
            &mut |done, total, name, skipped| {
                watch.tell("gen", |d| {
                    d.set_item("done", done)?;
                    d.set_item("total", total)?;
                    d.set_item("name", name)?;
                    d.set_item("skipped", skipped)
                })
            },
            &mut |warning| watch.tell("warning", |d| d.set_item("message", warning)),
        )
    });
    let manifest = watch.finish(py, manifest.or_raise())?;
    to_python(py, &manifest)
}

/// Trains a SIREN DeepSDF auto-decoder on a dataset directory (`idrag train`) into
/// the run directory `out` (config.json, checkpoints, train_log.csv, loss.png).
///
/// config: a training config JSON file (default: docs/training.md's settings for the
///     data's dimension); epochs, seed: overrides. device: "flex" (the CPU), or a
///     GPU device as `idrag devices` lists them. resume: continue the run in `out`.
/// progress: called with a dict per step, epoch and checkpoint.
///
/// Ctrl-C finishes the epoch in progress, writes a checkpoint and raises
/// KeyboardInterrupt: `resume=True` continues the run exactly. Returns a summary
/// dict (epochs, loss, l1, lipschitz_bound, seconds, checkpoint, stopped).
#[pyfunction]
#[pyo3(signature = (data, out, config=None, epochs=None, seed=None, device="flex", resume=false, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    data: PathBuf,
    out: PathBuf,
    config: Option<PathBuf>,
    epochs: Option<usize>,
    seed: Option<u64>,
    device: &str,
    resume: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let request = TrainRequest {
        data,
        run: out,
        config,
        overrides: TrainOverrides {
            epochs,
            seed,
            engine: None,
        },
        devices: vec![device_spec(device)?],
        resume,
    };
    let watch = Watch::new(py, progress)?;
    let summary = py.detach(|| {
        let plan = request.plan()?;
        if let Some(note) = &plan.note {
            watch.tell("note", |d| d.set_item("message", note));
        }
        let run = plan.run(&request, Some(&watch.stop));
        idrag_app::data::train(&run, &mut |ev| watch.tell_event(&ev))
    });
    let s = watch.finish(py, summary.or_raise())?;
    to_python(
        py,
        &serde_json::json!({
            "epochs": s.epochs, "loss": s.last.loss, "l1": s.last.l1,
            "lipschitz_bound": s.last.lipschitz_bound, "seconds": s.seconds,
            "checkpoint": s.checkpoint, "stopped": s.stopped,
        }),
    )
}

/// A latent code fitted to a shape: the code, the fit's last loss, iterations and
/// seconds, and the checkpoint's model at that code.
#[pyclass(module = "idrag", frozen)]
pub struct Reconstruction {
    /// The fitted code (float32).
    #[pyo3(get)]
    latent: Py<PyArray1<f32>>,
    #[pyo3(get)]
    loss: f64,
    #[pyo3(get)]
    iterations: usize,
    #[pyo3(get)]
    seconds: f64,
    /// The decoder at the fitted code.
    #[pyo3(get)]
    model: Py<Model>,
}

#[pymethods]
impl Reconstruction {
    fn __repr__(&self) -> String {
        format!(
            "<idrag.Reconstruction loss {:.6} in {} iterations ({:.2} s)>",
            self.loss, self.iterations, self.seconds
        )
    }
}

/// Fits a latent code to an unseen shape's samples (.npz with pos and neg) with the
/// checkpoint's weights frozen (`idrag reconstruct`). solver: "lm"
/// (Levenberg–Marquardt on the decoder kernel) or "adam" (DeepSDF's). With `out`,
/// writes latent.json, shape.png and (3D) shape.obj there as the command does.
#[pyfunction]
#[pyo3(signature = (checkpoint, samples, out=None, solver="lm", iterations=None, seed=0, device="flex", progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn reconstruct(
    py: Python<'_>,
    checkpoint: PathBuf,
    samples: PathBuf,
    out: Option<PathBuf>,
    solver: &str,
    iterations: Option<usize>,
    seed: u64,
    device: &str,
    progress: Option<Py<PyAny>>,
) -> PyResult<Reconstruction> {
    let config = ReconstructConfig {
        seed,
        ..fit_config(solver, iterations)?
    };
    let spec = device_spec(device)?;
    let name = path_text(&checkpoint, "checkpoint")?;
    let watch = Watch::new(py, progress)?;
    let fitted = py.detach(|| {
        let device = idrag_app::reconstruct::fit_device(spec, &config, true)?;
        let mut tell = |i: usize, loss: f64| {
            watch.tell("fit", |d| {
                d.set_item("iteration", i)?;
                d.set_item("loss", loss)
            })
        };
        let (latent, loss, iterations, seconds) = match out {
            Some(out) => {
                let o = idrag_app::reconstruct::ReconstructOptions {
                    checkpoint: checkpoint.clone(),
                    samples,
                    out,
                    config: config.clone(),
                };
                let r = idrag_app::reconstruct::reconstruct(&o, &device, &mut tell)?;
                (r.latent, r.loss, r.iterations, r.seconds)
            }
            None => {
                let f = idrag_app::reconstruct::fit(
                    &checkpoint,
                    &samples,
                    &config,
                    &device,
                    &mut tell,
                )?;
                (f.latent, f.loss, f.iterations, f.seconds)
            }
        };
        let model = idrag_app::open_editable(&ModelSource {
            model: name.clone(),
            code: Some(latent.clone()),
            ..Default::default()
        })?;
        Ok::<_, idrag_app::AppError>((latent, loss, iterations, seconds, model))
    });
    let (latent, loss, iterations, seconds, model) = watch.finish(py, fitted.or_raise())?;
    Ok(Reconstruction {
        latent: latent.into_pyarray(py).unbind(),
        loss,
        iterations,
        seconds,
        model: Py::new(py, Model::of(model, format!("{name}, fitted code")))?,
    })
}

/// Scores decoded shapes against their dataset's ground truth (`idrag eval`): IoU
/// (2D) or Chamfer distance (3D) of at most `shapes` training shapes and, given
/// `data`, of every held-out shape there after fitting its code. Returns the report
/// `idrag eval --json` prints, as a dict.
#[pyfunction(name = "eval")]
#[pyo3(signature = (checkpoint, data=None, shapes=16, resolution=128, solver="lm", iterations=None, device="flex", progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    py: Python<'_>,
    checkpoint: PathBuf,
    data: Option<PathBuf>,
    shapes: usize,
    resolution: usize,
    solver: &str,
    iterations: Option<usize>,
    device: &str,
    progress: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    idrag_limits::EVAL_RESOLUTION
        .check("resolution", resolution)
        .or_raise()?;
    let o = EvalOptions {
        checkpoint,
        held_out: data,
        shapes,
        resolution,
        fit: fit_config(solver, iterations)?,
        device: device_spec(device)?,
        shard: Shard::WHOLE,
    };
    let watch = Watch::new(py, progress)?;
    let report = py.detach(|| {
        idrag_app::eval::evaluate(&o, &mut |set, done, of| {
            watch.tell("eval", |d| {
                d.set_item(
                    "set",
                    if set == Set::Train {
                        "train"
                    } else {
                        "held_out"
                    },
                )?;
                d.set_item("done", done)?;
                d.set_item("total", of)
            })
        })
    });
    let report = watch.finish(py, report.or_raise())?;
    to_python(py, &report.to_json())
}

fn device_spec(text: &str) -> PyResult<DeviceSpec> {
    text.parse().or_raise()
}

fn fit_config(solver: &str, iterations: Option<usize>) -> PyResult<ReconstructConfig> {
    let solver = choice(
        "solver",
        solver,
        &[
            ("lm", ReconstructSolver::Lm),
            ("adam", ReconstructSolver::Adam),
        ],
    )?;
    let mut c = ReconstructConfig::of(solver);
    if let Some(n) = iterations {
        idrag_limits::ITERATIONS.check("iterations", n).or_raise()?;
        c.iterations = n;
    }
    Ok(c)
}
