//! How well a decoder represents its shapes: each decoded training shape (and each
//! held-out shape, its latent fitted with frozen weights) scored against the true
//! shape its dataset's manifest names — IoU of the inside regions in 2D, Chamfer
//! distance (mean of plain distances) between meshes in 3D — and the straight path
//! between two latent codes.

use crate::bundle::{save_json, save_png, surface};
use crate::{Context, Result, invalid, refuse};
use burn::tensor::Device;
use idrag_datasets_gen::{Manifest, ShapeEntry};
use idrag_mesh::{Mesh, MeshDistance, chamfer, iou_from_inside};
use idrag_model::{DecoderNet, ShapeDecoder};
use idrag_render::{Camera, captioned};
use idrag_sdf::{FnSdf, Sdf};
use idrag_train::{ReconstructConfig, decode_grid};
use std::path::PathBuf;
use std::sync::Arc;

/// The true shape of a dataset entry, as a field whose sign is exact: the font's
/// glyph, the mesh, or the procedural family at the entry's parameters (a family
/// that is not built in comes from the model JSON the manifest carries).
pub fn truth(manifest: &Manifest, entry: &ShapeEntry, dim: usize) -> Result<Box<dyn Sdf>> {
    let source = |what: &str| match &entry.source {
        Some(s) => Ok(PathBuf::from(s)),
        None => invalid!(
            "shape `{}`: a {what} entry without its source file",
            entry.name
        ),
    };
    match entry.family.as_str() {
        "font" => {
            let ch = entry.character.unwrap_or('a');
            let outline = idrag_datasets_gen::load_glyph(&source("font")?, ch)?;
            Ok(Box::new(FnSdf::new(2, move |p: [f32; 3]| {
                outline.signed_distance([p[0] as f64, p[1] as f64]) as f32
            })))
        }
        "mesh" => {
            let (mut m, _) = Mesh::load_obj(&source("mesh")?)?;
            m.normalise_unit_ball()?;
            let d = MeshDistance::new(&m);
            Ok(Box::new(FnSdf::new(3, move |p| d.signed_distance(p))))
        }
        fam => {
            let model = idrag_datasets_gen::family_model(manifest, fam)
                .with_context(|| format!("shape `{}`", entry.name))?;
            let theta: Vec<f32> = model
                .params
                .iter()
                .map(|p| entry.params.get(&p.name).copied().unwrap_or(p.default) as f32)
                .collect();
            if model.dim as usize != dim {
                return invalid!("shape `{}` is {}D", entry.name, model.dim);
            }
            Ok(Box::new(FnSdf::new(model.dim, move |p| {
                model.eval_f32(&theta, p)
            })))
        }
    }
}

/// IoU (2D) or Chamfer (3D, mean distance) between a decoded code and the truth;
/// an error naming the shape when it is not a number (an empty mesh).
pub fn score(
    net: &Arc<DecoderNet>,
    code: &[f32],
    truth: &dyn Sdf,
    resolution: usize,
    entry: &ShapeEntry,
) -> Result<f64> {
    let field = ShapeDecoder::new(net.clone(), code);
    let (v, metric) = if net.dim == 2 {
        let v = decode_grid(&field, resolution);
        let n = resolution + 1;
        let h = 2.0 / resolution as f32;
        let pts: Vec<[f32; 3]> = (0..n * n)
            .map(|i| [-1.0 + h * (i % n) as f32, -1.0 + h * (i / n) as f32, 0.0])
            .collect();
        let mut t = vec![0.0; pts.len()];
        truth.eval_batch(&pts, &mut t);
        let a: Vec<bool> = v.iter().map(|x| *x < 0.0).collect();
        let b: Vec<bool> = t.iter().map(|x| *x < 0.0).collect();
        (iou_from_inside(&a, &b), "IoU")
    } else {
        let m = surface(&field, resolution)?;
        let t = surface(truth, resolution)?;
        (
            chamfer(&m, &t, idrag_mesh::Sampling::DEFAULT).chamfer_l1,
            "Chamfer distance",
        )
    };
    if !v.is_finite() {
        return invalid!(
            "shape `{}`: the {metric} is {v} (is the decoded or the true shape empty in the domain?)",
            entry.name
        );
    }
    Ok(v)
}

