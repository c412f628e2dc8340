//! The dataset format: what `idrag gen` writes and training reads (docs/training.md, "Datasets").
//!
//! A dataset is a directory. Each shape is one `.npz` (DeepSDF's format) with
//! arrays `pos` (sdf ≥ 0) and `neg` (sdf < 0), rows `(x, y, z, sdf)` float32 (2D:
//! `(x, y, sdf)`), and a `manifest.json` ([`Manifest`]) lists the shapes with their
//! parameters, normalisation and checksums. A dataset made as a job array is made
//! in parts ([`Shard`]) that [`merge`] joins.
//!
//! This crate holds only the format, so that a reader (the trainer) does not depend
//! on the generators, meshes and fonts of `idrag-datasets-gen`.

mod manifest;
mod npz;
mod shard;

pub use manifest::{FORMAT, Manifest, Normalisation, ShapeEntry};
pub use npz::{Array, read_npz, read_npz_bytes, write_npz};
pub use shard::{Shard, merge};

use std::path::{Path, PathBuf};

/// What can go wrong while reading or writing a dataset's files.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("`{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("`{path}` is not a valid .npz sample file: {message}")]
    Npz { path: PathBuf, message: String },
    #[error("`{path}`: {message}")]
    Manifest { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(String),
}

impl DatasetError {
    pub fn io(path: &Path, source: std::io::Error) -> DatasetError {
        DatasetError::Io {
            path: path.into(),
            source,
        }
    }
}
