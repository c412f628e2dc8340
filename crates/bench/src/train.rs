//! Training steps and derivative evaluation (`idrag bench train`, `idrag bench
//! derivatives`).

use super::median;
use burn::tensor::Device;
use idrag_app::{Result, invalid, refuse};
use idrag_field::{Field, NeuralField};
use idrag_train::{Batch, Engine, FusedStep};
use serde::Serialize;
use std::time::Instant;

/// The decoder a training benchmark steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainSize {
    /// 4 × 256, 3D.
    Mid3d,
    /// DeepSDF's 8 × 512 with the latent re-injected at layer 4.
    Deep,
}

/// What the training benchmark steps.
#[derive(Clone, Debug)]
pub struct TrainBenchOptions {
    pub model: TrainSize,
    pub steps: usize,
    /// What computes the gradients (the optimiser is burn's Adam either way).
    pub engine: Engine,
    /// Autodiff devices: the first holds the model; with several, the burn engine
    /// splits each step's shapes across them.
    pub devices: Vec<Device>,
}

/// The reference training steps (16 shapes × 1024 samples, Lipschitz term, two Adams):
/// ms per step after a first step that is reported apart.
pub fn train_bench(a: &TrainBenchOptions) -> Result<TrainBench> {
    let Some(device) = a.devices.first().cloned() else {
        return refuse!("devices", "is an empty list");
    };
    if a.steps == 0 {
        return refuse!("steps", "must be at least 1");
    }
    if a.devices.len() > 1 && a.engine == Engine::Fused {
        return invalid!(
            "engine fused computes on this CPU alone; several devices need engine burn"
        );
    }
    let cfg = match a.model {
        TrainSize::Mid3d => idrag_model::DecoderConfig::new(3),
        TrainSize::Deep => idrag_model::DecoderConfig::deepsdf(3),
    };
    let mut decoder = cfg.init(&device, 0);
    let mut latents = idrag_model::Latents::new(16, cfg.latent, 0.01, &device, 1);
    let (mut ow, mut oz) = (idrag_train::adam(), idrag_train::adam());
    // 16 shapes × 1024 samples: the reference's 16384 rows per step.
    let shapes: Vec<usize> = (0..16).collect();
    let samples = 1024;
    let n = shapes.len() * samples;
    let pts: Vec<f32> = (0..n * 3)
        .map(|i| ((i as f32 * 0.618).fract() * 2.0 - 1.0) * 0.9)
        .collect();
    let sdf: Vec<f32> = pts
        .chunks(3)
        .map(|p| p.iter().map(|v| v * v).sum::<f32>().sqrt() - 0.5)
        .collect();
    let batch = Batch {
        shapes: &shapes,
        samples,
        points: &pts,
        sdf: &sdf,
    };
    let mut fused = FusedStep::new(&cfg);
    let mut times = Vec::new();
    let mut loss = f64::NAN;
    // The default run's clamp δ = 0.1 and code regulariser λ = 1e-4.
    let weights = idrag_train::LossWeights::of(&idrag_train::TrainConfig::new(3));
    for _ in 0..a.steps + 1 {
        let t = Instant::now();
        let g = match a.engine {
            Engine::Fused => fused.gradients(&decoder, &latents, batch, weights, &device),
            Engine::Burn => {
                idrag_train::batch_gradients(&decoder, &latents, batch, weights, &a.devices)
            }
        };
        decoder = ow.step(5e-4, decoder, g.decoder);
        latents = oz.step(1e-3, latents, g.codes);
        let terms = g.terms;
        let _ = idrag_model::values(decoder.layers[0].bias.val());
        times.push(t.elapsed().as_secs_f64() * 1e3);
        loss = terms.total();
    }
    let first = times[0];
    Ok(TrainBench {
        model: format!("{:?}", a.model),
        engine: format!("{:?}", a.engine),
        params: decoder.num_params(),
        samples_per_step: n,
        ms_per_step_median: median(&times[1..]),
        first_step_ms: first,
        steps: a.steps,
        last_loss: loss,
        threads: rayon::current_num_threads(),
        devices: a.devices.len(),
    })
}

/// What [`train_bench`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct TrainBench {
    pub model: String,
    pub engine: String,
    pub params: usize,
    pub samples_per_step: usize,
    /// The median step after the first (which builds the kernels and workspaces).
    pub ms_per_step_median: f64,
    pub first_step_ms: f64,
    pub steps: usize,
    pub last_loss: f64,
    pub threads: usize,
    pub devices: usize,
}

/// The decoder whose derivatives are timed.
#[derive(Clone, Copy, Debug)]
pub struct DerivativesBenchOptions {
    pub dim: usize,
    pub hidden: usize,
    pub layers: usize,
    /// Points per call.
    pub points: usize,
    pub repeats: usize,
}

/// Time per point of value, gradient, Hessian and curvatures on the reference
/// (stacked autodiff) and fast (jets) paths.
pub fn derivatives_bench(a: &DerivativesBenchOptions) -> Result<DerivativesBench> {
    let cfg = idrag_model::DecoderConfig::new(a.dim)
        .with_hidden(a.hidden)
        .with_layers(a.layers);
    cfg.validate()?;
    let dec = cfg.init(&burn::tensor::Device::flex(), 0);
    let field = NeuralField::new(dec.to_plain(), vec![0.01; cfg.latent]);
    let pts: Vec<Vec<f64>> = (0..a.points)
        .map(|i| {
            (0..a.dim)
                .map(|c| ((i * 7 + c * 3) as f64 * 0.618).fract() - 0.5)
                .collect()
        })
        .collect();
    let us_per_point = |fast: bool| {
        let mut times = Vec::new();
        for _ in 0..a.repeats {
            let t = Instant::now();
            let p = idrag_field::probe_by(&field, &field.theta0(), &pts, fast);
            std::hint::black_box(p);
            times.push(t.elapsed().as_secs_f64() * 1e6 / a.points as f64);
        }
        median(&times)
    };
    Ok(DerivativesBench {
        reference_us_per_point: us_per_point(false),
        fast_us_per_point: us_per_point(true),
        field: field.describe(),
        points_per_call: a.points,
    })
}

/// What [`derivatives_bench`] measured: the median time per point of a probe
/// (value, gradient, Hessian, curvatures) on each derivative path.
#[derive(Clone, Debug, Serialize)]
pub struct DerivativesBench {
    pub reference_us_per_point: f64,
    pub fast_us_per_point: f64,
    pub field: String,
    pub points_per_call: usize,
}
