//! A decoder with one latent code, evaluated fast at many points: the value path of
//! meshing, rendering, picking and evaluation.
//!
//! What the fused training step taught: the input `u = [z, x]` is never built. With
//! one code per call, the code's share of the first layer (and of DeepSDF's
//! re-injection) is a constant, `b' = b + W_z z`, computed once per shape; each point
//! then costs `x`'s `dim` columns there and one matrix product per hidden layer
//! ([`crate::dense::product`]), with `sin` taken by the vectorised
//! [`crate::sine::sin_slice`]. Rows are split into fixed chunks run on all of
//! rayon's threads, each chunk with its own buffers.
//!
//! Gradients ([`ShapeDecoder::values_and_gradients`]) run the chunk backward from
//! `∂f/∂f = 1`: `h̄ = w_out`, `ā = h̄ ⊙ cos a`, `h̄ᵢ₋₁ = ā Ŵᵢᵀ` (one product per layer),
//! and `x̄ += ā W_xᵀ` where `x` enters (the first layer, the re-injection), about twice
//! the cost of values alone.

use crate::Decoder;
use crate::dense::{Threads, product};
use crate::net::SineNet;
use idrag_sdf::{Lipschitz, Sdf};
use rayon::prelude::*;
use std::sync::Arc;

use crate::dense::ROW_CHUNK as CHUNK;

/// A decoder's effective weights (Lipschitz clipping applied, ω₀ folded into the first
/// layer) as `f32` buffers, shared by every code evaluated with it.
pub type DecoderNet = SineNet<f32>;

impl SineNet<f32> {
    /// From a burn decoder's effective weights.
    pub fn of(decoder: &Decoder) -> DecoderNet {
        DecoderNet::from_plain(&decoder.to_plain())
    }
}

/// A decoder with one code: `f(z, ·)` as a value field.
#[derive(Clone, Debug)]
pub struct ShapeDecoder {
    net: Arc<DecoderNet>,
    /// Per layer, the bias with the code's share folded in (`b + W_z z` where `z`
    /// enters, `b` elsewhere).
    biases: Vec<Vec<f32>>,
}

/// What a backward pass accumulates: `∂f/∂x` per point, `∂f/∂z` per point
/// (`[rows, latent]` row-major), or both from one walk down the layers.
struct Adjoint<'a> {
    point: Option<&'a mut [[f32; 3]]>,
    code: Option<&'a mut [f32]>,
}

/// One chunk's buffers, reused across the chunks a thread runs.
#[derive(Default)]
struct Work {
    /// Per hidden layer: `sin a`, and `cos a` when gradients follow.
    sines: Vec<Vec<f32>>,
    cosines: Vec<Vec<f32>>,
    pre: Vec<f32>,
    adj: [Vec<f32>; 2],
}

impl ShapeDecoder {
    /// `net` at `code` (`code.len()` must be the net's latent size).
    ///
    /// Panics on a code of the wrong length (a caller's bug: callers check the code
    /// against the checkpoint where a user gives it).
    pub fn new(net: Arc<DecoderNet>, code: &[f32]) -> ShapeDecoder {
        assert_eq!(code.len(), net.latent, "latent code length");
        let biases = (0..net.layers.len())
            .map(|i| {
                let l = &net.layers[i];
                let mut b = l.b.clone();
                if let Some(off) = net.input_offset(i) {
                    for (k, &zk) in code.iter().enumerate() {
                        let row = &l.w[(off + k) * l.fan_out..(off + k + 1) * l.fan_out];
                        for (b, &w) in b.iter_mut().zip(row) {
                            *b += zk * w;
                        }
                    }
                }
                b
            })
            .collect();
        ShapeDecoder { net, biases }
    }

    /// A burn decoder at `code`.
    pub fn of(decoder: &Decoder, code: &[f32]) -> ShapeDecoder {
        ShapeDecoder::new(Arc::new(DecoderNet::of(decoder)), code)
    }

    pub fn net(&self) -> &Arc<DecoderNet> {
        &self.net
    }

    /// `f(z, p)` for every point (the first `dim` coordinates are read).
    pub fn values(&self, points: &[[f32; 3]], out: &mut [f32]) {
        assert_eq!(points.len(), out.len(), "one value per point");
        points
            .par_chunks(CHUNK)
            .zip(out.par_chunks_mut(CHUNK))
            .for_each_init(Work::default, |w, (p, o)| self.forward(w, p, o, false));
    }

    /// `f(z, p)` and `∇ₓf(z, p)` for every point (z of a 2D gradient is 0).
    pub fn values_and_gradients(
        &self,
        points: &[[f32; 3]],
        values: &mut [f32],
        gradients: &mut [[f32; 3]],
    ) {
        self.with_adjoints(points, values, Some(gradients), None);
    }

