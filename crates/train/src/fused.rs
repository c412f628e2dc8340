//! The fused training step: the loss of docs/training.md and its gradients in every weight,
//! bias, Lipschitz bound and latent code, written by hand on plain `f32` buffers.
//!
//! Why: burn's autodiff step spends half its time outside the matrix products
//! (scalar libm `sin`/`cos` forward and backward, and one pass over the activations per
//! elementwise operation). Here each hidden layer is one product forward and two
//! backward (weight gradient and input adjoint), `sin` and `cos` are taken once per
//! entry (vectorised, [`idrag_model::sine`]), and the elementwise work is folded into
//! passes that run anyway. The optimiser (burn's Adam), the checkpoint files and the
//! schedule stay those of the burn engine, so a run can switch engines between
//! checkpoints; the burn engine stays the reference this one is tested against.
//!
//! Per layer, with input rows `u`, weights `W` `[fan_in, fan_out]` (burn's layout) and
//! bound `c` (Liu et al. 2022, docs/training.md):
//! - effective weight: `r_j = Σ_k |W_kj|`, `q_j = softplus(c) / r_j`,
//!   `Ŵ_kj = W_kj min(1, q_j)` (no clipping when the penalty is off);
//! - forward: `a = ω (u Ŵ + b)` with `ω = ω₀` on the first layer and 1 after,
//!   `h = sin a` (cos a kept), the output `f = h Ŵ + b`;
//! - loss: `mean |clamp(f) − clamp(s)|` with [`crate::clamped_l1`]'s straight-through
//!   clamp, `+ λ mean_s ‖z_s‖²`, `+` the Lipschitz term;
//! - backward, from `ā = ∂L/∂a = h̄ ⊙ cos a`: `∂Ŵ = ω uᵀ ā`, `∂b = ω Σ_rows ā`,
//!   `ū = ā (ωŴ)ᵀ`, and `h̄` of the layer below is `ū`'s part for its output;
//! - through the clipping, for a clipped column (`q_j < 1`):
//!   `∂W_kj = q_j ∂Ŵ_kj − sign(W_kj) (q_j / r_j) Σ_k' ∂Ŵ_k'j W_k'j` and
//!   `∂c += σ(c) Σ_j (1/r_j) Σ_k ∂Ŵ_kj W_kj`; unclipped columns pass `∂Ŵ` through.
//!
//! The input `[z, x]` (first layer, and DeepSDF's re-injection) is never built: a
//! batch holds whole shapes, whose rows share `z`, so `u Ŵ = z_s Ŵ_z + x Ŵ_x` takes the
//! `z` part once per shape, `∂Ŵ_z = ω Σ_s z_sᵀ A_s` and `z̄_s = A_s (ωŴ_z)ᵀ` with
//! `A_s = Σ_{rows of s} ā`.

use crate::loss::{Batch, BatchGradients, LossTerms, LossWeights, clamped_l1_row, code_term};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use idrag_model::{Decoder, DecoderConfig, Latents, LipschitzPenalty, NetLayer, SineNet, values};
use rayon::prelude::*;

use idrag_model::dense::ROW_CHUNK as CHUNK;
use idrag_model::dense::{Threads, product};

/// The trainable numbers, layer by layer (the output layer last), and the latent table.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameters {
    /// `[fan_in, fan_out]` row-major per layer.
    pub weights: Vec<Vec<f32>>,
    pub biases: Vec<Vec<f32>>,
    /// The Lipschitz bounds `cᵢ`.
    pub bounds: Vec<f32>,
    /// `[shapes, latent]` row-major.
    pub codes: Vec<f32>,
}

impl Parameters {
    /// The numbers of a burn decoder and latent table.
    pub fn of(decoder: &Decoder, latents: &Latents) -> Parameters {
        Parameters {
            weights: decoder
                .layers
                .iter()
                .map(|l| values(l.weight.val()))
                .collect(),
            biases: decoder
                .layers
                .iter()
                .map(|l| values(l.bias.val()))
                .collect(),
            bounds: decoder
                .layers
                .iter()
                .map(|l| values(l.bound.val())[0])
                .collect(),
            codes: values(latents.codes.val()),
        }
    }

