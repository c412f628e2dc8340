//! The decoder module and the latent table.

use crate::{DecoderConfig, LipschitzPenalty};
use burn::module::{Module, Param};
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng, rngs::StdRng};

/// One layer `a = W u + b` with a trainable Lipschitz bound `c` (Liu et al. 2022):
/// row `j` of `W` is scaled by `min(1, softplus(c) / Σₖ |Wⱼₖ|)`.
#[derive(Module, Debug)]
pub struct SineLayer {
    /// `[fan_in, fan_out]` (burn's layout: `u W`).
    pub weight: Param<Tensor<2>>,
    pub bias: Param<Tensor<1>>,
    /// The bound `c`, shape `[1]`.
    pub bound: Param<Tensor<1>>,
}

impl SineLayer {
    /// The weight the layer applies: `W` with its rows (columns here) clipped to the bound.
    pub fn effective_weight(&self, lipschitz: LipschitzPenalty) -> Tensor<2> {
        let w = self.weight.val();
        if lipschitz == LipschitzPenalty::Off {
            return w;
        }
        let row_sums = w.clone().abs().sum_dim(0); // [1, fan_out]
        let bound = softplus(self.bound.val(), 1.0).unsqueeze_dim::<2>(0); // [1, 1]
        let scale = (bound / row_sums.clamp_min(1e-12)).clamp_max(1.0);
        w * scale
    }
}

/// The SIREN auto-decoder `f(z, x)`.
#[derive(Module, Debug)]
pub struct Decoder {
    pub layers: Vec<SineLayer>,
    #[module(skip)]
    pub config: DecoderConfig,
}

fn uniform(rng: &mut StdRng, n: usize, bound: f64) -> Vec<f32> {
    (0..n)
        .map(|_| rng.random_range(-bound..=bound) as f32)
        .collect()
}

impl Decoder {
    pub(crate) fn new(config: &DecoderConfig, device: &Device, seed: u64) -> Decoder {
        let mut rng = StdRng::seed_from_u64(seed);
        let sizes = config.layer_sizes();
        let last = sizes.len() - 1;
        let layers = sizes
            .iter()
            .enumerate()
            .map(|(i, &(fan_in, fan_out))| {
                let n = fan_in as f64;
                // docs/training.md: first layer U(±1/n) under sin(ω₀ ·); hidden U(±√(6/n)) (ω₀ folded);
                // the linear output layer as SIREN's last layer, U(±√(6/n)/ω₀).
                let wb = if i == 0 {
                    1.0 / n
                } else if i < last {
                    (6.0 / n).sqrt()
                } else {
                    (6.0 / n).sqrt() / config.omega0
                };
                let w = uniform(&mut rng, fan_in * fan_out, wb);
                // The output bias starts at 0: a bias beyond the loss clamp δ would
                // leave every prediction clamped, with zero gradient.
                let b = if i < last {
                    uniform(&mut rng, fan_out, 1.0 / n.sqrt())
                } else {
                    vec![0.0; fan_out]
                };
                // c starts at the largest absolute row sum, so no row is clipped at first.
                let mut max_row = 0.0f32;
                for j in 0..fan_out {
                    let s: f32 = (0..fan_in).map(|k| w[k * fan_out + j].abs()).sum();
                    max_row = max_row.max(s);
                }
                SineLayer {
                    weight: Param::from_tensor(Tensor::from_data(
                        TensorData::new(w, [fan_in, fan_out]),
                        device,
                    )),
                    bias: Param::from_tensor(Tensor::from_data(
                        TensorData::new(b, [fan_out]),
                        device,
                    )),
                    bound: Param::from_tensor(Tensor::from_data(
                        TensorData::new(vec![max_row], [1]),
                        device,
                    )),
                }
            })
            .collect();
        Decoder {
            layers,
            config: config.clone(),
        }
    }

    /// `f` at `[z, x]` rows: `codes` `[N, latent]`, `points` `[N, dim]` → `[N, 1]`.
    pub fn forward(&self, codes: Tensor<2>, points: Tensor<2>) -> Tensor<2> {
        self.forward_input(Tensor::cat(vec![codes, points], 1))
    }

