//! Fitting a latent code to an unseen shape with frozen weights (SPEC §5).

use crate::{ShapeSamples, TrainError};
use burn::module::{Module, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use idrag_model::Decoder;
use rand::{SeedableRng, rngs::StdRng};

/// DeepSDF's reconstruction: `z ~ N(0, σ²)`, Adam, lr ÷ 10 halfway.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReconstructConfig {
    pub iterations: usize,
    pub samples: usize,
    pub learning_rate: f64,
    pub code_reg: f64,
    pub sigma: f64,
    pub clamp: f64,
    pub seed: u64,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        ReconstructConfig {
            iterations: 800,
            samples: 8000,
            learning_rate: 5e-3,
            code_reg: 1e-4,
            sigma: 0.01,
            clamp: 0.1,
            seed: 0,
        }
    }
}

#[derive(Module, Debug)]
struct Code {
    z: Param<Tensor<2>>,
}

/// The fitted code and its loss trace (one value per iteration).
#[derive(Clone, Debug)]
pub struct Reconstruction {
    pub latent: Vec<f32>,
    pub losses: Vec<f64>,
}

/// Fits a code for `samples` with `decoder` frozen; `device` must have autodiff.
pub fn reconstruct(
    decoder: &Decoder,
    samples: &ShapeSamples,
    cfg: &ReconstructConfig,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Reconstruction, TrainError> {
    idrag_limits::ITERATIONS
        .check("iterations", cfg.iterations)
        .map_err(|e| TrainError::Config(e.to_string()))?;
    idrag_limits::SAMPLES_PER_SHAPE
        .check("samples", cfg.samples)
        .map_err(|e| TrainError::Config(e.to_string()))?;
    let dim = decoder.config.dim;
    let latent = decoder.config.latent;
    let decoder = decoder.clone().no_grad();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let z0: Vec<f32> = (0..latent)
        .map(|_| (idrag_model::gaussian(&mut rng) * cfg.sigma) as f32)
        .collect();
    let mut code = Code {
        z: Param::from_tensor(Tensor::from_data(TensorData::new(z0, [1, latent]), device)),
    };
    let mut opt = crate::adam();
    let mut losses = Vec::with_capacity(cfg.iterations);
    for it in 0..cfg.iterations {
        let lr = if it < cfg.iterations / 2 {
            cfg.learning_rate
        } else {
            cfg.learning_rate / 10.0
        };
        let mut pts = Vec::with_capacity(cfg.samples * dim);
        let mut sdf = Vec::with_capacity(cfg.samples);
        samples.draw(cfg.samples, dim, &mut rng, &mut pts, &mut sdf);
        let n = cfg.samples;
        let points = Tensor::<2>::from_data(TensorData::new(pts, [n, dim]), device);
        let target = Tensor::<2>::from_data(TensorData::new(sdf, [n, 1]), device);
        let z = code.z.val();
        let pred = decoder.forward(z.clone().expand([n, latent]), points);
        let d = cfg.clamp;
        let loss =
            crate::trainer::clamped_l1(pred, target, d) + z.powi_scalar(2).mean() * cfg.code_reg;
        let value = idrag_model::values(loss.clone())[0] as f64;
        if !value.is_finite() {
            return Err(TrainError::Config(format!(
                "the latent fit's loss became {value} at iteration {it}; lower the learning rate"
            )));
        }
        losses.push(value);
        progress(it, value);
        let grads = GradientsParams::from_grads(loss.backward(), &code);
        code = opt.step(lr, code, grads);
    }
    Ok(Reconstruction {
        latent: idrag_model::values(code.z.val()),
        losses,
    })
}