    /// These numbers as the gradients of `decoder`'s and `latents`' parameters, for
    /// burn's optimisers (on `device`'s inner, non-autodiff device).
    pub fn into_gradients(
        self,
        decoder: &Decoder,
        latents: &Latents,
        device: &Device,
    ) -> (GradientsParams, GradientsParams) {
        let device = device.clone().inner();
        let mut gw = GradientsParams::new();
        let off = decoder.config.lipschitz == LipschitzPenalty::Off;
        for (i, layer) in decoder.layers.iter().enumerate() {
            let dims = layer.weight.val().dims();
            let w = Tensor::<2>::from_data(TensorData::new(self.weights[i].clone(), dims), &device);
            gw.register(layer.weight.id, w);
            let n = self.biases[i].len();
            let b = Tensor::<1>::from_data(TensorData::new(self.biases[i].clone(), [n]), &device);
            gw.register(layer.bias.id, b);
            // With the penalty off, burn's graph reaches only the first bound (`0 · c₀`).
            if !off || i == 0 {
                let c = Tensor::<1>::from_data(TensorData::new(vec![self.bounds[i]], [1]), &device);
                gw.register(layer.bound.id, c);
            }
        }
        let mut gz = GradientsParams::new();
        let dims = latents.codes.val().dims();
        let z = Tensor::<2>::from_data(TensorData::new(self.codes, dims), &device);
        gz.register(latents.codes.id, z);
        (gw, gz)
    }
}

/// Buffers of one step, kept between steps (a run's memory does not grow).
#[derive(Default)]
struct Workspace {
    rows: usize,
    /// `sin a` and `cos a` of every hidden layer, `[rows, fan_out]`.
    sines: Vec<Vec<f32>>,
    cosines: Vec<Vec<f32>>,
    /// Pre-activations, then adjoints: two `[rows, widest]` buffers used in turn.
    front: Vec<f32>,
    back: Vec<f32>,
    /// `∂L/∂f` per row.
    df: Vec<f32>,
}

/// The fused step for one decoder shape.
pub struct FusedStep {
    config: DecoderConfig,
    sizes: Vec<(usize, usize)>,
    ws: Workspace,
}

/// `softplus(c)` and its derivative `σ(c)`, as burn computes them (`ln(1 + eᶜ)`).
fn softplus(c: f64) -> (f64, f64) {
    let sp = if c > 30.0 { c } else { c.exp().ln_1p() };
    (sp, 1.0 / (1.0 + (-c).exp()))
}

/// The effective layers of one step: `ωŴ` and `ωb` (the clipped weight and the bias
/// with the layer's frequency folded in) in [`SineNet`]'s layout, whose re-injection
/// rule the passes follow, and each layer's clipping.
struct Layers {
    net: SineNet<f32>,
    clips: Vec<Clip>,
}

/// A layer's clipping, per column: `q_j` and `r_j`.
struct Clip {
    q: Vec<f32>,
    r: Vec<f32>,
}

impl FusedStep {
    pub fn new(config: &DecoderConfig) -> FusedStep {
        FusedStep {
            sizes: config.layer_sizes(),
            config: config.clone(),
            ws: Workspace::default(),
        }
    }

