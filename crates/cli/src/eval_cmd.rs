//! `idrag eval` and `idrag interpolate`: how well a decoder represents its shapes,
//! and what lies between two of them.

use crate::commands::within;
use crate::progress::bar;
use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use clap::Args;
use idrag_datasets::{Manifest, ShapeEntry};
use idrag_limits::{EVAL_RESOLUTION, ITERATIONS, STEPS};
use idrag_mesh::{Mesh, MeshDistance, chamfer, iou_from_inside};
use idrag_model::{DecoderNet, ShapeDecoder};
use idrag_render::{FnSdf, Sdf, side_by_side};
use idrag_train::{ReconstructConfig, decode_grid};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Run directory of a trained decoder.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// A dataset of held-out shapes: each gets a latent fitted with frozen weights.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Evaluate at most this many training shapes (evenly spread).
    #[arg(long, default_value_t = 16)]
    pub shapes: usize,
    /// Grid cells per side (2D IoU grid, 3D marching cubes).
    #[arg(long, default_value_t = 128, value_parser = within(EVAL_RESOLUTION))]
    pub resolution: usize,
    /// Reconstruction iterations for held-out shapes.
    #[arg(long, default_value_t = 800, value_parser = within(ITERATIONS))]
    pub iterations: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct InterpolateArgs {
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// First shape index.
    #[arg(long)]
    pub from: usize,
    /// Last shape index.
    #[arg(long)]
    pub to: usize,
    #[arg(long, default_value_t = 8, value_parser = within(STEPS))]
    pub steps: usize,
    /// Output directory: step images, strip.png, interpolate.json.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 128, value_parser = within(EVAL_RESOLUTION))]
    pub resolution: usize,
}

/// The true shape of a dataset entry, as a field whose sign is exact.
fn truth(manifest: &Manifest, entry: &ShapeEntry, dim: usize) -> Result<Box<dyn Sdf>> {
    match entry.family.as_str() {
        "font" => {
            let src = entry
                .source
                .as_ref()
                .context("a font entry without its source file")?;
            let ch = entry.character.unwrap_or('a');
            let outline = idrag_datasets::load_glyph(Path::new(src), ch)?;
            Ok(Box::new(FnSdf::new(2, move |p: [f32; 3]| {
                outline.signed_distance([p[0] as f64, p[1] as f64]) as f32
            })))
        }
        "mesh" => {
            let src = entry
                .source
                .as_ref()
                .context("a mesh entry without its source file")?;
            let (mut m, _) = Mesh::load_obj(Path::new(src))?;
            m.normalise_unit_ball()?;
            let d = MeshDistance::new(&m);
            Ok(Box::new(FnSdf::new(3, move |p| d.signed_distance(p))))
        }
        fam => {
            let model = manifest
                .family_model(fam)
                .with_context(|| format!("shape `{}`", entry.name))?;
            let theta: Vec<f32> = model
                .params
                .iter()
                .map(|p| entry.params.get(&p.name).copied().unwrap_or(p.default) as f32)
                .collect();
            anyhow::ensure!(
                model.dim as usize == dim,
                "shape `{}` is {}D",
                entry.name,
                model.dim
            );
            Ok(Box::new(FnSdf::new(model.dim, move |p| {
                model.eval_f32(&theta, p)
            })))
        }
    }
}

/// IoU (2D) or Chamfer (3D, mean distance) between a decoded code and the truth.
fn score(net: &Arc<DecoderNet>, code: &[f32], truth: &dyn Sdf, res: usize) -> Result<f64> {
    let field = ShapeDecoder::new(net.clone(), code);
    if net.dim() == 2 {
        let v = decode_grid(&field, res);
        let n = res + 1;
        let h = 2.0 / res as f32;
        let pts: Vec<[f32; 3]> = (0..n * n)
            .map(|i| [-1.0 + h * (i % n) as f32, -1.0 + h * (i / n) as f32, 0.0])
            .collect();
        let mut t = vec![0.0; pts.len()];
        truth.eval_batch(&pts, &mut t);
        let a: Vec<bool> = v.iter().map(|x| *x < 0.0).collect();
        let b: Vec<bool> = t.iter().map(|x| *x < 0.0).collect();
        return Ok(iou_from_inside(&a, &b));
    }
    let m = crate::gen_cmd::mesh_field(&field, res)?;
    let t = crate::gen_cmd::mesh_field(truth, res)?;
    Ok(chamfer(&m, &t, 30_000, 0).chamfer_l1)
}

