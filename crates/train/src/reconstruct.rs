//! Fitting a latent code to an unseen shape with frozen weights (docs/training.md, "The model").
//!
//! Two solvers. [`ReconstructSolver::Adam`] is DeepSDF's: `z ~ N(0, σ²)`, 800 Adam
//! steps on the clamped L1 loss of 8,000 fresh samples each, the learning rate ÷ 10
//! halfway, on a burn autodiff device. [`ReconstructSolver::Lm`] (the default) fits
//! the same code by Levenberg–Marquardt on one fixed draw of samples: with
//! `rᵢ = clamp(f(z, xᵢ)) − clamp(sᵢ)` (the straight-through clamp of training: a
//! prediction beyond ±δ on the wrong side keeps its derivative) it minimises
//!
//! `E(z) = (1/N) Σᵢ rᵢ² + (λ/L) ‖z‖²`
//!
//! by `(JᵀJ/N + λ/L I + μ diag) δz = −(Jᵀr/N + λ/L z)`, with `J = ∂f/∂z` for all
//! samples from one backward pass ([`ShapeDecoder::values_and_code_jacobians`]).
//! The code has 32 numbers, so each step is a 32 × 32 solve, and a few dozen steps
//! do what Adam's 800 do.

use crate::{ShapeSamples, TrainError};
use burn::module::{Module, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use idrag_model::{Decoder, DecoderNet, ShapeDecoder};
use rand::{SeedableRng, rngs::StdRng};
use std::sync::Arc;

/// How a code is fitted (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReconstructSolver {
    /// Levenberg–Marquardt on the fast decoder kernel.
    #[default]
    Lm,
    /// DeepSDF's Adam on a burn autodiff device (the reference).
    Adam,
}

/// A reconstruction's settings: [`Default`] is Levenberg–Marquardt,
/// [`ReconstructConfig::adam`] DeepSDF's.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReconstructConfig {
    #[serde(default)]
    pub solver: ReconstructSolver,
    /// Adam steps, or at most this many Levenberg–Marquardt steps.
    pub iterations: usize,
    /// Samples per Adam step, or of the one draw Levenberg–Marquardt fits.
    pub samples: usize,
    /// Adam's.
    pub learning_rate: f64,
    pub code_reg: f64,
    pub sigma: f64,
    pub clamp: f64,
    pub seed: u64,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        ReconstructConfig {
            solver: ReconstructSolver::Lm,
            iterations: 50,
            samples: 16384,
            ..ReconstructConfig::adam()
        }
    }
}

impl ReconstructConfig {
    /// DeepSDF's reconstruction: 800 Adam steps of 8,000 samples.
    pub fn adam() -> Self {
        ReconstructConfig {
            solver: ReconstructSolver::Adam,
            iterations: 800,
            samples: 8000,
            learning_rate: 5e-3,
            code_reg: 1e-4,
            sigma: 0.01,
            clamp: 0.1,
            seed: 0,
        }
    }

    /// The defaults of `solver`.
    pub fn of(solver: ReconstructSolver) -> Self {
        match solver {
            ReconstructSolver::Lm => Self::default(),
            ReconstructSolver::Adam => Self::adam(),
        }
    }
}

#[derive(Module, Debug)]
struct Code {
    z: Param<Tensor<2>>,
}

/// The fitted code and its loss trace (one value per iteration, and Levenberg–
/// Marquardt's at the end).
#[derive(Clone, Debug)]
pub struct Reconstruction {
    pub latent: Vec<f32>,
    pub losses: Vec<f64>,
    /// Steps taken (Levenberg–Marquardt stops early once converged).
    pub iterations: usize,
    /// The fit's wall-clock time.
    pub seconds: f64,
}