    /// Layer `i`'s effective numbers and its clipping.
    fn effective(&self, params: &Parameters, i: usize) -> (NetLayer<f32>, Clip) {
        let (fan_in, fan_out) = self.sizes[i];
        let omega = self.omega(i);
        let w = &params.weights[i];
        let layer = |w: Vec<f32>| {
            let mut wt = vec![0.0; w.len()];
            for (k, row) in w.chunks_exact(fan_out).enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    wt[j * fan_in + k] = v;
                }
            }
            NetLayer {
                fan_in,
                fan_out,
                w,
                wt,
                b: params.biases[i].iter().map(|v| v * omega).collect(),
                sine: i < self.config.layers,
            }
        };
        if self.config.lipschitz == LipschitzPenalty::Off {
            let clip = Clip {
                q: vec![1.0; fan_out],
                r: vec![1.0; fan_out],
            };
            return (layer(w.iter().map(|v| v * omega).collect()), clip);
        }
        let (sp, _) = softplus(params.bounds[i] as f64);
        let mut r = vec![0.0f32; fan_out];
        for row in w.chunks_exact(fan_out).take(fan_in) {
            for (r, v) in r.iter_mut().zip(row) {
                *r += v.abs();
            }
        }
        let r: Vec<f32> = r.into_iter().map(|r| r.max(1e-12)).collect();
        let q: Vec<f32> = r.iter().map(|&r| (sp / r as f64) as f32).collect();
        let mut we = w.clone();
        for row in we.chunks_exact_mut(fan_out) {
            for (v, &q) in row.iter_mut().zip(&q) {
                *v = *v * q.min(1.0) * omega;
            }
        }
        (layer(we), Clip { q, r })
    }

    /// [`run`](Self::run) on a burn decoder and latent table, the gradients as
    /// burn's optimisers take them: the fused twin of [`crate::burn_gradients`].
    pub fn gradients(
        &mut self,
        decoder: &Decoder,
        latents: &Latents,
        batch: Batch,
        loss: LossWeights,
        device: &Device,
    ) -> BatchGradients {
        let (terms, grads) = self.run(&Parameters::of(decoder, latents), batch, loss);
        let (decoder, codes) = grads.into_gradients(decoder, latents, device);
        BatchGradients {
            terms,
            decoder,
            codes,
        }
    }

    /// Loss and gradients of one batch (the gradients' layout is `params`'): the
    /// forward pass, the loss with `∂L/∂f`, the backward pass, then the Lipschitz and
    /// code terms.
    pub fn run(
        &mut self,
        params: &Parameters,
        batch: Batch,
        loss: LossWeights,
    ) -> (LossTerms, Parameters) {
        let rows = batch.shapes.len() * batch.samples;
        assert_eq!(
            batch.points.len(),
            rows * self.config.dim,
            "points of the batch"
        );
        assert_eq!(batch.sdf.len(), rows, "distances of the batch");
        let (layers, input) = self.forward_batch(params, batch);
        let l1 = self.output_loss(&layers, batch, loss.clamp);
        let mut grads = self.backward(&layers, params, &input);
        let lipschitz = self.lipschitz(params, &layers.clips, &mut grads);
        let code_reg = code_term(
            &params.codes,
            batch.shapes,
            self.config.latent,
            loss.code_reg,
            &mut grads.codes,
        );
        let terms = LossTerms {
            l1,
            code_reg,
            lipschitz,
        };
        (terms, grads)
    }

    /// The decoder's values `f` at the batch's rows: the forward pass alone (what the
    /// loss compares with the samples' distances).
    pub fn predictions(&mut self, params: &Parameters, batch: Batch) -> Vec<f32> {
        let (layers, _) = self.forward_batch(params, batch);
        let out = &layers.net.layers[self.config.layers];
        self.ws.sines[self.config.layers - 1]
            .chunks_exact(out.fan_in)
            .map(|h| output(h, out))
            .collect()
    }

    /// The effective layers, the batch's input rows, and the forward pass through the
    /// hidden layers into the workspace.
    fn forward_batch<'a>(
        &mut self,
        params: &'a Parameters,
        batch: Batch<'a>,
    ) -> (Layers, InputRows<'a>) {
        let layers = self.layers(params);
        self.ws.resize(batch.sdf.len(), &self.sizes);
        let input = InputRows {
            batch,
            codes: &params.codes,
            latent: self.config.latent,
            dim: self.config.dim,
        };
        self.forward(&layers, &input);
        (layers, input)
    }

    /// `ω` of layer `i`: ω₀ on the first, 1 after.
    fn omega(&self, i: usize) -> f32 {
        if i == 0 {
            self.config.omega0 as f32
        } else {
            1.0
        }
    }

    /// Every layer's effective numbers: what the forward pass and `ū` use.
    fn layers(&self, params: &Parameters) -> Layers {
        let (layers, clips) = (0..=self.config.layers)
            .map(|i| self.effective(params, i))
            .unzip();
        let cfg = &self.config;
        Layers {
            net: SineNet {
                layers,
                dim: cfg.dim,
                latent: cfg.latent,
                latent_in: cfg.latent_in,
            },
            clips,
        }
    }

    /// The hidden layers: `sin a` and `cos a` of each into the workspace.
    fn forward(&mut self, layers: &Layers, input: &InputRows) {
        let rows = input.batch.shapes.len() * input.batch.samples;
        let ws = &mut self.ws;
        for i in 0..self.config.layers {
            let fan_out = self.sizes[i].1;
            let pre = &mut ws.front[..rows * fan_out];
            let l = &layers.net.layers[i];
            let w = &l.w;
            match layers.net.input_offset(i) {
                Some(off) => input.project(w, fan_out, off, &l.b, pre),
                None => broadcast_rows(pre, &l.b),
            }
            if i > 0 {
                let prev = self.sizes[i - 1].1;
                // pre += h W'[..prev]
                product(
                    (rows, fan_out, prev),
                    pre,
                    true,
                    (&ws.sines[i - 1], prev, 1),
                    (w, fan_out, 1),
                    Threads::All,
                );
            }
            let (s, c) = (&mut ws.sines[i], &mut ws.cosines[i]);
            pre.par_chunks(CHUNK * fan_out)
                .zip(s.par_chunks_mut(CHUNK * fan_out))
                .zip(c.par_chunks_mut(CHUNK * fan_out))
                .for_each(|((a, s), c)| idrag_model::sine::sin_cos_slice(a, s, c));
        }
    }

    /// The output `f = h ŵ + b` and the L1 term; `∂L/∂f` per row into the workspace.
    fn output_loss(&mut self, layers: &Layers, batch: Batch, clamp: f64) -> f64 {
        let hidden = self.config.layers;
        let rows = batch.sdf.len();
        let prev = self.sizes[hidden].0;
        let out = &layers.net.layers[hidden];
        let delta = clamp as f32;
        let inv_rows = 1.0 / rows as f32;
        let ws = &mut self.ws;
        ws.sines[hidden - 1]
            .par_chunks(CHUNK * prev)
            .zip(ws.df.par_chunks_mut(CHUNK))
            .zip(batch.sdf.par_chunks(CHUNK))
            .map(|((h, df), sdf)| {
                let mut sum = 0.0f64;
                for ((h, df), &s) in h.chunks_exact(prev).zip(df.iter_mut()).zip(sdf) {
                    let f = output(h, out);
                    let (e, d) = clamped_l1_row(f, s, delta);
                    sum += e as f64;
                    *df = d * inv_rows;
                }
                sum
            })
            .collect::<Vec<f64>>()
            .iter()
            .sum::<f64>()
            / rows as f64
    }

    /// From `∂L/∂f` down: `∂Ŵ`, `∂b` of every layer and the codes' share of the L1
    /// term (the clipping and the Lipschitz term come after, in [`Self::lipschitz`]).
    fn backward(&mut self, layers: &Layers, params: &Parameters, input: &InputRows) -> Parameters {
        let hidden = self.config.layers;
        let rows = input.batch.shapes.len() * input.batch.samples;
        let mut grads = Parameters {
            weights: self.sizes.iter().map(|&(i, o)| vec![0.0; i * o]).collect(),
            biases: self.sizes.iter().map(|&(_, o)| vec![0.0; o]).collect(),
            bounds: vec![0.0; hidden + 1],
            codes: vec![0.0; params.codes.len()],
        };
        let omegas: Vec<f32> = (0..hidden).map(|i| self.omega(i)).collect();
        let ws = &mut self.ws;
        // Output layer: ∂ŵ = hᵀ ∂f, ∂b = Σ ∂f, then ā of the last hidden layer
        // = ∂f ŵ ⊙ cos a.
        let prev = self.sizes[hidden].0;
        let w_out = &layers.net.layers[hidden].w;
        product(
            (prev, 1, rows),
            &mut grads.weights[hidden],
            false,
            (&ws.sines[hidden - 1], 1, prev),
            (&ws.df, 1, 1),
            Threads::All,
        );
        grads.biases[hidden][0] = ws.df.iter().map(|&v| v as f64).sum::<f64>() as f32;
        ws.front[..rows * prev]
            .par_chunks_mut(CHUNK * prev)
            .zip(ws.cosines[hidden - 1].par_chunks(CHUNK * prev))
            .zip(ws.df.par_chunks(CHUNK))
            .for_each(|((abar, k), df)| {
                for ((a, k), &g) in abar
                    .chunks_exact_mut(prev)
                    .zip(k.chunks_exact(prev))
                    .zip(df)
                {
                    for ((a, k), w) in a.iter_mut().zip(k).zip(w_out) {
                        *a = g * w * k;
                    }
                }
            });

        // Hidden layers, top down; `front` holds this layer's ā.
        for i in (0..hidden).rev() {
            let fan_out = self.sizes[i].1;
            let om = omegas[i];
            let abar = &ws.front[..rows * fan_out];
            let g = &mut grads.weights[i];
            let prev = if i > 0 { self.sizes[i - 1].1 } else { 0 };
            if i > 0 {
                // ∂Ŵ[..prev] = ω hᵀ ā
                product(
                    (prev, fan_out, rows),
                    &mut g[..prev * fan_out],
                    false,
                    (&ws.sines[i - 1], 1, prev),
                    (abar, fan_out, 1),
                    Threads::All,
                );
            }
            let sums = column_sums(abar, fan_out, input.batch.samples);
            let bias_grad = &mut grads.biases[i];
            for s in &sums {
                for (b, v) in bias_grad.iter_mut().zip(s) {
                    *b += v;
                }
            }
            let l = &layers.net.layers[i];
            if let Some(off) = layers.net.input_offset(i) {
                input.backward(&l.w, fan_out, off, abar, &sums, g, &mut grads.codes);
            }
            for v in g.iter_mut() {
                *v *= om;
            }
            for b in bias_grad.iter_mut() {
                *b *= om;
            }
            if i > 0 {
                // ū = ā (ωŴ[..prev])ᵀ, then ā of the layer below = ū ⊙ cos a.
                let ubar = &mut ws.back[..rows * prev];
                product(
                    (rows, prev, fan_out),
                    ubar,
                    false,
                    (abar, fan_out, 1),
                    (&l.wt, l.fan_in, 1),
                    Threads::All,
                );
                ubar.par_chunks_mut(CHUNK * prev)
                    .zip(ws.cosines[i - 1].par_chunks(CHUNK * prev))
                    .for_each(|(u, k)| {
                        for (u, k) in u.iter_mut().zip(k) {
                            *u *= k;
                        }
                    });
                std::mem::swap(&mut ws.front, &mut ws.back);
            }
        }
        grads
    }

    /// Turns `grads.weights` from `∂Ŵ` into `∂W`, fills `grads.bounds`, and returns the
    /// Lipschitz term of the loss.
    fn lipschitz(&self, params: &Parameters, clips: &[Clip], grads: &mut Parameters) -> f64 {
        let cfg = &self.config;
        let alpha = cfg.lipschitz_alpha;
        let sp: Vec<(f64, f64)> = params.bounds.iter().map(|&c| softplus(c as f64)).collect();
        let value = match cfg.lipschitz {
            // As burn's engine: `0 · c₀`, a zero gradient for the first bound only.
            LipschitzPenalty::Off => return 0.0,
            LipschitzPenalty::LogSum => alpha * sp.iter().map(|s| s.0.ln()).sum::<f64>(),
            LipschitzPenalty::Product => alpha * sp.iter().map(|s| s.0).product::<f64>(),
        };
        for (i, &(fan_in, fan_out)) in self.sizes.iter().enumerate() {
            let (w, e, g) = (&params.weights[i], &clips[i], &mut grads.weights[i]);
            // t_j = Σ_k ∂Ŵ_kj W_kj
            let mut t = vec![0.0f64; fan_out];
            for (gr, wr) in g
                .chunks_exact(fan_out)
                .zip(w.chunks_exact(fan_out))
                .take(fan_in)
            {
                for ((t, &g), &w) in t.iter_mut().zip(gr).zip(wr) {
                    *t += g as f64 * w as f64;
                }
            }
            let mut dc = 0.0f64;
            for (j, &t) in t.iter().enumerate() {
                if e.q[j] < 1.0 {
                    dc += t / e.r[j] as f64;
                }
            }
            for (gr, wr) in g.chunks_exact_mut(fan_out).zip(w.chunks_exact(fan_out)) {
                for j in 0..fan_out {
                    let q = e.q[j];
                    if q < 1.0 {
                        let sign = if wr[j] > 0.0 {
                            1.0
                        } else if wr[j] < 0.0 {
                            -1.0
                        } else {
                            0.0
                        };
                        gr[j] = q * gr[j] - sign * ((q / e.r[j]) as f64 * t[j]) as f32;
                    }
                }
            }
            let (s_i, sigma_i) = sp[i];
            let penalty = match cfg.lipschitz {
                LipschitzPenalty::LogSum => alpha / s_i,
                LipschitzPenalty::Product => {
                    alpha
                        * sp.iter()
                            .enumerate()
                            .filter(|&(k, _)| k != i)
                            .map(|(_, s)| s.0)
                            .product::<f64>()
                }
                LipschitzPenalty::Off => 0.0,
            };
            grads.bounds[i] = (sigma_i * (dc + penalty)) as f32;
        }
        value
    }
}

