//! Training SIREN auto-decoders (docs/training.md, "The model"): the loop, its schedule, logs and
//! checkpoints; fitting a latent for an unseen shape; decoding fields in batches.
//!
//! Training reads top to bottom in [`train`]: load the dataset, build (or resume)
//! the decoder and the latent table, then for each epoch shuffle the shapes, and for
//! each batch of shapes draw samples, compute the clamped L1 loss plus the latent and
//! Lipschitz terms, and step two Adam optimisers (weights, latents).
//!
//! The gradients come from one of two [`Engine`]s: [`FusedStep`], a hand-written
//! step on plain buffers (the default; module `fused` explains its math), or burn's
//! autodiff through the [`Decoder`](idrag_model::Decoder) module ([`burn_gradients`]),
//! the reference the fused step is tested against. Both feed the same optimisers.
//! Given several devices, the burn engine splits each batch's shapes across them
//! ([`batch_gradients`]; module `parallel` gives the algebra of the split).
//!
//! ```no_run
//! use idrag_train::{TrainConfig, TrainRun, train};
//! let config = TrainConfig { epochs: 10, ..TrainConfig::new(2) };
//! let run = TrainRun {
//!     data: "data/glyphs".as_ref(),
//!     run: "runs/glyphs".as_ref(),
//!     config: &config,
//!     resume: false,
//!     devices: &[burn::tensor::Device::flex().autodiff()],
//!     stop: None,
//! };
//! let summary = train(&run, &mut |_| {}).unwrap();
//! println!("final loss {}", summary.last.loss);
//! ```

mod config;
mod dataset;
mod decode;
mod export;
mod fused;
mod log;
mod loss;
mod parallel;
mod reconstruct;
mod run_dir;
mod trainer;

pub use config::{Engine, TrainConfig};
pub use dataset::{Dataset, ShapeSamples, read_samples};
pub use decode::decode_grid;
pub use export::{ExportFormat, ExportedDecoder};
pub use fused::{FusedStep, Parameters};
pub use log::{EpochRecord, read_log};
pub use loss::{Batch, BatchGradients, LossTerms, LossWeights, clamped_l1};
pub use parallel::{batch_gradients, burn_gradients};
pub use reconstruct::{ReconstructConfig, ReconstructSolver, Reconstruction, reconstruct};
pub use trainer::{TrainEvent, TrainRun, TrainSummary, adam, load_for_inference, train};

use std::path::PathBuf;

/// Errors of training and reconstruction.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Model(#[from] idrag_model::ModelError),
    #[error(transparent)]
    Dataset(#[from] idrag_dataset::DatasetError),
    #[error("`{path}`: {message}")]
    Input { path: PathBuf, message: String },
    #[error("{0}")]
    Config(String),
    #[error(
        "the loss became {value} at epoch {epoch}; stopped. {}; lower the learning rates or check the data",
        match kept {
            Some(k) => format!("The last good checkpoint (epoch {k}) is kept"),
            None => "No checkpoint was written yet, so there is nothing to resume: start again".into(),
        }
    )]
    NonFinite {
        epoch: usize,
        value: f64,
        /// The epoch of the newest checkpoint on disk, if any.
        kept: Option<usize>,
    },
    #[error(
        "training diverged at epoch {epoch}: {detail}; stopped before writing that checkpoint. {}; lower the learning rates",
        match kept {
            Some(k) => format!("The last good checkpoint (epoch {k}) is kept"),
            None => "No good checkpoint was written yet: start again".into(),
        }
    )]
    Diverged {
        epoch: usize,
        detail: String,
        kept: Option<usize>,
    },
    #[error("`{path}`: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io {
        path: path.into(),
        source: e,
    }
}