/// A score, or an error naming the shape when it is not a number (an empty mesh).
fn finite_score(v: f64, metric: &str, e: &ShapeEntry) -> Result<f64> {
    anyhow::ensure!(
        v.is_finite(),
        "shape `{}`: the {metric} is {v} (is the decoded or the true shape empty in the domain?)",
        e.name
    );
    Ok(v)
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let device = Device::flex();
    let ck =
        idrag_model::Checkpoint::load(&a.checkpoint, &device).context("loading the checkpoint")?;
    let manifest =
        Manifest::load(&a.checkpoint).context("the checkpoint's copy of its dataset manifest")?;
    let dim = ck.config.dim;
    let net = Arc::new(DecoderNet::of(&ck.decoder));
    let metric = if dim == 2 { "iou" } else { "chamfer_l1" };
    let n = manifest.shapes.len();
    let picks: Vec<usize> = if a.shapes >= n {
        (0..n).collect()
    } else {
        (0..a.shapes).map(|k| k * n / a.shapes).collect()
    };
    let mut rows = Vec::new();
    let pb = bar(picks.len() as u64, "training set");
    for &i in &picks {
        let e = &manifest.shapes[i];
        let t = truth(&manifest, e, dim)?;
        let v = finite_score(
            score(&net, &ck.code(i)?, t.as_ref(), a.resolution)?,
            metric,
            e,
        )?;
        rows.push(serde_json::json!({"set": "train", "index": i, "name": e.name, metric: v}));
        pb.inc(1);
    }
    pb.finish_and_clear();
    if let Some(dir) = &a.data {
        let held = Manifest::load(dir)?;
        if held.dim as usize != dim {
            bail!(
                "`{}` is a {}D dataset; the checkpoint is {dim}D",
                dir.display(),
                held.dim
            );
        }
        let ad = Device::flex().autodiff();
        let ck_ad = idrag_model::Checkpoint::load(&a.checkpoint, &ad)?;
        let pb = bar(held.shapes.len() as u64, "held out");
        for e in &held.shapes {
            let samples =
                idrag_train::read_samples(&idrag_datasets::Manifest::checked_file(dir, e)?, dim)?;
            let cfg = ReconstructConfig {
                iterations: a.iterations,
                ..Default::default()
            };
            let rec =
                idrag_train::reconstruct(&ck_ad.decoder, &samples, &cfg, &ad, &mut |_, _| {})?;
            let t = truth(&held, e, dim)?;
            let v = finite_score(
                score(&net, &rec.latent, t.as_ref(), a.resolution)?,
                metric,
                e,
            )?;
            rows.push(
                serde_json::json!({"set": "held_out", "name": e.name, metric: v,
                "fit_loss": rec.losses.last()}),
            );
            pb.inc(1);
        }
        pb.finish_and_clear();
    }
    let mean = |set: &str| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r["set"] == set)
            .filter_map(|r| r[metric].as_f64())
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let summary = serde_json::json!({"checkpoint": a.checkpoint, "metric": metric, "resolution": a.resolution,
        "train_mean": mean("train"), "held_out_mean": mean("held_out"), "shapes": rows});
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{:<10} {:<36} {metric}", "set", "shape");
        for r in &rows {
            println!(
                "{:<10} {:<36} {:.5}",
                r["set"].as_str().unwrap_or(""),
                r["name"].as_str().unwrap_or(""),
                r[metric].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "mean {metric}: training {:?}, held out {:?}",
            mean("train"),
            mean("held_out")
        );
    }
    Ok(())
}

pub fn interpolate(a: InterpolateArgs) -> Result<()> {
    let device = Device::flex();
    let ck =
        idrag_model::Checkpoint::load(&a.checkpoint, &device).context("loading the checkpoint")?;
    anyhow::ensure!(a.steps >= 2, "--steps must be at least 2");
    let (za, zb) = (ck.code(a.from)?, ck.code(a.to)?);
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create `{}`", a.out.display()))?;
    let dim = ck.config.dim;
    let net = Arc::new(DecoderNet::of(&ck.decoder));
    let codes: Vec<Vec<f32>> = (0..a.steps)
        .map(|k| {
            let t = k as f32 / (a.steps - 1) as f32;
            za.iter()
                .zip(&zb)
                .map(|(x, y)| (1.0 - t) * x + t * y)
                .collect()
        })
        .collect();
    // Smoothness: how much the field changes between consecutive steps, on a grid.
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
        let img = crate::train_cmd::picture(&field, 256);
        crate::edit_cmd::save_png(&img, &a.out.join(format!("step-{k:02}.png")))?;
        if dim == 3 {
            crate::gen_cmd::mesh_field(&field, a.resolution)?
                .save_obj(&a.out.join(format!("step-{k:02}.obj")))?;
        }
        panels.push(img);
    }
    crate::edit_cmd::save_png(&side_by_side(&panels), &a.out.join("strip.png"))?;
    let v = serde_json::json!({"from": a.from, "to": a.to, "steps": a.steps,
        "mean_abs_field_change_per_step": change, "mean_change": mean, "max_over_mean_change": max / mean.max(1e-30),
        "lipschitz_bound": ck.decoder.lipschitz_bound()});
    crate::edit_cmd::save_json(&v, &a.out.join("interpolate.json"))?;
    println!(
        "{} steps from shape {} to {}: mean |Δf| per step {mean:.5}, max/mean {:.3}; Lipschitz bound {:.3e}; wrote {}",
        a.steps,
        a.from,
        a.to,
        max / mean.max(1e-30),
        ck.decoder.lipschitz_bound(),
        a.out.display()
    );
    Ok(())
}