impl Workspace {
    fn resize(&mut self, rows: usize, sizes: &[(usize, usize)]) {
        let hidden = sizes.len() - 1;
        let widest = sizes.iter().map(|&(i, o)| i.max(o)).max().unwrap_or(1);
        if self.rows == rows && self.sines.len() == hidden {
            return;
        }
        self.rows = rows;
        self.sines = sizes[..hidden]
            .iter()
            .map(|&(_, o)| vec![0.0; rows * o])
            .collect();
        self.cosines = self.sines.clone();
        self.front = vec![0.0; rows * widest];
        self.back = vec![0.0; rows * widest];
        self.df = vec![0.0; rows];
    }
}

/// The rows `[z_s, x]` of a batch, never stored as a matrix.
struct InputRows<'a> {
    batch: Batch<'a>,
    codes: &'a [f32],
    latent: usize,
    dim: usize,
}

impl InputRows<'_> {
    /// `out = b + [z, x] W[off..off + latent + dim]` (`W` `[_, n]` row-major).
    fn project(&self, w: &[f32], n: usize, off: usize, b: &[f32], out: &mut [f32]) {
        let (latent, dim, samples) = (self.latent, self.dim, self.batch.samples);
        // z_s W_z + b once per shape.
        let per_shape: Vec<Vec<f32>> = self
            .batch
            .shapes
            .iter()
            .map(|&s| {
                let mut v = b.to_vec();
                let z = &self.codes[s * latent..(s + 1) * latent];
                for (l, &zl) in z.iter().enumerate() {
                    let row = &w[(off + l) * n..(off + l + 1) * n];
                    for (v, w) in v.iter_mut().zip(row) {
                        *v += zl * w;
                    }
                }
                v
            })
            .collect();
        let wx = &w[(off + latent) * n..(off + latent + dim) * n];
        let points = self.batch.points;
        out.par_chunks_mut(CHUNK * n)
            .enumerate()
            .for_each(|(c, block)| {
                for (r, row) in block.chunks_exact_mut(n).enumerate() {
                    let index = c * CHUNK + r;
                    row.copy_from_slice(&per_shape[index / samples]);
                    for (d, &x) in points[index * dim..(index + 1) * dim].iter().enumerate() {
                        for (v, w) in row.iter_mut().zip(&wx[d * n..(d + 1) * n]) {
                            *v += x * w;
                        }
                    }
                }
            });
    }

    /// The input rows' share of a layer's backward pass, from its `ā` and per-shape
    /// sums `A_s`: `∂Ŵ_z = Σ_s z_sᵀ A_s`, `∂Ŵ_x = xᵀ ā` (before the factor ω), and
    /// `z̄_s += A_s (ωŴ_z)ᵀ`.
    #[allow(clippy::too_many_arguments)]
    fn backward(
        &self,
        w_scaled: &[f32],
        n: usize,
        off: usize,
        abar: &[f32],
        sums: &[Vec<f32>],
        grad_w: &mut [f32],
        grad_codes: &mut [f32],
    ) {
        let (latent, dim) = (self.latent, self.dim);
        let rows = abar.len() / n;
        let om_w = &mut grad_w[off * n..(off + latent + dim) * n];
        for (k, &s) in self.batch.shapes.iter().enumerate() {
            let z = &self.codes[s * latent..(s + 1) * latent];
            let gz = &mut grad_codes[s * latent..(s + 1) * latent];
            for l in 0..latent {
                let wrow = &w_scaled[(off + l) * n..(off + l + 1) * n];
                let grow = &mut om_w[l * n..(l + 1) * n];
                let mut dz = 0.0f32;
                for ((g, a), w) in grow.iter_mut().zip(&sums[k]).zip(wrow) {
                    *g += z[l] * a;
                    dz += a * w;
                }
                gz[l] += dz;
            }
        }
        product(
            (dim, n, rows),
            &mut om_w[latent * n..],
            false,
            (self.batch.points, 1, dim),
            (abar, n, 1),
            Threads::All,
        );
    }
}

