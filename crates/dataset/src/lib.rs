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
pub use shard::{Merged, Shard, merge};

/// How far from the origin a sample may lie, in each coordinate: shapes are
/// normalised into `[-1, 1]^dim` and samples drawn there or near the surface (within
/// a few noise deviations, 0.07), so a sample beyond 2 is no sample of such a shape
/// (a file whose coordinates were scaled, say).
pub const SAMPLE_BOX: f32 = 2.0;

/// Refuses an array of DeepSDF samples (`pos` or `neg`, rows `(x, sdf)`) that no
/// sampler made: empty (a shape needs samples on both sides of its surface), a value
/// not finite, a point outside [`SAMPLE_BOX`], a distance longer than the box's
/// diagonal, or a sample on the wrong side for its array (`pos` outside, sdf ≥ 0).
/// The error names the row.
pub fn check_samples(name: &str, a: &Array) -> Result<(), String> {
    let side = if name == "neg" { -1.0f32 } else { 1.0 };
    let where_ = if side > 0.0 { "outside" } else { "inside" };
    if a.data.is_empty() {
        return Err(format!(
            "`{name}` holds no sample {where_} the surface; a shape needs both (an open surface has no inside)"
        ));
    }
    let width = a.shape.get(1).copied().unwrap_or(1);
    let longest = 2.0 * SAMPLE_BOX * (width.saturating_sub(1) as f32).sqrt();
    for (r, row) in a.rows().enumerate() {
        let (x, sdf) = row.split_at(width - 1);
        if !row.iter().all(|v| v.is_finite()) || sdf[0] * side < 0.0 {
            return Err(format!(
                "row {r} of `{name}` is not a finite sample {where_} the surface"
            ));
        }
        if x.iter().any(|v| v.abs() > SAMPLE_BOX) || sdf[0].abs() > longest {
            return Err(format!(
                "row {r} of `{name}` lies at {x:?} with distance {}, outside the box [-{SAMPLE_BOX}, {SAMPLE_BOX}] that samples of a normalised shape lie in",
                sdf[0]
            ));
        }
    }
    Ok(())
}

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
