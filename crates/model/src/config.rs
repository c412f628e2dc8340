//! Decoder hyper-parameters (docs/training.md, "The model"), saved as `config.json` beside the weights.

use crate::{Decoder, ModelError};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// How the Lipschitz bounds `cᵢ` enter the loss (docs/training.md, "The model").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LipschitzPenalty {
    /// No normalisation, no penalty: a plain SIREN.
    Off,
    /// `α Πᵢ softplus(cᵢ)` (Liu et al. 2022). With ω₀ = 30 folded in, the product is
    /// about 1e5–1e10 at initialisation, so α must be tiny.
    Product,
    /// `α Σᵢ log softplus(cᵢ)`: the log of the same bound, which stays a sane share
    /// of the loss whatever the depth.
    LogSum,
}

/// The decoder's shape. `dim` is the point dimension (2 or 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecoderConfig {
    pub dim: usize,
    pub latent: usize,
    /// Width of the hidden layers.
    pub hidden: usize,
    /// Number of hidden (sine) layers; a linear output layer follows.
    pub layers: usize,
    /// First-layer frequency ω₀ (SIREN: 30).
    pub omega0: f64,
    /// Re-inject `[z, x]` as input of this hidden layer (DeepSDF: 4 of 8).
    pub latent_in: Option<usize>,
    pub lipschitz: LipschitzPenalty,
    /// Weight α of the Lipschitz penalty.
    pub lipschitz_alpha: f64,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        DecoderConfig::new(3)
    }
}

impl DecoderConfig {
    /// The default for a dimension: 2D 4 × 128, 3D 4 × 256, latent 32, ω₀ = 30,
    /// Lipschitz penalty `1e-4 Σ log softplus(cᵢ)`.
    pub fn new(dim: usize) -> DecoderConfig {
        DecoderConfig {
            dim,
            latent: 32,
            hidden: if dim == 2 { 128 } else { 256 },
            layers: 4,
            omega0: 30.0,
            latent_in: None,
            lipschitz: LipschitzPenalty::LogSum,
            lipschitz_alpha: 1e-4,
        }
    }

    /// DeepSDF's size: 8 × 512 with `[z, x]` re-injected at layer 4.
    pub fn deepsdf(dim: usize) -> DecoderConfig {
        DecoderConfig {
            hidden: 512,
            layers: 8,
            latent_in: Some(4),
            ..DecoderConfig::new(dim)
        }
    }

    pub fn with_hidden(mut self, hidden: usize) -> Self {
        self.hidden = hidden;
        self
    }
    pub fn with_layers(mut self, layers: usize) -> Self {
        self.layers = layers;
        self
    }
    pub fn with_latent(mut self, latent: usize) -> Self {
        self.latent = latent;
        self
    }
    pub fn with_lipschitz(mut self, penalty: LipschitzPenalty, alpha: f64) -> Self {
        self.lipschitz = penalty;
        self.lipschitz_alpha = alpha;
        self
    }

    /// Width of the input `[z, x]`.
    pub fn input_width(&self) -> usize {
        self.latent + self.dim
    }

    /// Checks the numbers before anything is allocated.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.dim != 2 && self.dim != 3 {
            return bad(format!("dim must be 2 or 3, not {}", self.dim));
        }
        // Before anything is allocated: `hidden: 100000` would ask for 40 GB at once.
        for (limit, name, v) in [
            (idrag_limits::DECODER_LAYERS, "layers", self.layers),
            (idrag_limits::DECODER_HIDDEN, "hidden", self.hidden),
            (idrag_limits::DECODER_LATENT, "latent", self.latent),
        ] {
            limit
                .check(name, v)
                .map_err(|e| ModelError::Config(e.to_string()))?;
        }
        // ω₀ multiplies every first-layer product in f32: SIREN uses 30, and beyond
        // 10⁴ sin(ω₀ x) aliases on any grid.
        if !(self.omega0.is_finite() && self.omega0 > 0.0 && self.omega0 <= 1e4) {
            return bad(format!(
                "omega0 = {} is outside (0, 1e4]",
                idrag_limits::show(self.omega0)
            ));
        }
        if !(self.lipschitz_alpha.is_finite()
            && self.lipschitz_alpha >= 0.0
            && self.lipschitz_alpha <= 1e3)
        {
            return bad(format!(
                "lipschitz_alpha = {} is outside [0, 1e3]",
                idrag_limits::show(self.lipschitz_alpha)
            ));
        }
        if let Some(k) = self.latent_in {
            if k == 0 || k >= self.layers {
                return bad(format!(
                    "latent_in must be a hidden layer in 1..{}, not {k}",
                    self.layers
                ));
            }
            if self.hidden <= self.input_width() {
                return bad(format!(
                    "latent_in needs hidden ({}) wider than the input [z, x] ({})",
                    self.hidden,
                    self.input_width()
                ));
            }
        }
        Ok(())
    }

    /// `(fan_in, fan_out)` of every layer, the output layer last.
    pub fn layer_sizes(&self) -> Vec<(usize, usize)> {
        let mut sizes = Vec::new();
        let mut width = self.input_width();
        for i in 0..self.layers {
            let mut out = self.hidden;
            if self.latent_in == Some(i + 1) {
                // DeepSDF: the layer before the skip leaves room for the re-injected input.
                out = self.hidden - self.input_width();
            }
            let fan_in = if self.latent_in == Some(i) {
                width + self.input_width()
            } else {
                width
            };
            sizes.push((fan_in, out));
            width = out;
        }
        sizes.push((width, 1));
        sizes
    }

    /// A decoder with SIREN's initialisation (ω₀ folded into the first layer's
    /// frequency), from a seed; panics only on an invalid config (call
    /// [`validate`](Self::validate) for user input).
    pub fn init(&self, device: &Device, seed: u64) -> Decoder {
        Decoder::new(self, device, seed)
    }

    pub fn from_json(text: &str) -> Result<DecoderConfig, serde_json::Error> {
        serde_json::from_str(text)
    }
}