    /// `f(z, p)` and the code Jacobian `∂f/∂z` for every point, `jacobians` row-major
    /// `[points, latent]`: the backward pass of the gradients with the code's rows of
    /// the weights in place of the point's (`z̄ += ā W_zᵀ` where `z` enters), so the
    /// whole Jacobian costs about what the spatial gradients cost. Gauss–Newton fits
    /// of a code to samples (reconstruction) solve with it.
    pub fn values_and_code_jacobians(
        &self,
        points: &[[f32; 3]],
        values: &mut [f32],
        jacobians: &mut [f32],
    ) {
        self.with_adjoints(points, values, None, Some(jacobians));
    }

    /// `f`, `∇ₓf` and `∂f/∂z` at every point from one forward and one backward pass
    /// (the adjoints of `x` and `z` read the same `ā` where the inputs enter): what
    /// carrying a mesh to a new code needs per vertex (`idrag_mesh::CarriedMesh`).
    pub fn values_gradients_and_code_jacobians(
        &self,
        points: &[[f32; 3]],
        values: &mut [f32],
        gradients: &mut [[f32; 3]],
        jacobians: &mut [f32],
    ) {
        self.with_adjoints(points, values, Some(gradients), Some(jacobians));
    }

    /// Values, then one backward pass per chunk into the adjoints asked for.
    fn with_adjoints(
        &self,
        points: &[[f32; 3]],
        values: &mut [f32],
        gradients: Option<&mut [[f32; 3]]>,
        jacobians: Option<&mut [f32]>,
    ) {
        let latent = self.net.latent;
        assert_eq!(points.len(), values.len(), "one value per point");
        let chunks = points.len().div_ceil(CHUNK);
        // Each adjoint cut into the chunks of the points (or none per chunk).
        fn cut<T>(buf: Option<&mut [T]>, rows: usize, chunks: usize) -> Vec<Option<&mut [T]>> {
            match buf {
                Some(b) => b.chunks_mut(rows).map(Some).collect(),
                None => (0..chunks).map(|_| None).collect(),
            }
        }
        if let Some(g) = &gradients {
            assert_eq!(points.len(), g.len(), "one gradient per point");
        }
        if let Some(j) = &jacobians {
            assert_eq!(points.len() * latent, j.len(), "one Jacobian row per point");
        }
        let gradients = cut(gradients, CHUNK, chunks);
        let jacobians = cut(jacobians, CHUNK * latent, chunks);
        points
            .par_chunks(CHUNK)
            .zip(values.par_chunks_mut(CHUNK))
            .zip(gradients)
            .zip(jacobians)
            .for_each_init(Work::default, |w, (((p, v), point), code)| {
                self.forward(w, p, v, true);
                self.backward(w, p, Adjoint { point, code });
            });
    }

    fn forward(&self, w: &mut Work, points: &[[f32; 3]], out: &mut [f32], with_cos: bool) {
        let net = &*self.net;
        let (rows, dim, latent) = (points.len(), net.dim, net.latent);
        let hidden = net.hidden();
        w.sines.resize_with(hidden, Vec::new);
        w.cosines.resize_with(hidden, Vec::new);
        for i in 0..hidden {
            let l = &net.layers[i];
            let n = rows * l.fan_out;
            w.pre.resize(n, 0.0);
            for row in w.pre.chunks_exact_mut(l.fan_out) {
                row.copy_from_slice(&self.biases[i]);
            }
            if let Some(off) = net.input_offset(i) {
                // The point's columns: pre += Σ_k x_k W[off + latent + k, :].
                for k in 0..dim {
                    let wrow =
                        &l.w[(off + latent + k) * l.fan_out..(off + latent + k + 1) * l.fan_out];
                    for (row, p) in w.pre.chunks_exact_mut(l.fan_out).zip(points) {
                        let x = p[k];
                        for (a, &wv) in row.iter_mut().zip(wrow) {
                            *a += x * wv;
                        }
                    }
                }
            }
            if i > 0 {
                let prev = net.layers[i - 1].fan_out;
                product(
                    (rows, l.fan_out, prev),
                    &mut w.pre,
                    true,
                    (&w.sines[i - 1], prev, 1),
                    (&l.w, l.fan_out, 1),
                    Threads::One,
                );
            }
            w.sines[i].resize(n, 0.0);
            if with_cos {
                // The backward pass reads cos a.
                w.cosines[i].resize(n, 0.0);
                crate::sine::sin_cos_slice(&w.pre, &mut w.sines[i], &mut w.cosines[i]);
            } else {
                crate::sine::sin_slice(&w.pre, &mut w.sines[i]);
            }
        }
        let last = &net.layers[hidden];
        let prev = last.fan_in;
        let b = self.biases[hidden][0];
        for (o, h) in out.iter_mut().zip(w.sines[hidden - 1].chunks_exact(prev)) {
            *o = h.iter().zip(&last.w).map(|(h, w)| h * w).sum::<f32>() + b;
        }
    }