/// What `idrag eval` scores.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub checkpoint: PathBuf,
    /// Held-out shapes, each fitted with frozen weights.
    pub held_out: Option<PathBuf>,
    /// At most this many training shapes, evenly spread.
    pub shapes: usize,
    /// Grid cells per side (2D IoU grid, 3D marching cubes).
    pub resolution: usize,
    /// How the held-out shapes' codes are fitted.
    pub fit: ReconstructConfig,
    /// Where a `ReconstructSolver::Adam` fit computes.
    pub device: crate::device::DeviceSpec,
    /// Which part of the shapes (training picks and held-out shapes alike) to score.
    pub shard: idrag_datasets_gen::Shard,
}

/// Which set a scored shape is from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Set {
    Train,
    HeldOut,
}

/// One scored shape.
#[derive(Clone, Debug)]
pub struct EvalRow {
    pub set: Set,
    /// The training shape's index.
    pub index: Option<usize>,
    pub name: String,
    pub score: f64,
    /// The held-out fit's last loss.
    pub fit_loss: Option<f64>,
    /// Held-out shapes: the fit's seconds.
    pub fit_seconds: Option<f64>,
}

/// Every score and the means.
#[derive(Clone, Debug)]
pub struct EvalReport {
    pub checkpoint: PathBuf,
    /// `iou` (2D) or `chamfer_l1` (3D).
    pub metric: &'static str,
    pub resolution: usize,
    pub rows: Vec<EvalRow>,
}

impl EvalReport {
    /// The mean score of a set, if it has shapes.
    pub fn mean(&self, set: Set) -> Option<f64> {
        let v: Vec<f64> = self
            .rows
            .iter()
            .filter(|r| r.set == set)
            .map(|r| r.score)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// The JSON `idrag eval --json` prints.
    pub fn to_json(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| match r.set {
                Set::Train => serde_json::json!({"set": "train", "index": r.index, "name": r.name, self.metric: r.score}),
                Set::HeldOut => serde_json::json!({"set": "held_out", "name": r.name, self.metric: r.score, "fit_loss": r.fit_loss, "fit_seconds": r.fit_seconds}),
            })
            .collect();
        serde_json::json!({"checkpoint": self.checkpoint, "metric": self.metric, "resolution": self.resolution,
            "train_mean": self.mean(Set::Train), "held_out_mean": self.mean(Set::HeldOut), "shapes": rows})
    }
}

/// Scores a checkpoint; `progress` gets (set, shapes done, of).
pub fn evaluate(
    o: &EvalOptions,
    progress: &mut dyn FnMut(Set, usize, usize),
) -> Result<EvalReport> {
    let run = crate::shipped::locate(&o.checkpoint)?;
    // Before the training set's scores: a device that cannot be used is refused now.
    let fit_device = crate::reconstruct::fit_device(o.device, &o.fit, o.held_out.is_some())?;
    let ck =
        idrag_model::Checkpoint::load(&run, &Device::flex()).context("loading the checkpoint")?;
    let manifest = Manifest::load(&run).context("the checkpoint's copy of its dataset manifest")?;
    let dim = ck.config.dim;
    let net = Arc::new(DecoderNet::of(&ck.decoder));
    let n = manifest.shapes.len();
    let picks: Vec<usize> = if o.shapes >= n {
        (0..n).collect()
    } else {
        (0..o.shapes).map(|k| k * n / o.shapes).collect()
    };
    let picks = &picks[o.shard.range(picks.len())];
    let mut rows = Vec::new();
    for (done, &i) in picks.iter().enumerate() {
        let e = &manifest.shapes[i];
        let t = truth(&manifest, e, dim)?;
        rows.push(EvalRow {
            set: Set::Train,
            index: Some(i),
            name: e.name.clone(),
            score: score(&net, &ck.code(i)?, t.as_ref(), o.resolution, e)?,
            fit_loss: None,
            fit_seconds: None,
        });
        progress(Set::Train, done + 1, picks.len());
    }
    if let Some(dir) = &o.held_out {
        let held = Manifest::load(dir)?;
        if held.dim as usize != dim {
            return invalid!(
                "`{}` is a {}D dataset; the checkpoint is {dim}D",
                dir.display(),
                held.dim
            );
        }
        let ad = fit_device;
        let ck_ad = idrag_model::Checkpoint::load(&run, &ad)?;
        let held_part = &held.shapes[o.shard.range(held.shapes.len())];
        progress(Set::HeldOut, 0, held_part.len());
        for (done, e) in held_part.iter().enumerate() {
            let samples = idrag_train::read_samples(&Manifest::checked_file(dir, e)?, dim)?;
            let rec =
                idrag_train::reconstruct(&ck_ad.decoder, &samples, &o.fit, &ad, &mut |_, _| {})?;
            let t = truth(&held, e, dim)?;
            rows.push(EvalRow {
                set: Set::HeldOut,
                index: None,
                name: e.name.clone(),
                score: score(&net, &rec.latent, t.as_ref(), o.resolution, e)?,
                fit_loss: rec.losses.last().copied(),
                fit_seconds: Some(rec.seconds),
            });
            progress(Set::HeldOut, done + 1, held_part.len());
        }
    }
    Ok(EvalReport {
        checkpoint: o.checkpoint.clone(),
        metric: if dim == 2 { "iou" } else { "chamfer_l1" },
        resolution: o.resolution,
        rows,
    })
}

