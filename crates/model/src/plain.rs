//! The decoder's numbers outside burn: effective weights as plain `f64` rows, for
//! code that evaluates a few points many times (the editor's jets, docs/method.md) and for
//! networks read from other tools (the reference problems of docs/method.md).

use crate::{Decoder, ModelError};

/// One layer `a = W u + b`, `W` stored row-major `[fan_out, fan_in]`, followed by
/// `sin` (hidden layers, ω₀ already folded in) or nothing (the output).
#[derive(Clone, Debug, PartialEq)]
pub struct PlainLayer {
    pub fan_in: usize,
    pub fan_out: usize,
    pub w: Vec<f64>,
    pub b: Vec<f64>,
    pub sine: bool,
}

impl PlainLayer {
    /// `Wᵀ`, `[fan_in, fan_out]` row-major: the layout of products that take points
    /// as rows.
    pub fn transposed(&self) -> Vec<f64> {
        let mut t = vec![0.0; self.fan_in * self.fan_out];
        for j in 0..self.fan_out {
            for k in 0..self.fan_in {
                t[k * self.fan_out + j] = self.w[j * self.fan_in + k];
            }
        }
        t
    }
}

/// A SIREN as plain numbers: `h₀ = u = [z, x]`, `hᵢ = sin(Wᵢ hᵢ₋₁ + bᵢ)`, `f = W_L h + b_L`.
#[derive(Clone, Debug, PartialEq)]
pub struct PlainMlp {
    pub layers: Vec<PlainLayer>,
    /// Layer whose input is `[h, u]` (DeepSDF's skip), if any.
    pub latent_in: Option<usize>,
    pub latent: usize,
    pub dim: usize,
}

impl PlainMlp {
    /// From weights shaped `(out, in)` as in the reference npz files (docs/method.md, "Reference problems"):
    /// the first layer is `sin(ω₀ (W₀ u + b₀))`, the last is linear.
    pub fn from_reference(
        weights: &[(Vec<usize>, Vec<f32>)],
        biases: &[Vec<f32>],
        omega0: f64,
        latent: usize,
    ) -> Result<PlainMlp, ModelError> {
        if weights.len() != biases.len() || weights.len() < 2 {
            return Err(ModelError::Config(format!(
                "need at least 2 layers with one bias each, got {} weights and {} biases",
                weights.len(),
                biases.len()
            )));
        }
        let last = weights.len() - 1;
        let mut layers = Vec::new();
        let mut width = None;
        for (i, ((shape, w), b)) in weights.iter().zip(biases).enumerate() {
            let [out, inp] = shape[..] else {
                return Err(ModelError::Config(format!(
                    "W{i} must be 2-D, got shape {shape:?}"
                )));
            };
            if b.len() != out || w.len() != out * inp || width.is_some_and(|wd| wd != inp) {
                return Err(ModelError::Config(format!(
                    "layer {i}: W{i} {shape:?} and b{i} ({}) do not chain",
                    b.len()
                )));
            }
            width = Some(out);
            let s = if i == 0 { omega0 } else { 1.0 };
            layers.push(PlainLayer {
                fan_in: inp,
                fan_out: out,
                w: w.iter().map(|&v| v as f64 * s).collect(),
                b: b.iter().map(|&v| v as f64 * s).collect(),
                sine: i < last,
            });
        }
        if layers[last].fan_out != 1 {
            return Err(ModelError::Config(
                "the last layer must have one output".into(),
            ));
        }
        let dim = layers[0]
            .fan_in
            .checked_sub(latent)
            .filter(|d| (1..=3).contains(d))
            .ok_or_else(|| {
                ModelError::Config(format!(
                    "first layer takes {} inputs, not latent {latent} + 2 or 3",
                    layers[0].fan_in
                ))
            })?;
        Ok(PlainMlp {
            layers,
            latent_in: None,
            latent,
            dim,
        })
    }

    /// `f(u)` for one input row `u = [z, x]`.
    pub fn eval(&self, u: &[f64]) -> f64 {
        let mut h = u.to_vec();
        for (i, l) in self.layers.iter().enumerate() {
            if self.latent_in == Some(i) {
                h.extend_from_slice(u);
            }
            let mut a = l.b.clone();
            for (j, aj) in a.iter_mut().enumerate() {
                let row = &l.w[j * l.fan_in..(j + 1) * l.fan_in];
                *aj += row.iter().zip(&h).map(|(w, x)| w * x).sum::<f64>();
                if l.sine {
                    *aj = aj.sin();
                }
            }
            h = a;
        }
        h[0]
    }
}

impl Decoder {
    /// The effective weights (Lipschitz clipping applied, ω₀ folded into layer 1).
    pub fn to_plain(&self) -> PlainMlp {
        let last = self.layers.len() - 1;
        let layers = self
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let w = l.effective_weight(self.config.lipschitz);
                let [fan_in, fan_out] = w.dims();
                let wv: Vec<f32> = crate::values(w);
                let bv: Vec<f32> = crate::values(l.bias.val());
                let s = if i == 0 { self.config.omega0 } else { 1.0 };
                // burn stores [in, out]; transpose to rows of W.
                let mut rows = vec![0.0; fan_in * fan_out];
                for k in 0..fan_in {
                    for j in 0..fan_out {
                        rows[j * fan_in + k] = wv[k * fan_out + j] as f64 * s;
                    }
                }
                PlainLayer {
                    fan_in,
                    fan_out,
                    w: rows,
                    b: bv.iter().map(|&v| v as f64 * s).collect(),
                    sine: i < last,
                }
            })
            .collect();
        PlainMlp {
            layers,
            latent_in: self.config.latent_in,
            latent: self.config.latent,
            dim: self.config.dim,
        }
    }
}
