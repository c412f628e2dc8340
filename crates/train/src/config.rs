//! Training settings (docs/training.md, "Training config"), saved in `RUN/config.json` with the decoder's.

use idrag_model::DecoderConfig;
use serde::{Deserialize, Serialize};

/// What computes the loss and its gradients each step; both feed the same burn
/// optimisers, so checkpoints and `--resume` are the same for both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// The hand-written fused step ([`crate::FusedStep`]): the same loss and
    /// gradients, 2-4× faster than burn's autodiff here (see `idrag bench train`).
    Fused,
    /// burn's autodiff through the decoder module (the reference).
    Burn,
}

impl Engine {
    /// Runs whose `config.json` predates the field were trained by burn's autodiff.
    fn saved_default() -> Engine {
        Engine::Burn
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub decoder: DecoderConfig,
    pub seed: u64,
    /// Total epochs (one epoch visits every shape once).
    pub epochs: usize,
    pub shapes_per_batch: usize,
    /// Samples per shape per batch, half from `pos` and half from `neg` (DeepSDF).
    pub samples_per_shape: usize,
    pub lr_weights: f64,
    pub lr_latents: f64,
    /// Both learning rates halve every this many epochs (DeepSDF: 500).
    pub lr_half_every: usize,
    /// Clamp of the L1 loss, δ.
    pub clamp: f64,
    /// Weight λ of `λ mean ‖z‖²`.
    pub code_reg: f64,
    /// Standard deviation of the initial codes.
    pub latent_sigma: f64,
    /// A checkpoint every this many epochs (and at the end).
    pub checkpoint_every: usize,
    /// Fused by default for new runs (see [`Engine`]).
    #[serde(default = "Engine::saved_default")]
    pub engine: Engine,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig::new(3)
    }
}

impl TrainConfig {
    pub fn new(dim: usize) -> TrainConfig {
        TrainConfig {
            decoder: DecoderConfig::new(dim),
            seed: 0,
            epochs: 500,
            shapes_per_batch: 4,
            samples_per_shape: 4096,
            lr_weights: 5e-4,
            lr_latents: 1e-3,
            lr_half_every: 500,
            clamp: 0.1,
            code_reg: 1e-4,
            latent_sigma: 0.01,
            checkpoint_every: 25,
            engine: Engine::Fused,
        }
    }

    /// Learning rates `(weights, latents)` for an epoch: halved every `lr_half_every`.
    pub fn learning_rates(&self, epoch: usize) -> (f64, f64) {
        let f = 0.5f64.powi((epoch / self.lr_half_every.max(1)) as i32);
        (self.lr_weights * f, self.lr_latents * f)
    }

    /// Reads a config file for a `dim`-dimensional dataset: every field is optional,
    /// and the missing ones (the decoder's dimension among them) are
    /// [`TrainConfig::new(dim)`](TrainConfig::new)'s.
    pub fn from_json(text: &str, dim: usize) -> Result<TrainConfig, serde_json::Error> {
        let given: serde_json::Value = serde_json::from_str(text)?;
        let mut merged = serde_json::to_value(TrainConfig::new(dim)).expect("config serialises");
        if let (Some(base), Some(given)) = (merged.as_object_mut(), given.as_object()) {
            for (k, v) in given {
                match (base.get_mut(k), v) {
                    (Some(serde_json::Value::Object(b)), serde_json::Value::Object(g))
                        if k == "decoder" =>
                    {
                        b.extend(g.clone());
                    }
                    _ => {
                        base.insert(k.clone(), v.clone());
                    }
                }
            }
        } else {
            return serde_json::from_value(given);
        }
        serde_json::from_value(merged)
    }

    pub fn validate(&self) -> Result<(), crate::TrainError> {
        self.decoder.validate()?;
        for (limit, name, v) in [
            (
                idrag_limits::SHAPES_PER_BATCH,
                "shapes_per_batch",
                self.shapes_per_batch,
            ),
            (
                idrag_limits::SAMPLES_PER_SHAPE,
                "samples_per_shape",
                self.samples_per_shape,
            ),
        ] {
            limit
                .check(name, v)
                .map_err(|e| crate::TrainError::Config(e.to_string()))?;
        }
        // (name, value, lowest allowed, whether the lowest is excluded, highest)
        for (name, v, lo, open, hi) in [
            ("lr_weights", self.lr_weights, 0.0, true, 1e12),
            ("lr_latents", self.lr_latents, 0.0, true, 1e12),
            ("clamp", self.clamp, 0.0, true, 10.0),
            ("code_reg", self.code_reg, 0.0, false, 1e3),
            ("latent_sigma", self.latent_sigma, 0.0, false, 10.0),
        ] {
            let low_ok = if open { v > lo } else { v >= lo };
            if !(v.is_finite() && low_ok && v <= hi) {
                let low = if open { "(" } else { "[" };
                return Err(crate::TrainError::Config(format!(
                    "{name} = {} is outside {low}{lo}, {}]",
                    idrag_limits::show(v),
                    idrag_limits::show(hi)
                )));
            }
        }
        for (name, v) in [
            ("epochs", self.epochs),
            ("checkpoint_every", self.checkpoint_every),
            ("lr_half_every", self.lr_half_every),
        ] {
            idrag_limits::EPOCHS
                .check(name, v)
                .map_err(|e| crate::TrainError::Config(e.to_string()))?;
        }
        Ok(())
    }

    /// The settings in which `self` differs from `other`, besides `epochs` (the one a
    /// resumed run may change), as `name: ours → theirs`.
    pub fn differences(&self, other: &TrainConfig) -> Vec<String> {
        let flat = |c: &TrainConfig| {
            let mut out = std::collections::BTreeMap::new();
            flatten(
                "",
                &serde_json::to_value(c).expect("config serialises"),
                &mut out,
            );
            out.remove("epochs");
            out
        };
        let (a, b) = (flat(self), flat(other));
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, v)| {
                let theirs = b
                    .get(k)
                    .map(|v| v.to_string())
                    .unwrap_or_else(|| "—".into());
                format!("{k}: {v} → {theirs}")
            })
            .collect()
    }
}

/// `{"a": {"b": 1}}` as `a.b = 1`.
fn flatten(
    prefix: &str,
    v: &serde_json::Value,
    out: &mut std::collections::BTreeMap<String, serde_json::Value>,
) {
    match v.as_object() {
        Some(map) => {
            for (k, v) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        None => {
            out.insert(prefix.to_string(), v.clone());
        }
    }
}