    fn backward(&self, w: &mut Work, points: &[[f32; 3]], mut into: Adjoint<'_>) {
        let net = &*self.net;
        let (rows, dim, latent) = (points.len(), net.dim, net.latent);
        let hidden = net.hidden();
        if let Some(g) = into.point.as_deref_mut() {
            g.fill([0.0; 3]);
        }
        if let Some(j) = into.code.as_deref_mut() {
            j.fill(0.0);
        }
        // ā of the last hidden layer: w_out ⊙ cos a.
        let top = net.layers[hidden - 1].fan_out;
        let [abar, next] = &mut w.adj;
        abar.resize(rows * top, 0.0);
        let w_out = &net.layers[hidden].w;
        for (a, c) in abar
            .chunks_exact_mut(top)
            .zip(w.cosines[hidden - 1].chunks_exact(top))
        {
            for ((a, c), wv) in a.iter_mut().zip(c).zip(w_out) {
                *a = wv * c;
            }
        }
        for i in (0..hidden).rev() {
            let l = &net.layers[i];
            if let Some(off) = net.input_offset(i) {
                // x̄_k += ā · W[off + latent + k, :]
                if let Some(grads) = into.point.as_deref_mut() {
                    for k in 0..dim {
                        let wrow = &l.w
                            [(off + latent + k) * l.fan_out..(off + latent + k + 1) * l.fan_out];
                        for (g, a) in grads.iter_mut().zip(abar.chunks_exact(l.fan_out)) {
                            g[k] += a.iter().zip(wrow).map(|(a, w)| a * w).sum::<f32>();
                        }
                    }
                }
                // z̄ += ā W[off..off + latent, :]ᵀ
                if let Some(jac) = into.code.as_deref_mut() {
                    product(
                        (rows, latent, l.fan_out),
                        jac,
                        true,
                        (abar, l.fan_out, 1),
                        (&l.w[off * l.fan_out..], 1, l.fan_out),
                        Threads::One,
                    );
                }
            }
            if i == 0 {
                break;
            }
            let prev = net.layers[i - 1].fan_out;
            // h̄ of the layer below = ā W[..prev, :]ᵀ, then ā there = h̄ ⊙ cos a.
            next.resize(rows * prev, 0.0);
            product(
                (rows, prev, l.fan_out),
                next,
                false,
                (abar, l.fan_out, 1),
                (&l.w, 1, l.fan_out),
                Threads::One,
            );
            for (u, c) in next.iter_mut().zip(&w.cosines[i - 1]) {
                *u *= c;
            }
            std::mem::swap(abar, next);
        }
    }
}

impl Sdf for ShapeDecoder {
    fn dim(&self) -> u8 {
        self.net.dim as u8
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        self.values(points, out)
    }
    fn gradient_batch(&self, points: &[[f32; 3]], values: &mut [f32], gradients: &mut [[f32; 3]]) {
        self.values_and_gradients(points, values, gradients)
    }
    /// The trained bound `Π softplus(cᵢ)` is far too loose to mesh with (1e5 on the
    /// shipped tables decoder): measure instead.
    fn lipschitz(&self, _extent: f32) -> Lipschitz {
        Lipschitz::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DecoderConfig, LipschitzPenalty};
    use burn::tensor::Device;

    fn points(n: usize, seed: u64) -> Vec<[f32; 3]> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| [0; 3].map(|_| rng.random_range(-1.0f32..1.0)))
            .collect()
    }

    fn configs() -> Vec<DecoderConfig> {
        vec![
            // 2D, clipped layers.
            DecoderConfig::new(2)
                .with_hidden(64)
                .with_layers(3)
                .with_latent(8)
                .with_lipschitz(LipschitzPenalty::LogSum, 1e-4),
            // 3D DeepSDF with the latent re-injected, no clipping.
            DecoderConfig::deepsdf(3)
                .with_hidden(96)
                .with_layers(6)
                .with_latent(16)
                .with_lipschitz(LipschitzPenalty::Off, 0.0),
        ]
    }

    /// One forward and two backward passes give what the separate calls give.
    #[test]
    fn the_combined_pass_is_the_gradients_and_the_code_jacobians() {
        for (c, cfg) in configs().into_iter().enumerate() {
            let dec = cfg.init(&Device::flex(), 31 + c as u64);
            let code: Vec<f32> = (0..cfg.latent).map(|i| 0.03 * i as f32 - 0.1).collect();
            let fast = ShapeDecoder::of(&dec, &code);
            let pts = points(CHUNK + 5, 8);
            let n = pts.len();
            let (mut v, mut g, mut j) =
                (vec![0.0; n], vec![[0.0; 3]; n], vec![0.0; n * cfg.latent]);
            fast.values_gradients_and_code_jacobians(&pts, &mut v, &mut g, &mut j);
            let (mut v1, mut g1, mut j1) =
                (vec![0.0; n], vec![[0.0; 3]; n], vec![0.0; n * cfg.latent]);
            fast.values_and_gradients(&pts, &mut v1, &mut g1);
            fast.values_and_code_jacobians(&pts, &mut v1, &mut j1);
            assert_eq!((v, g, j), (v1, g1, j1), "config {c}");
        }
    }
}
