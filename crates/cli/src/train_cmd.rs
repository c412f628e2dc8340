//! `idrag train` and `idrag reconstruct`.

use crate::commands::{ReconstructArgs, TrainArgs};
use crate::progress::bar;
use anyhow::{Context, Result};
use idrag_model::ShapeDecoder;
use idrag_render::{Camera, Sdf};
use idrag_train::{ReconstructConfig, TrainConfig, TrainEvent};

pub fn train(a: TrainArgs) -> Result<()> {
    let device = a.device.device(true)?;
    let dim = idrag_datasets::Manifest::load(&a.data)
        .with_context(|| format!("dataset `{}`", a.data.display()))?
        .dim as usize;
    let mut config = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config `{}`", p.display()))?;
            TrainConfig::from_json(&text, dim)
                .with_context(|| format!("config `{}`", p.display()))?
        }
        None => TrainConfig::new(dim),
    };
    if let Some(e) = a.epochs {
        config.epochs = e;
    }
    if let Some(s) = a.seed {
        config.seed = s;
    }
    if let Some(e) = a.engine {
        config.engine = e.into();
    }
    let pb = bar(config.epochs as u64, "training");
    let mut steps = 1;
    let summary = idrag_train::train(&a.data, &a.out, &config, a.resume, &device, &mut |ev| match ev {
        TrainEvent::Start { first_epoch, epochs, steps_per_epoch, shapes, params } => {
            steps = steps_per_epoch;
            pb.set_length(epochs as u64);
            pb.set_position(first_epoch as u64);
            pb.println(format!(
                "{shapes} shapes, {params} weights, {steps_per_epoch} steps per epoch, epochs {first_epoch}..{epochs}"
            ));
        }
        TrainEvent::Step { epoch, step, loss, samples_per_second } => {
            pb.set_message(format!("e{} {}/{steps} loss {loss:.5} {samples_per_second:.0}/s", epoch + 1, step + 1));
        }
        TrainEvent::Epoch(r) => {
            pb.set_position(r.epoch as u64);
            pb.set_message(format!("loss {:.5} L1 {:.5} {:.0}/s", r.loss, r.l1, r.samples_per_second));
        }
        TrainEvent::Checkpoint { epoch, dir } => {
            pb.println(format!("epoch {epoch}: checkpoint {}", dir.display()));
        }
    })
    .with_context(|| format!("training on `{}` into `{}`", a.data.display(), a.out.display()))?;
    pb.finish_and_clear();
    println!(
        "trained {} epochs in {:.1} s: loss {:.6} (clamped L1 {:.6}), Lipschitz bound {:.3e}; checkpoint {}",
        summary.epochs,
        summary.seconds,
        summary.last.loss,
        summary.last.l1,
        summary.last.lipschitz_bound,
        summary.checkpoint.display()
    );
    Ok(())
}

/// Renders a decoded shape from the default camera.
pub fn picture(field: &dyn Sdf, size: u32) -> image::RgbImage {
    idrag_render::picture(field, &Camera::default(), size, size)
}

pub fn reconstruct(a: ReconstructArgs) -> Result<()> {
    let outputs = ["latent.json", "shape.png", "shape.obj"].map(|n| a.out.join(n));
    crate::fields::refuse_overwriting(&outputs, std::slice::from_ref(&a.samples))?;
    let device = a.device.device(true)?;
    let ck =
        idrag_model::Checkpoint::load(&a.checkpoint, &device).context("loading the checkpoint")?;
    let dim = ck.config.dim;
    let samples = idrag_train_samples(&a.samples, dim)?;
    let cfg = ReconstructConfig {
        iterations: a.iterations,
        seed: a.seed,
        ..Default::default()
    };
    let pb = bar(cfg.iterations as u64, "fitting");
    let rec = idrag_train::reconstruct(&ck.decoder, &samples, &cfg, &device, &mut |i, l| {
        pb.set_position(i as u64 + 1);
        pb.set_message(format!("loss {l:.5}"));
    })?;
    pb.finish_and_clear();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create `{}`", a.out.display()))?;
    let final_loss = rec.losses.last().copied().unwrap_or(f64::NAN);
    let latent_path = a.out.join("latent.json");
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "latent": rec.latent, "loss": final_loss, "samples": a.samples, "config": cfg,
    }))?;
    idrag_sdf::write_atomic(&latent_path, text.as_bytes())?;
    let plain = Device::flex();
    let decoder = idrag_model::Checkpoint::load(&a.checkpoint, &plain)?.decoder;
    let field = ShapeDecoder::of(&decoder, &rec.latent);
    let png = a.out.join("shape.png");
    crate::edit_cmd::save_png(&picture(&field, 512), &png)?;
    if dim == 3 {
        let mesh = crate::gen_cmd::mesh_field(&field, 128)?;
        let obj = a.out.join("shape.obj");
        mesh.save_obj(&obj)
            .with_context(|| format!("cannot write `{}`", obj.display()))?;
    }
    println!(
        "fit loss {final_loss:.6}; wrote {} and the shape in {}",
        latent_path.display(),
        a.out.display()
    );
    Ok(())
}

use burn::tensor::Device;

fn idrag_train_samples(path: &std::path::Path, dim: usize) -> Result<idrag_train::ShapeSamples> {
    Ok(idrag_train::read_samples(path, dim)?)
}
