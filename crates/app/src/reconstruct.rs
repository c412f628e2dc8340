//! `idrag reconstruct`: a latent code fitted to an unseen shape's samples with the
//! decoder's weights frozen (DeepSDF's auto-decoding, docs/training.md), written as
//! `latent.json` (readable by `--latent`), `shape.png` and, in 3D, `shape.obj`.

use crate::bundle::{refuse_overwriting, save_json, save_png, surface};
use crate::eval::picture;
use crate::{Context, Result};
use burn::tensor::Device;
use idrag_model::ShapeDecoder;
use idrag_train::ReconstructConfig;
use std::path::{Path, PathBuf};

/// The autodiff device latent fits run on, brought up: `spec`, refused when no fit
/// would use it (there is nothing to fit, or Levenberg–Marquardt fits on the CPU
/// kernel), so that a device asked for is never silently ignored.
pub fn fit_device(
    spec: crate::device::DeviceSpec,
    config: &ReconstructConfig,
    fits: bool,
) -> Result<Device> {
    if spec != crate::device::DeviceSpec::default() {
        let unused = if !fits {
            Some("nothing is fitted (no held-out shapes)")
        } else if config.solver == idrag_train::ReconstructSolver::Lm {
            Some("Levenberg–Marquardt fits on the CPU kernel; the device is for the Adam solver")
        } else {
            None
        };
        if let Some(why) = unused {
            return Err(crate::AppError::input(
                "device",
                format!("`{spec}` would not be used: {why}"),
            ));
        }
    }
    spec.device(true)
}

/// What to fit.
#[derive(Clone, Debug)]
pub struct ReconstructOptions {
    pub checkpoint: PathBuf,
    /// DeepSDF samples of the shape (`.npz` with `pos` and `neg`).
    pub samples: PathBuf,
    /// Output directory.
    pub out: PathBuf,
    pub config: ReconstructConfig,
}

/// The fitted code and where it went.
pub struct Reconstruction {
    pub latent: Vec<f32>,
    pub loss: f64,
    /// Fit iterations and seconds (the fit alone, not the files).
    pub iterations: usize,
    pub seconds: f64,
    pub latent_file: PathBuf,
}

/// Every shape of a dataset (or of one part of it), each fitted into `out/NAME/` as
/// [`reconstruct`] fits one.
#[derive(Clone, Debug)]
pub struct DatasetReconstructOptions {
    pub checkpoint: PathBuf,
    /// A dataset directory (from `idrag gen`).
    pub data: PathBuf,
    pub out: PathBuf,
    pub config: ReconstructConfig,
    /// Which part of the dataset's shapes to fit.
    pub shard: idrag_datasets_gen::Shard,
}

/// Fits the shapes of a dataset's part in order; `progress` gets (done, of, name)
/// before each fit and once more at the end.
pub fn reconstruct_dataset(
    o: &DatasetReconstructOptions,
    device: &Device,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<Vec<(String, Reconstruction)>> {
    let manifest = idrag_datasets_gen::Manifest::load(&o.data)?;
    let part = &manifest.shapes[o.shard.range(manifest.shapes.len())];
    let mut done = Vec::new();
    for (k, e) in part.iter().enumerate() {
        progress(k, part.len(), &e.name);
        let one = ReconstructOptions {
            checkpoint: o.checkpoint.clone(),
            samples: idrag_datasets_gen::Manifest::checked_file(&o.data, e)?,
            out: o.out.join(&e.name),
            config: o.config.clone(),
        };
        let rec = reconstruct(&one, device, &mut |_, _| {})
            .with_context(|| format!("shape `{}`", e.name))?;
        done.push((e.name.clone(), rec));
    }
    progress(part.len(), part.len(), "");
    Ok(done)
}

/// A latent code fitted to one shape's samples, before anything is written.
pub struct Fit {
    pub latent: Vec<f32>,
    /// The last iteration's loss.
    pub loss: f64,
    pub iterations: usize,
    pub seconds: f64,
    /// The checkpoint whose decoder was fitted, on the fit's device.
    pub checkpoint: idrag_model::Checkpoint,
}

/// Fits a code to `samples` (`.npz` with `pos` and `neg`) with the decoder of
/// `checkpoint` frozen; `device` is an autodiff device, `progress` gets
/// (iteration, loss).
pub fn fit(
    checkpoint: &Path,
    samples: &Path,
    config: &ReconstructConfig,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Fit> {
    let run = crate::shipped::locate(checkpoint)?;
    let ck = idrag_model::Checkpoint::load(&run, device).context("loading the checkpoint")?;
    let samples = idrag_train::read_samples(samples, ck.config.dim)?;
    let rec = idrag_train::reconstruct(&ck.decoder, &samples, config, device, progress)?;
    Ok(Fit {
        loss: rec.losses.last().copied().unwrap_or(f64::NAN),
        latent: rec.latent,
        iterations: rec.iterations,
        seconds: rec.seconds,
        checkpoint: ck,
    })
}

/// Fits ([`fit`]) and writes; `device` is an autodiff device, `progress` gets
/// (iteration, loss).
pub fn reconstruct(
    o: &ReconstructOptions,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Reconstruction> {
    let outputs = ["latent.json", "shape.png", "shape.obj"].map(|n| o.out.join(n));
    refuse_overwriting(&outputs, std::slice::from_ref(&o.samples))?;
    let fit = fit(&o.checkpoint, &o.samples, &o.config, device, progress)?;
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create `{}`", o.out.display()))?;
    let latent_file = o.out.join("latent.json");
    save_json(
        &serde_json::json!({
            "latent": fit.latent, "loss": fit.loss, "samples": o.samples, "config": o.config,
            "seconds": fit.seconds,
        }),
        &latent_file,
    )?;
    // The fast value path reads the weights it is given, whichever device holds them.
    let field = ShapeDecoder::of(&fit.checkpoint.decoder, &fit.latent);
    save_png(&picture(&field, 512), &o.out.join("shape.png"))?;
    if fit.checkpoint.config.dim == 3 {
        surface(&field, 128)?.save_obj(&o.out.join("shape.obj"))?;
    }
    Ok(Reconstruction {
        iterations: fit.iterations,
        seconds: fit.seconds,
        loss: fit.loss,
        latent: fit.latent,
        latent_file,
    })
}