/// Renders a decoded shape from the default camera.
pub fn picture(field: &dyn Sdf, size: u32) -> image::RgbImage {
    idrag_render::picture(field, &Camera::default(), size, size)
}

/// What `idrag interpolate` walks.
#[derive(Clone, Debug)]
pub struct InterpolateOptions {
    pub checkpoint: PathBuf,
    pub from: usize,
    pub to: usize,
    pub steps: usize,
    /// Step images and meshes, `strip.png`, `interpolate.json`.
    pub out: PathBuf,
    /// Marching-cubes resolution of the step meshes (3D).
    pub resolution: usize,
}

/// How smooth the path is: the mean |Δf| between consecutive steps on a grid.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Interpolation {
    pub from: usize,
    pub to: usize,
    pub steps: usize,
    pub mean_abs_field_change_per_step: Vec<f64>,
    pub mean_change: f64,
    pub max_over_mean_change: f64,
    pub lipschitz_bound: f64,
}

/// Decodes the straight line between two training codes, writes its pictures (and
/// meshes in 3D) and `interpolate.json`.
pub fn interpolate(o: &InterpolateOptions) -> Result<Interpolation> {
    let ck =
        idrag_model::Checkpoint::load(&crate::shipped::locate(&o.checkpoint)?, &Device::flex())
            .context("loading the checkpoint")?;
    if o.steps < 2 {
        return refuse!("steps", "must be at least 2");
    }
    let (za, zb) = (ck.code(o.from)?, ck.code(o.to)?);
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create `{}`", o.out.display()))?;
    let dim = ck.config.dim;
    let net = Arc::new(DecoderNet::of(&ck.decoder));
    let codes: Vec<Vec<f32>> = (0..o.steps)
        .map(|k| {
            let t = k as f32 / (o.steps - 1) as f32;
            za.iter()
                .zip(&zb)
                .map(|(x, y)| (1.0 - t) * x + t * y)
                .collect()
        })
        .collect();
    let grids: Vec<Vec<f32>> = codes
        .iter()
        .map(|z| {
            decode_grid(
                &ShapeDecoder::new(net.clone(), z),
                if dim == 2 { 128 } else { 48 },
            )
        })
        .collect();
    let change: Vec<f64> = grids
        .windows(2)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| (a - b).abs() as f64)
                .sum::<f64>()
                / w[0].len() as f64
        })
        .collect();
    let mean = change.iter().sum::<f64>() / change.len() as f64;
    let max = change.iter().copied().fold(0.0, f64::max);
    let mut panels = Vec::new();
    for (k, z) in codes.iter().enumerate() {
        let field = ShapeDecoder::new(net.clone(), z);
        let img = picture(&field, 256);
        save_png(&img, &o.out.join(format!("step-{k:02}.png")))?;
        if dim == 3 {
            surface(&field, o.resolution)?.save_obj(&o.out.join(format!("step-{k:02}.obj")))?;
        }
        let t = k as f64 / (o.steps - 1) as f64;
        let caption = match k {
            0 => format!("t=0: shape {}", o.from),
            k if k + 1 == codes.len() => format!("t=1: shape {}", o.to),
            _ => format!("t = {t:.2}"),
        };
        panels.push((img, caption));
    }
    save_png(&captioned(&panels), &o.out.join("strip.png"))?;
    let report = Interpolation {
        from: o.from,
        to: o.to,
        steps: o.steps,
        mean_abs_field_change_per_step: change,
        mean_change: mean,
        max_over_mean_change: max / mean.max(1e-30),
        lipschitz_bound: ck.decoder.lipschitz_bound(),
    };
    save_json(&report, &o.out.join("interpolate.json"))?;
    Ok(report)
}
