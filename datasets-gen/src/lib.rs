//! Signed-distance training data in DeepSDF's format, from procedural models,
//! meshes and fonts.
//!
//! Sampling follows DeepSDF (docs/training.md, "Datasets"): of `N` samples per shape, `47/50` lie near
//! the surface (surface points drawn uniformly by area, each perturbed twice with
//! Gaussian noise of variance 0.005 and 0.0005) and the rest are uniform in
//! `[-1, 1]^D`. The files are written in the dataset format of `idrag-dataset`
//! (one `.npz` per shape and a `manifest.json`), which training reads.
//!
//! The distances are true Euclidean distances to the zero set. A procedural
//! model's field is only a bound away from its primitives (CSG, blends, warps),
//! so a [`ProceduralSource`] re-distances: it meshes the zero set finely,
//! projects the mesh onto it and measures distances to that mesh, with the
//! sign of the field. Fonts give exact distances to their outlines.
//!
//! ```
//! use idrag_datasets_gen::{sample, ProceduralSource, SampleConfig};
//! let model = idrag_shape::families::builtin("circle").unwrap();
//! let source = ProceduralSource::new(&model, &model.defaults(), 256).unwrap();
//! let s = sample(&source, &SampleConfig { samples: 1000, seed: 1, ..Default::default() });
//! assert_eq!(s.pos.shape[1], 3); // (x, y, sdf)
//! assert_eq!(s.pos.shape[0] + s.neg.shape[0], 1000);
//! ```

mod font;
mod generate;
mod procedural;
mod sampling;

pub use font::{Outline, Segment, font_files, load_glyph};
pub use generate::{GenerateOptions, Progress, generate_family, generate_fonts, generate_meshes};
pub use idrag_dataset::{
    Array, DatasetError, Manifest, ShapeEntry, Shard, merge, read_npz, write_npz,
};
pub use procedural::ProceduralSource;
pub use sampling::{DistanceSource, MeshSource, SampleConfig, Samples, sample};

use std::path::{Path, PathBuf};

/// Marching-cubes resolution used to re-distance procedural 3D shapes (2D: 4× this).
/// At 320 the distances of the built-in families stay within a fifth of the
/// `1e-3 + 2 %` tolerance of an independent computation (test in `procedural`).
pub const DEFAULT_RESOLUTION: usize = 320;

/// What can go wrong while making a dataset.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("font `{path}`: {message}")]
    Font { path: PathBuf, message: String },
    #[error(transparent)]
    Shape(#[from] idrag_shape::ShapeError),
    #[error(transparent)]
    Mesh(#[from] idrag_mesh::MeshError),
    /// A size beyond its limit, naming the input (`samples`): a front end shows it
    /// as its option.
    #[error(transparent)]
    Limit(#[from] idrag_limits::LimitError),
    #[error("{0}")]
    Invalid(String),
}

impl GenerateError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> GenerateError {
        DatasetError::io(path, source).into()
    }
    pub(crate) fn manifest(path: &Path, message: String) -> GenerateError {
        DatasetError::Manifest {
            path: path.into(),
            message,
        }
        .into()
    }
}

/// The procedural model of a dataset's family: the dataset's own model file, or a
/// built-in.
pub fn family_model(
    manifest: &Manifest,
    family: &str,
) -> Result<idrag_shape::Model, idrag_shape::ShapeError> {
    if let Some(m) = &manifest.model
        && m.get("name").and_then(|n| n.as_str()) == Some(family)
    {
        return idrag_shape::Model::from_json(&m.to_string());
    }
    idrag_shape::families::builtin(family)
}
