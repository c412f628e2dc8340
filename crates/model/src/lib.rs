//! The SIREN DeepSDF auto-decoder (docs/training.md, "The model") as a burn [`Module`](burn::module::Module)
//! with a [`DecoderConfig`] that owns `init`, its Lipschitz-bounded layers, the latent
//! table, and the checkpoint files they are saved in.
//!
//! A decoder maps `[z, x]` (a latent code and a point) to a signed distance:
//! `h₁ = sin(ω₀ (W₁ u + b₁))`, `hᵢ = sin(Wᵢ hᵢ₋₁ + bᵢ)`, `f = W_L h + b_L`, with the
//! weights of each layer row-normalised to a trainable bound (Liu et al. 2022).
//!
//! ```
//! use burn::tensor::{Device, Tensor};
//! use idrag_model::DecoderConfig;
//! let device = Device::flex();
//! let decoder = DecoderConfig::new(2).with_hidden(32).with_layers(2).init(&device, 7);
//! let codes = Tensor::<2>::zeros([5, 32], &device);
//! let points = Tensor::<2>::zeros([5, 2], &device);
//! let sdf = decoder.forward(codes, points);
//! assert_eq!(sdf.dims(), [5, 1]);
//! ```

mod batch;
mod checkpoint;
mod config;
pub mod conformance;
mod decoder;
pub mod dense;
pub mod net;
mod plain;
pub mod sine;

pub use batch::{DecoderNet, ShapeDecoder};
pub use checkpoint::{Checkpoint, CheckpointState, LATEST, config_checksum, read_latent};
pub use config::{DecoderConfig, LipschitzPenalty};
pub use decoder::{Decoder, Latents, SineLayer, gaussian};
pub use net::{NetLayer, SineNet};
pub use plain::{PlainLayer, PlainMlp};

use std::path::PathBuf;

/// Errors of building, loading and saving models.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid decoder config: {0}")]
    Config(String),
    #[error("`{path}`: {message}")]
    File { path: PathBuf, message: String },
    #[error("`{path}`: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl ModelError {
    pub(crate) fn file(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> ModelError {
        ModelError::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

/// A tensor's values as `f32`, in row-major order.
pub fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Module;
    use burn::tensor::{Device, Tensor, TensorData};

    fn small() -> DecoderConfig {
        DecoderConfig::new(3)
            .with_hidden(16)
            .with_layers(3)
            .with_latent(4)
    }

    #[test]
    fn lipschitz_bound_starts_at_the_row_sums_and_clips() {
        let device = Device::flex();
        let dec = small().init(&device, 1);
        // At init no row is clipped: the bound equals ω₀ Π max row sums of W.
        let plain = small()
            .with_lipschitz(LipschitzPenalty::Off, 0.0)
            .init(&device, 1)
            .lipschitz_bound();
        assert!((dec.lipschitz_bound() / plain - 1.0).abs() < 1e-5);
        // Lowering c clips the rows to softplus(c).
        let mut dec = dec;
        dec.layers[1].bound = burn::module::Param::from_tensor(Tensor::from_data(
            TensorData::new(vec![0.0f32], [1]),
            &device,
        ));
        let w = dec.layers[1].effective_weight(LipschitzPenalty::LogSum);
        let max_row: f32 = w.abs().sum_dim(0).max().into_scalar();
        assert!((max_row - std::f32::consts::LN_2).abs() < 1e-5, "{max_row}");
    }

    #[test]
    fn configs_are_validated() {
        assert!(DecoderConfig::new(3).with_layers(0).validate().is_err());
        assert!(DecoderConfig::new(4).validate().is_err());
        assert!(
            DecoderConfig {
                latent_in: Some(9),
                ..DecoderConfig::deepsdf(3)
            }
            .validate()
            .is_err()
        );
        assert!(DecoderConfig::deepsdf(3).validate().is_ok());
        let sizes = DecoderConfig::deepsdf(3).layer_sizes();
        assert_eq!(sizes[3], (512, 512 - 35));
        assert_eq!(sizes[4], (512, 512));
        assert!(DecoderConfig::from_json(r#"{"dim": 2, "layerz": 3}"#).is_err());
    }

    #[test]
    fn checkpoints_round_trip_and_reject_damage() {
        let device = Device::flex();
        let run = std::env::temp_dir().join(format!("idrag-model-ckpt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        std::fs::create_dir_all(&run).unwrap();
        let cfg = small();
        std::fs::write(
            run.join("config.json"),
            serde_json::json!({"decoder": cfg}).to_string(),
        )
        .unwrap();
        let dec = cfg.init(&device, 5);
        let lat = Latents::new(3, 4, 0.01, &device, 2);
        let state = CheckpointState {
            epoch: 7,
            names: vec!["a".into(), "b".into(), "c".into()],
            extra: serde_json::Value::Null,
            ..Default::default()
        };
        Checkpoint::save(&run, &dec, &lat, &state, &mut |_| Ok(())).unwrap();
        let ck = Checkpoint::load(&run, &device).unwrap();
        assert_eq!(
            (ck.state.epoch, &ck.state.names),
            (state.epoch, &state.names)
        );
        // Every file is checksummed in state.json.
        let files: Vec<&str> = ck.state.files.keys().map(String::as_str).collect();
        assert_eq!(files, ["decoder.bpk", "latents.bpk", "latents.json"]);
        assert_eq!(ck.decoder.to_plain(), dec.to_plain());
        assert_eq!(ck.latents.rows(), lat.rows());
        assert!(ck.code(3).is_err());
        // A second save replaces the first only once complete.
        let state2 = CheckpointState {
            epoch: 8,
            ..state.clone()
        };
        let dir = Checkpoint::save(&run, &dec, &lat, &state2, &mut |_| Ok(())).unwrap();
        assert!(!run.join("epoch-000007").exists());
        // Truncate the weights: a clear error, not a panic.
        let bytes = std::fs::read(dir.join("decoder.bpk")).unwrap();
        std::fs::write(dir.join("decoder.bpk"), &bytes[..bytes.len() / 2]).unwrap();
        let err = Checkpoint::load(&run, &device).unwrap_err().to_string();
        assert!(
            err.contains("decoder.bpk") && err.contains("corrupt"),
            "{err}"
        );
        assert!(Checkpoint::load(&run.join("nope"), &device).is_err());
        let _ = std::fs::remove_dir_all(&run);
    }

    #[test]
    fn param_ids_survive_a_reload() {
        // The optimiser state is keyed by parameter id: a resumed run relies on this.
        let device = Device::flex();
        let path = std::env::temp_dir().join(format!("idrag-ids-{}.bpk", std::process::id()));
        let dec = small().init(&device, 5);
        dec.clone().save_file(&path).unwrap();
        let fresh = small().init(&device, 6).try_load_file(&path).unwrap();
        assert_eq!(fresh.layers[1].weight.id, dec.layers[1].weight.id);
        let _ = std::fs::remove_file(&path);
    }
}
