//! A SIREN decoder's effective layers as the hand-written kernels read them: the
//! value and gradient path of [`crate::ShapeDecoder`] (meshing, rendering, picking)
//! and the jets and their reverse pass of `idrag-field`'s kernel (edits) share this
//! one representation and its re-injection rule.
//!
//! Layer `i` computes `a = u W + b` for rows `u` (points as rows), `W` stored
//! `[fan_in, fan_out]` row-major and also as `Wᵀ` (`[fan_out, fan_in]`) for
//! backward products, followed by `sin` on hidden layers (ω₀ is folded into the
//! first layer's weights, the Lipschitz clipping applied: [`crate::PlainMlp`]).
//! The input `[z, x]` (latent code, point) enters the first layer and, in
//! DeepSDF's architecture, again at layer `latent_in` after the previous layer's
//! outputs ([`SineNet::input_offset`]).

use crate::PlainMlp;
use crate::dense::Element;

/// One layer's effective numbers in precision `F`.
#[derive(Clone, Debug)]
pub struct NetLayer<F> {
    pub fan_in: usize,
    pub fan_out: usize,
    /// `[fan_in, fan_out]` row-major, so that `a = u W`.
    pub w: Vec<F>,
    /// `Wᵀ`, `[fan_out, fan_in]` row-major, for the backward product `ū = ā Wᵀ`
    /// (contiguous rows pack faster than strided ones).
    pub wt: Vec<F>,
    pub b: Vec<F>,
    /// `sin` follows (hidden layers); the output layer is linear.
    pub sine: bool,
}

/// A decoder's effective layers (the output layer last) and its input sizes.
#[derive(Clone, Debug)]
pub struct SineNet<F> {
    pub layers: Vec<NetLayer<F>>,
    /// The point's dimension `D`.
    pub dim: usize,
    /// The latent code's size.
    pub latent: usize,
    /// The layer where `[z, x]` enters again (DeepSDF), if any.
    pub latent_in: Option<usize>,
}

impl<F: Element> SineNet<F> {
    /// The plain (`f64`) effective weights, converted to `F`.
    pub fn from_plain(mlp: &PlainMlp) -> SineNet<F> {
        let layers = mlp
            .layers
            .iter()
            .map(|l| NetLayer {
                fan_in: l.fan_in,
                fan_out: l.fan_out,
                w: l.transposed().into_iter().map(F::of).collect(),
                wt: l.w.iter().map(|&v| F::of(v)).collect(),
                b: l.b.iter().map(|&v| F::of(v)).collect(),
                sine: l.sine,
            })
            .collect();
        SineNet {
            layers,
            dim: mlp.dim,
            latent: mlp.latent,
            latent_in: mlp.latent_in,
        }
    }

    /// The number of hidden (sine) layers.
    pub fn hidden(&self) -> usize {
        self.layers.len() - 1
    }

    /// The row of layer `i`'s `W` where `[z, x]` starts: `Some(0)` for the first
    /// layer, `Some(fan_out of layer i − 1)` at the re-injection layer, else `None`.
    pub fn input_offset(&self, i: usize) -> Option<usize> {
        if i == 0 {
            Some(0)
        } else if self.latent_in == Some(i) {
            Some(self.layers[i - 1].fan_out)
        } else {
            None
        }
    }

    /// The rows of layer `i`'s `W` that multiply the previous layer's outputs
    /// (all of them but the re-injected `[z, x]`; none on the first layer).
    pub fn hidden_rows(&self, i: usize) -> usize {
        match self.input_offset(i) {
            Some(offset) => offset,
            None => self.layers[i].fan_in,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DecoderConfig;

    #[test]
    fn the_input_enters_the_first_and_the_reinjection_layer() {
        let mut cfg = DecoderConfig::new(3).with_hidden(64).with_layers(4);
        cfg.latent_in = Some(2);
        cfg.validate().unwrap();
        let dec = cfg.init(&burn::tensor::Device::flex(), 1);
        let net = SineNet::<f32>::from_plain(&dec.to_plain());
        let zx = net.latent + net.dim;
        assert_eq!(net.input_offset(0), Some(0));
        assert_eq!(net.hidden_rows(0), 0);
        assert_eq!(net.input_offset(1), None);
        assert_eq!(net.hidden_rows(1), net.layers[1].fan_in);
        // DeepSDF: the layer before leaves room for the re-injected input.
        assert_eq!(net.input_offset(2), Some(64 - zx));
        assert_eq!(net.layers[2].fan_in, 64);
        assert_eq!(net.hidden_rows(2), 64 - zx);
        // W and Wᵀ hold the same numbers.
        let l = &net.layers[2];
        assert_eq!(l.w[3 * l.fan_out + 5], l.wt[5 * l.fan_in + 3]);
        assert!(!net.layers[net.hidden()].sine);
    }
}