    /// `f` at rows `u = [z, x]`, `[N, latent + dim]` → `[N, 1]`.
    pub fn forward_input(&self, input: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = input.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            if self.config.latent_in == Some(i) {
                h = Tensor::cat(vec![h, input.clone()], 1);
            }
            let a = h.matmul(layer.effective_weight(self.config.lipschitz))
                + layer.bias.val().unsqueeze_dim(0);
            h = if i == 0 {
                (a * self.config.omega0).sin()
            } else if i < last {
                a.sin()
            } else {
                a
            };
        }
        h
    }

    /// The Lipschitz term of the loss, `[1]` (zero when the penalty is off).
    pub fn lipschitz_penalty(&self) -> Tensor<1> {
        let alpha = self.config.lipschitz_alpha;
        let bounds = self.layers.iter().map(|l| softplus(l.bound.val(), 1.0));
        match self.config.lipschitz {
            LipschitzPenalty::Off => self.layers[0].bound.val() * 0.0,
            LipschitzPenalty::Product => {
                bounds.reduce(|a, b| a * b).expect("at least one layer") * alpha
            }
            LipschitzPenalty::LogSum => {
                bounds
                    .map(|b| b.log())
                    .reduce(|a, b| a + b)
                    .expect("at least one layer")
                    * alpha
            }
        }
    }

    /// An upper bound of the Lipschitz constant of `f` in its input:
    /// `ω₀ Πᵢ ‖Wᵢ‖∞` with the applied (clipped) weights.
    pub fn lipschitz_bound(&self) -> f64 {
        let mut bound = self.config.omega0;
        for l in &self.layers {
            let w = l.effective_weight(self.config.lipschitz);
            let max_row: f32 = w.abs().sum_dim(0).max().into_scalar();
            bound *= max_row as f64;
        }
        bound
    }

    pub fn num_params(&self) -> usize {
        Module::num_params(self)
    }
}

/// The auto-decoder's latent table: one trainable code per training shape.
#[derive(Module, Debug)]
pub struct Latents {
    /// `[shapes, latent]`.
    pub codes: Param<Tensor<2>>,
}

impl Latents {
    /// Codes drawn from `N(0, σ²)` (DeepSDF: σ = 0.01), deterministic for a seed.
    pub fn new(shapes: usize, latent: usize, sigma: f64, device: &Device, seed: u64) -> Latents {
        let mut rng = StdRng::seed_from_u64(seed);
        let values: Vec<f32> = (0..shapes * latent)
            .map(|_| (gaussian(&mut rng) * sigma) as f32)
            .collect();
        Latents::from_values(values, shapes, latent, device)
    }

    pub fn from_values(values: Vec<f32>, shapes: usize, latent: usize, device: &Device) -> Latents {
        Latents {
            codes: Param::from_tensor(Tensor::from_data(
                TensorData::new(values, [shapes, latent]),
                device,
            )),
        }
    }

    /// Codes of the given shapes, one row each.
    pub fn select(&self, ids: Tensor<1, Int>) -> Tensor<2> {
        self.codes.val().select(0, ids)
    }

    pub fn len(&self) -> usize {
        self.codes.val().dims()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Code `i` as plain numbers.
    pub fn code(&self, i: usize) -> Vec<f32> {
        let d = self.codes.val().dims()[1];
        let all: Vec<f32> = crate::values(self.codes.val());
        all[i * d..(i + 1) * d].to_vec()
    }

    /// All codes as rows.
    pub fn rows(&self) -> Vec<Vec<f32>> {
        let [n, d] = self.codes.val().dims();
        let all: Vec<f32> = crate::values(self.codes.val());
        (0..n).map(|i| all[i * d..(i + 1) * d].to_vec()).collect()
    }
}

/// A standard normal draw (Box–Muller), so codes depend only on the seed.
pub fn gaussian(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
