//! The application layer of implicit-drag: what every front end (the `idrag`
//! command line, the studio) does with the libraries, so that a front end only
//! parses its input, calls this crate and shows the result.
//!
//! - [`source`]: opening a model from a [`ModelSource`] (built-in or JSON procedural
//!   model, mesh, checkpoint with a shape or latent file);
//! - [`bundle`]: running an edit and writing its bundle (report, [`ResultFile`],
//!   images, mesh), and the captioned comparison of the baseline and the full method;
//! - [`probe`], [`view`], [`metrics`]: derivatives at points, pictures, mesh and
//!   contour comparisons;
//! - [`examples`]: the paper's figures as edit files; [`demo`]: the README's main job;
//! - [`data`], [`eval`], [`reconstruct`], [`export`]: datasets and training configs,
//!   decoded shapes scored against their dataset's ground truth, latent fitting,
//!   weights for other tools;
//! - [`whole`]: solving an edit, with a decoder's surface checked for parts torn loose;
//! - [`shipped`]: the checkpoints embedded in the binary, found from any directory.

pub mod bundle;
pub mod data;
pub mod demo;
pub mod device;
mod error;
pub mod eval;
pub mod examples;
pub mod export;
pub mod live;
pub mod metrics;
pub mod probe;
pub mod reconstruct;
pub mod result_file;
pub mod shipped;
pub mod source;
pub mod view;
pub mod whole;

pub use bundle::{BundleOptions, Comparison};
pub use error::{AppError, Context, ErrorKind, Result, option_limit};
pub use result_file::ResultFile;
pub use source::{
    Editable, MeshModel, ModelSource, Neural, Opened, open, open_editable, shell_word,
};