/// The output layer's `f = h ŵ + b` for one row `h` of the last hidden layer.
fn output(h: &[f32], out: &NetLayer<f32>) -> f32 {
    h.iter().zip(&out.w).map(|(h, w)| h * w).sum::<f32>() + out.b[0]
}

/// `out[r] = b` for every row.
fn broadcast_rows(out: &mut [f32], b: &[f32]) {
    for row in out.chunks_exact_mut(b.len()) {
        row.copy_from_slice(b);
    }
}

/// Per shape (blocks of `samples` rows), the column sums of `a` `[rows, n]`.
fn column_sums(a: &[f32], n: usize, samples: usize) -> Vec<Vec<f32>> {
    a.par_chunks(samples * n)
        .map(|block| {
            let mut sum = vec![0.0f32; n];
            for row in block.chunks_exact(n) {
                for (s, v) in sum.iter_mut().zip(row) {
                    *s += v;
                }
            }
            sum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::burn_gradients;
    use burn::module::Param;
    use idrag_model::conformance::{self, SirenEvaluator, Subject};
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn max_rel(a: &[f32], b: &[f32]) -> f64 {
        let scale = b.iter().fold(1e-6f64, |m, v| m.max(v.abs() as f64));
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .fold(0.0, f64::max)
            / scale
    }

    /// The fused step against burn's autodiff on the same decoder and batch: loss
    /// terms and every gradient. `clip` lowers the bounds below the row sums, so the
    /// normalisation's backward is exercised.
    fn agrees_with_burn(config: DecoderConfig, clip: bool) {
        let device = Device::flex().autodiff();
        let mut decoder = config.init(&device, 3);
        if clip {
            for layer in decoder.layers.iter_mut() {
                let w = values(layer.weight.val());
                let fan_out = layer.weight.val().dims()[1];
                let mut rows = vec![0.0f32; fan_out];
                for (k, v) in w.iter().enumerate() {
                    rows[k % fan_out] += v.abs();
                }
                rows.sort_by(f32::total_cmp);
                // softplus(c) between the middle row sums: about half the columns
                // clipped, none on the edge q = 1 (where the derivative jumps).
                let mid = fan_out / 2;
                let target = if fan_out > 1 {
                    0.5 * (rows[mid - 1] + rows[mid]) as f64
                } else {
                    0.5 * rows[0] as f64
                };
                let c = (target.exp() - 1.0).ln() as f32;
                layer.bound =
                    Param::from_tensor(Tensor::from_data(TensorData::new(vec![c], [1]), &device));
            }
        }
        let latents = Latents::new(5, config.latent, 0.3, &device, 4);
        let shapes = [3usize, 1, 4];
        let samples = 40;
        let mut rng = StdRng::seed_from_u64(9);
        let rows = shapes.len() * samples;
        let points: Vec<f32> = (0..rows * config.dim)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let sdf: Vec<f32> = points
            .chunks(config.dim)
            .map(|p| p.iter().map(|v| v * v).sum::<f32>().sqrt() - 0.5)
            .collect();
        let batch = Batch {
            shapes: &shapes,
            samples,
            points: &points,
            sdf: &sdf,
        };
        let loss = LossWeights {
            clamp: 0.1,
            code_reg: 1e-2,
        };
        let BatchGradients {
            terms: reference,
            decoder: gw,
            codes: gz,
        } = burn_gradients(&decoder, &latents, batch, loss, &device);
        let mut fused = FusedStep::new(&config);
        let (terms, grads) = fused.run(&Parameters::of(&decoder, &latents), batch, loss);
        for (a, b, what) in [
            (terms.l1, reference.l1, "l1"),
            (terms.code_reg, reference.code_reg, "code_reg"),
            (terms.lipschitz, reference.lipschitz, "lipschitz"),
        ] {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs().max(1e-3),
                "{what}: {a} vs {b}"
            );
        }
        let mut clipped_gradients = 0;
        for (i, layer) in decoder.layers.iter().enumerate() {
            let w = values(gw.get::<2>(layer.weight.id).expect("weight gradient"));
            let b = values(gw.get::<1>(layer.bias.id).expect("bias gradient"));
            assert!(
                max_rel(&grads.weights[i], &w) < 2e-4,
                "W{i}: {}",
                max_rel(&grads.weights[i], &w)
            );
            assert!(
                max_rel(&grads.biases[i], &b) < 2e-4,
                "b{i}: {}",
                max_rel(&grads.biases[i], &b)
            );
            match gw.get::<1>(layer.bound.id) {
                Some(c) => {
                    let c = values(c)[0];
                    let e = (grads.bounds[i] - c).abs() as f64;
                    assert!(
                        e <= 2e-4 * (c.abs() as f64).max(1e-6),
                        "c{i}: {} vs {c}",
                        grads.bounds[i]
                    );
                    if c.abs() > 1e-6 {
                        clipped_gradients += 1;
                    }
                }
                None => assert_eq!(grads.bounds[i], 0.0),
            }
        }
        if clip {
            assert!(
                clipped_gradients > 0,
                "no bound got a gradient from the loss"
            );
        }
        let z = values(gz.get::<2>(latents.codes.id).expect("latent gradient"));
        assert!(
            max_rel(&grads.codes, &z) < 2e-4,
            "z: {}",
            max_rel(&grads.codes, &z)
        );
        assert!(z.iter().any(|v| v.abs() > 0.0));
    }

    #[test]
    fn fused_gradients_match_burn_2d_with_clipping() {
        let cfg = DecoderConfig::new(2)
            .with_hidden(16)
            .with_layers(2)
            .with_latent(4);
        agrees_with_burn(cfg, true);
    }

    #[test]
    fn fused_gradients_match_burn_3d_with_the_latent_reinjected() {
        let mut cfg = DecoderConfig::new(3)
            .with_hidden(24)
            .with_layers(4)
            .with_latent(3);
        cfg.latent_in = Some(2);
        agrees_with_burn(cfg.clone(), false);
        agrees_with_burn(cfg, true);
    }

    #[test]
    fn fused_gradients_match_burn_with_every_penalty() {
        let base = DecoderConfig::new(3)
            .with_hidden(12)
            .with_layers(3)
            .with_latent(2);
        agrees_with_burn(
            base.clone().with_lipschitz(LipschitzPenalty::Product, 1e-3),
            true,
        );
        agrees_with_burn(base.with_lipschitz(LipschitzPenalty::Off, 0.0), false);
    }

    /// The fused step's forward pass, from the decoder's raw numbers (its own
    /// clipping and ω), one shape whose rows are the points.
    struct Forward {
        step: FusedStep,
        params: Parameters,
    }

    impl SirenEvaluator for Forward {
        const TOLERANCE: f64 = 1e-5;
        fn new(s: &Subject) -> Self {
            let code: Vec<f32> = s.code.iter().map(|&v| v as f32).collect();
            let latents = Latents::from_values(code, 1, s.code.len(), &conformance::device());
            Forward {
                step: FusedStep::new(&s.decoder.config),
                params: Parameters::of(&s.decoder, &latents),
            }
        }
        fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
            let flat: Vec<f32> = points.iter().flatten().map(|&v| v as f32).collect();
            let sdf = vec![0.0; points.len()];
            let batch = Batch {
                shapes: &[0],
                samples: points.len(),
                points: &flat,
                sdf: &sdf,
            };
            self.step
                .predictions(&self.params, batch)
                .into_iter()
                .map(f64::from)
                .collect()
        }
    }

    idrag_model::siren_conformance!(fused_forward, Forward, [values]);
}
