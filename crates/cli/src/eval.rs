//! `idrag eval` and `idrag interpolate`: how well a decoder represents its shapes,
//! and what lies between two of them.

use crate::commands::within;
use crate::progress::Bars;
use anyhow::Result;
use clap::Args;
use idrag_app::eval::{EvalOptions, InterpolateOptions, Set};
use idrag_limits::{EVAL_RESOLUTION, STEPS};
use std::path::PathBuf;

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
    #[command(flatten)]
    pub fit: crate::commands::FitArgs,
    /// (`--device`: where `--solver adam` fits; Levenberg–Marquardt runs on the CPU kernel.)
    #[command(flatten)]
    pub device: crate::commands::DeviceArg,
    /// Score only part I of N (0-based) of the shapes, for a job array.
    #[arg(long, default_value = "0/1", value_name = "I/N")]
    pub shard: idrag_datasets_gen::Shard,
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

pub fn eval(a: EvalArgs) -> Result<()> {
    let o = EvalOptions {
        checkpoint: a.checkpoint,
        held_out: a.data,
        shapes: a.shapes,
        resolution: a.resolution,
        fit: a.fit.config(),
        device: a.device.device,
        shard: a.shard,
    };
    let mut bars = Bars::default();
    let report = idrag_app::eval::evaluate(&o, &mut |set, done, of| {
        let name = match set {
            Set::Train => "training set",
            Set::HeldOut => "held out",
        };
        bars.at(name, done, of);
    })?;
    drop(bars);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json())?);
        return Ok(());
    }
    let metric = report.metric;
    println!("{:<10} {:<36} {metric}", "set", "shape");
    for r in &report.rows {
        let set = match r.set {
            Set::Train => "train",
            Set::HeldOut => "held_out",
        };
        println!("{set:<10} {:<36} {:.5}", r.name, r.score);
    }
    let mean = |set| {
        report
            .mean(set)
            .map_or("-".to_string(), |m| format!("{m:.5}"))
    };
    println!(
        "mean {metric}: training {}, held out {}",
        mean(Set::Train),
        mean(Set::HeldOut)
    );
    Ok(())
}

pub fn interpolate(a: InterpolateArgs) -> Result<()> {
    let r = idrag_app::eval::interpolate(&InterpolateOptions {
        checkpoint: a.checkpoint,
        from: a.from,
        to: a.to,
        steps: a.steps,
        out: a.out.clone(),
        resolution: a.resolution,
    })?;
    println!(
        "{} steps from shape {} to {}: mean |Δf| per step {:.5}, max/mean {:.3}; Lipschitz bound {:.3e}; wrote {}",
        r.steps,
        r.from,
        r.to,
        r.mean_change,
        r.max_over_mean_change,
        r.lipschitz_bound,
        a.out.display()
    );
    Ok(())
}