/// Fits a code for `samples` with `decoder` frozen; `progress` gets (iteration,
/// loss). Adam runs on `device`, which must have autodiff; Levenberg–Marquardt runs
/// on the CPU kernel, whatever `device` is.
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
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let z0: Vec<f32> = (0..decoder.config.latent)
        .map(|_| (idrag_model::gaussian(&mut rng) * cfg.sigma) as f32)
        .collect();
    let started = std::time::Instant::now();
    let (latent, losses, iterations) = match cfg.solver {
        ReconstructSolver::Adam => fit_adam(decoder, samples, cfg, z0, rng, device, progress)?,
        ReconstructSolver::Lm => {
            let net = Arc::new(DecoderNet::of(decoder));
            fit_lm(&net, samples, cfg, z0, rng, progress)?
        }
    };
    Ok(Reconstruction {
        latent,
        losses,
        iterations,
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn fit_adam(
    decoder: &Decoder,
    samples: &ShapeSamples,
    cfg: &ReconstructConfig,
    z0: Vec<f32>,
    mut rng: StdRng,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Vec<f32>, Vec<f64>, usize), TrainError> {
    let dim = decoder.config.dim;
    let latent = decoder.config.latent;
    let decoder = decoder.clone().no_grad();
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
            crate::loss::clamped_l1(pred, target, d) + z.powi_scalar(2).mean() * cfg.code_reg;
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
    let iterations = losses.len();
    Ok((idrag_model::values(code.z.val()), losses, iterations))
}

/// Levenberg–Marquardt's damping: its start (relative to `diag(JᵀJ)`), its factors
/// down after a step that lowers E and up after one that does not, and the largest
/// it may reach before the fit counts as converged.
const LM_MU: (f64, f64, f64, f64) = (1e-3, 1.0 / 3.0, 4.0, 1e8);
/// A step that lowers E by less than this fraction ends the fit.
const LM_TOLERANCE: f64 = 1e-6;

/// The fit of the module doc on one draw of `cfg.samples` samples.
fn fit_lm(
    net: &Arc<DecoderNet>,
    samples: &ShapeSamples,
    cfg: &ReconstructConfig,
    z0: Vec<f32>,
    mut rng: StdRng,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Vec<f32>, Vec<f64>, usize), TrainError> {
    let (dim, latent, n) = (net.dim, net.latent, cfg.samples);
    let (mut pts, mut sdf) = (Vec::with_capacity(n * dim), Vec::with_capacity(n));
    samples.draw(n, dim, &mut rng, &mut pts, &mut sdf);
    let points: Vec<[f32; 3]> = pts
        .chunks_exact(dim)
        .map(|p| std::array::from_fn(|k| p.get(k).copied().unwrap_or(0.0)))
        .collect();
    let fit = Samples {
        points,
        sdf,
        clamp: cfg.clamp as f32,
        reg: cfg.code_reg / latent as f64,
    };
    let mut z: Vec<f64> = z0.iter().map(|&v| v as f64).collect();
    let mut at = fit.linearise(net, &z);
    let mut losses = Vec::with_capacity(cfg.iterations + 1);
    let mut mu = LM_MU.0;
    for it in 0..cfg.iterations {
        if !at.energy.is_finite() {
            return Err(TrainError::Config(format!(
                "the latent fit's energy became {} at iteration {it}",
                at.energy
            )));
        }
        losses.push(at.loss);
        progress(it, at.loss);
        // (A + μ diag A) δ = −g, A = JᵀJ/N + λ/L I.
        let mut a = at.normal.clone();
        for k in 0..latent {
            a[k * latent + k] *= 1.0 + mu;
        }
        let minus_g: Vec<f64> = at.gradient.iter().map(|g| -g).collect();
        let Some(step) = idrag_model::dense::cholesky_solve(&mut a, latent, minus_g) else {
            mu *= LM_MU.2;
            continue;
        };
        let trial: Vec<f64> = z.iter().zip(&step).map(|(z, d)| z + d).collect();
        let energy = fit.energy(net, &trial).0;
        if energy < at.energy {
            let gain = (at.energy - energy) / at.energy.max(f64::MIN_POSITIVE);
            z = trial;
            at = fit.linearise(net, &z);
            mu = (mu * LM_MU.1).max(1e-12);
            if gain < LM_TOLERANCE {
                break;
            }
        } else {
            mu *= LM_MU.2;
            if mu > LM_MU.3 {
                break;
            }
        }
    }
    let iterations = losses.len();
    losses.push(at.loss);
    Ok((z.iter().map(|&v| v as f32).collect(), losses, iterations))
}

/// The fixed draw Levenberg–Marquardt fits, with δ and `λ/L`.
struct Samples {
    points: Vec<[f32; 3]>,
    sdf: Vec<f32>,
    clamp: f32,
    reg: f64,
}

/// E, the training loss and the normal equations at one code.
struct Linearised {
    energy: f64,
    /// `mean |rᵢ| + λ mean z²`: the loss Adam's fit reports.
    loss: f64,
    /// `JᵀJ/N + λ/L I`, row-major `[L, L]`.
    normal: Vec<f64>,
    /// `Jᵀr/N + λ/L z`.
    gradient: Vec<f64>,
}

impl Samples {
    /// The residual of one sample and whether its prediction keeps its derivative
    /// (inside ±δ, or beyond it on the wrong side of the clamped target).
    fn residual(&self, f: f32, s: f32) -> (f64, bool) {
        let d = self.clamp;
        let target = s.clamp(-d, d);
        let live = f.abs() < d || (f > d && s < d) || (f < -d && s > -d);
        ((f.clamp(-d, d) - target) as f64, live)
    }

    /// `(E, loss)` at `z`.
    fn energy(&self, net: &Arc<DecoderNet>, z: &[f64]) -> (f64, f64) {
        let code: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let mut f = vec![0.0; self.points.len()];
        ShapeDecoder::new(net.clone(), &code).values(&self.points, &mut f);
        let (mut sq, mut abs) = (0.0, 0.0);
        for (&f, &s) in f.iter().zip(&self.sdf) {
            let r = self.residual(f, s).0;
            sq += r * r;
            abs += r.abs();
        }
        self.totals(z, sq, abs)
    }

    fn totals(&self, z: &[f64], sq: f64, abs: f64) -> (f64, f64) {
        let n = self.points.len() as f64;
        let zz: f64 = z.iter().map(|v| v * v).sum();
        (sq / n + self.reg * zz, abs / n + self.reg * zz)
    }

    fn linearise(&self, net: &Arc<DecoderNet>, z: &[f64]) -> Linearised {
        let latent = z.len();
        let code: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let rows = self.points.len();
        let (mut f, mut jac) = (vec![0.0; rows], vec![0.0; rows * latent]);
        ShapeDecoder::new(net.clone(), &code).values_and_code_jacobians(
            &self.points,
            &mut f,
            &mut jac,
        );
        let (mut sq, mut abs) = (0.0, 0.0);
        let mut normal = vec![0.0; latent * latent];
        let mut gradient = vec![0.0; latent];
        for (i, (&fi, &si)) in f.iter().zip(&self.sdf).enumerate() {
            let (r, live) = self.residual(fi, si);
            sq += r * r;
            abs += r.abs();
            if !live {
                continue;
            }
            let j = &jac[i * latent..(i + 1) * latent];
            for p in 0..latent {
                let jp = j[p] as f64;
                gradient[p] += jp * r;
                for q in 0..=p {
                    normal[p * latent + q] += jp * j[q] as f64;
                }
            }
        }
        let n = rows as f64;
        for p in 0..latent {
            gradient[p] = gradient[p] / n + self.reg * z[p];
            for q in 0..=p {
                let v = normal[p * latent + q] / n + if p == q { self.reg } else { 0.0 };
                normal[p * latent + q] = v;
                normal[q * latent + p] = v;
            }
        }
        let (energy, loss) = self.totals(z, sq, abs);
        Linearised {
            energy,
            loss,
            normal,
            gradient,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_model::{DecoderConfig, LipschitzPenalty};
    use rand::Rng;

    /// Samples of the decoder's own shape at a known code `z*`: the fit has an exact
    /// answer, a loss of 0.
    fn known_shape(decoder: &Decoder, z_star: &[f32]) -> ShapeSamples {
        let mut rng = StdRng::seed_from_u64(5);
        let points: Vec<[f32; 3]> = (0..4000)
            .map(|_| {
                [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                    0.0,
                ]
            })
            .collect();
        let mut f = vec![0.0; points.len()];
        ShapeDecoder::of(decoder, z_star).values(&points, &mut f);
        let (mut pos, mut neg) = (Vec::new(), Vec::new());
        for (p, f) in points.iter().zip(&f) {
            let side = if *f >= 0.0 { &mut pos } else { &mut neg };
            side.extend_from_slice(&[p[0], p[1], *f]);
        }
        ShapeSamples { pos, neg }
    }

    #[test]
    fn levenberg_marquardt_fits_a_known_code_in_few_steps_and_no_worse_than_adam() {
        let cfg = DecoderConfig::new(2)
            .with_hidden(32)
            .with_layers(3)
            .with_latent(8)
            .with_lipschitz(LipschitzPenalty::Off, 0.0);
        let device = Device::flex().autodiff();
        let decoder = cfg.init(&device, 3);
        let z_star: Vec<f32> = (0..8).map(|i| 0.3 * ((i as f32) * 1.7).sin()).collect();
        let samples = known_shape(&decoder, &z_star);
        let fit = |solver| {
            let c = ReconstructConfig {
                samples: 4000,
                code_reg: 0.0,
                ..ReconstructConfig::of(solver)
            };
            reconstruct(&decoder, &samples, &c, &device, &mut |_, _| {}).unwrap()
        };
        let (lm, adam) = (fit(ReconstructSolver::Lm), fit(ReconstructSolver::Adam));
        let last = |r: &Reconstruction| *r.losses.last().unwrap();
        // Converged, not stopped by the cap.
        assert!(
            lm.iterations < ReconstructConfig::default().iterations,
            "{} iterations",
            lm.iterations
        );
        assert!(last(&lm) < 0.05 * lm.losses[0], "LM losses {:?}", lm.losses);
        assert!(
            last(&lm) <= last(&adam) * 1.1,
            "LM {} against Adam {}",
            last(&lm),
            last(&adam)
        );
    }
}
