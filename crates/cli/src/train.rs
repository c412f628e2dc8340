//! `idrag train` and `idrag reconstruct`.

use crate::commands::{ReconstructArgs, TrainArgs};
use crate::progress::{Bars, bar};
use anyhow::Result;
use idrag_app::data::{TrainOverrides, TrainRequest};
use idrag_app::reconstruct::{DatasetReconstructOptions, ReconstructOptions};
use idrag_train::{ReconstructConfig, TrainEvent};

pub fn train(a: TrainArgs) -> Result<()> {
    let specs = if a.devices.is_empty() {
        vec![a.device.device]
    } else {
        a.devices
    };
    let request = TrainRequest {
        data: a.data,
        run: a.out,
        config: a.config,
        overrides: TrainOverrides {
            epochs: a.epochs,
            seed: a.seed,
            engine: a.engine.map(Into::into),
        },
        devices: specs,
        resume: a.resume,
    };
    let plan = request.plan()?;
    if let Some(note) = &plan.note {
        eprintln!("{note}");
    }
    let pb = bar(plan.config.epochs as u64, "training");
    let (mut steps, mut first) = (1, 0);
    let summary = idrag_app::data::train(&plan.run(&request, None), &mut |ev| match ev {
        TrainEvent::Start {
            first_epoch,
            epochs,
            steps_per_epoch,
            shapes,
            params,
        } => {
            (steps, first) = (steps_per_epoch, first_epoch);
            pb.set_length(epochs as u64);
            pb.set_position(first_epoch as u64);
            pb.println(format!(
                "{shapes} shapes, {params} weights, {steps_per_epoch} steps per epoch, epochs {first_epoch}..{epochs}"
            ));
        }
        TrainEvent::Step {
            epoch,
            step,
            loss,
            samples_per_second,
        } => {
            pb.set_message(format!(
                "e{} {}/{steps} loss {loss:.5} {samples_per_second:.0}/s",
                epoch + 1,
                step + 1
            ));
        }
        TrainEvent::Epoch(r) => {
            pb.set_position(r.epoch as u64);
            pb.set_message(format!(
                "loss {:.5} L1 {:.5} {:.0}/s",
                r.loss, r.l1, r.samples_per_second
            ));
        }
        TrainEvent::Checkpoint { epoch, dir } => {
            pb.println(format!("epoch {epoch}: checkpoint {}", dir.display()));
        }
    })?;
    pb.finish_and_clear();
    let ran = summary.epochs.saturating_sub(first);
    let resumed = if first > 0 {
        format!(
            " (epochs {}..={} after {first} before)",
            first + 1,
            summary.epochs
        )
    } else {
        String::new()
    };
    println!(
        "trained {}{resumed} in {:.1} s: loss {:.6} (clamped L1 {:.6}), Lipschitz bound {:.3e}; checkpoint {}",
        idrag_limits::count(ran, "epoch"),
        summary.seconds,
        summary.last.loss,
        summary.last.l1,
        summary.last.lipschitz_bound,
        summary.checkpoint.display()
    );
    Ok(())
}

pub fn reconstruct(a: ReconstructArgs) -> Result<()> {
    // clap drops `--shard`'s need of `--data` once `--samples` (which excludes it) is given.
    if a.samples.is_some()
        && let Some(s) = a.shard
    {
        anyhow::bail!(
            "--shard {s} splits the shapes of a dataset (--data); --samples fits one shape, so there is nothing to split"
        );
    }
    let config = ReconstructConfig {
        seed: a.seed,
        ..a.fit.config()
    };
    let device = idrag_app::reconstruct::fit_device(a.device.device, &config, true)?;
    let Some(samples) = a.samples else {
        let o = DatasetReconstructOptions {
            checkpoint: a.checkpoint,
            data: a.data.expect("clap requires --samples or --data"),
            out: a.out,
            config,
            shard: a.shard.unwrap_or_default(),
        };
        let mut bars = Bars::default();
        let done = idrag_app::reconstruct::reconstruct_dataset(&o, &device, &mut |k, n, name| {
            bars.at("shapes", k, n).set_message(name.to_string());
        })?;
        drop(bars);
        for (name, rec) in &done {
            println!(
                "{name}: fit loss {:.6} in {} ({:.2} s); {}",
                rec.loss,
                idrag_limits::count(rec.iterations, "iteration"),
                rec.seconds,
                rec.latent_file.display()
            );
        }
        println!(
            "fitted {} into {}",
            idrag_limits::count(done.len(), "shape"),
            o.out.display()
        );
        return Ok(());
    };
    let o = ReconstructOptions {
        checkpoint: a.checkpoint,
        samples,
        out: a.out.clone(),
        config,
    };
    let pb = bar(o.config.iterations as u64, "fitting");
    let rec = idrag_app::reconstruct::reconstruct(&o, &device, &mut |i, l| {
        pb.set_position(i as u64 + 1);
        pb.set_message(format!("loss {l:.5}"));
    })?;
    pb.finish_and_clear();
    println!(
        "fit loss {:.6} in {} ({:.2} s); wrote {} and the shape in {}",
        rec.loss,
        idrag_limits::count(rec.iterations, "iteration"),
        rec.seconds,
        rec.latent_file.display(),
        a.out.display()
    );
    Ok(())
}
