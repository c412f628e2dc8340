//! `manifest.json`: what a dataset directory holds.

use crate::DatasetError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One shape of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeEntry {
    /// Unique within the dataset; the sample file is `<name>.npz`.
    pub name: String,
    /// `table`, `vase`, `glyph`, `font`, `mesh`, or a model file's name.
    pub family: String,
    /// Parameter values (procedural shapes).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub params: BTreeMap<String, f64>,
    /// The source file (fonts and meshes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// The glyph's character (fonts; manifests written before the field meant `a`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub character: Option<char>,
    /// Sample file: a plain name, in the manifest's directory.
    pub file: String,
    /// CRC-32 of the sample file, checked when it is read (manifests written before
    /// the field have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crc32: Option<u32>,
    pub pos: usize,
    pub neg: usize,
    pub surface_points: usize,
    pub uniform: usize,
    /// Map from the source's coordinates into the dataset's: `(x − centre) · scale`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalisation: Option<Normalisation>,
}

impl ShapeEntry {
    /// An entry with no samples yet (the generator fills in the file and the counts).
    pub fn new(name: &str, family: &str) -> ShapeEntry {
        ShapeEntry {
            name: name.into(),
            family: family.into(),
            params: BTreeMap::new(),
            source: None,
            character: None,
            file: String::new(),
            crc32: None,
            pos: 0,
            neg: 0,
            surface_points: 0,
            uniform: 0,
            normalisation: None,
        }
    }
}

/// Centre and scale of a normalisation (meshes: 3 entries; fonts: 2, in font units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    pub centre: Vec<f64>,
    pub scale: f64,
}

/// The dataset: its dimension, how it was sampled, and its shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    /// 2 or 3.
    pub dim: u8,
    pub samples_per_shape: usize,
    pub seed: u64,
    /// The generator's command that made the dataset (without `--out` and
    /// `--shard`): with [`added_by`](Manifest::added_by), the recipe that makes it
    /// again.
    #[serde(default)]
    pub command: String,
    /// Later commands that added shapes, in order (a resume with a larger count, or
    /// another family's shapes added with `--add`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub added_by: Vec<String>,
    /// What the run draws its shapes from: a family (`table`), a model file's model,
    /// `font` or `mesh`; a rerun into the directory must draw from the same
    /// (manifests written before the field have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// The model file the shapes were drawn from, when it is not a built-in model
    /// (`gen model --model FILE.json`): what `eval` needs for the true shapes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<serde_json::Value>,
    /// For a part made with `--shard I/N`: which part (a whole dataset has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<crate::Shard>,
    /// For a part: how many shapes the whole run has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total: Option<usize>,
    pub shapes: Vec<ShapeEntry>,
}

pub const FORMAT: &str = "implicit-drag/deepsdf-npz/1";

impl Manifest {
    pub fn new(dim: u8, samples_per_shape: usize, seed: u64, command: &str) -> Manifest {
        Manifest {
            format: FORMAT.into(),
            dim,
            samples_per_shape,
            seed,
            command: command.into(),
            added_by: Vec::new(),
            family: None,
            model: None,
            shard: None,
            total: None,
            shapes: Vec::new(),
        }
    }

    /// Reads `DIR/manifest.json`.
    pub fn load(dir: &Path) -> Result<Manifest, DatasetError> {
        let path = dir.join("manifest.json");
        let text = idrag_files::read_text(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                DatasetError::Manifest {
                    path: path.clone(),
                    message: "no manifest.json: is this a dataset directory made by `idrag gen`?"
                        .into(),
                }
            } else {
                DatasetError::io(&path, e)
            }
        })?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| DatasetError::Manifest {
            path: path.clone(),
            message: format!("malformed at line {}, column {}: {e}", e.line(), e.column()),
        })?;
        let bad = |message: String| DatasetError::Manifest {
            path: path.clone(),
            message,
        };
        if m.dim != 2 && m.dim != 3 {
            return Err(bad(format!("dim is {}, expected 2 or 3", m.dim)));
        }
        let mut names = std::collections::HashSet::new();
        let mut files = std::collections::HashSet::new();
        for (i, e) in m.shapes.iter().enumerate() {
            if !idrag_files::is_plain_name(&e.file) {
                return Err(bad(format!(
                    "shapes[{i}].file `{}` is not a file name in the dataset's directory",
                    e.file
                )));
            }
            if !names.insert(&e.name) {
                return Err(bad(format!(
                    "shapes[{i}]: the name `{}` is listed twice",
                    e.name
                )));
            }
            if !files.insert(&e.file) {
                return Err(bad(format!(
                    "shapes[{i}]: the file `{}` is listed twice",
                    e.file
                )));
            }
            if e.pos + e.neg > m.samples_per_shape {
                return Err(bad(format!(
                    "shapes[{i}] (`{}`) lists {} + {} samples, more than samples_per_shape = {}",
                    e.name, e.pos, e.neg, m.samples_per_shape
                )));
            }
        }
        Ok(m)
    }

    /// The sample file of `entry`, checked: present, and matching its checksum.
    pub fn checked_file(
        dir: &Path,
        entry: &ShapeEntry,
    ) -> Result<std::path::PathBuf, DatasetError> {
        let path = dir.join(&entry.file);
        let sum = idrag_files::file_checksum(&path).map_err(|e| DatasetError::io(&path, e))?;
        if let Some(want) = entry.crc32
            && sum != want
        {
            return Err(corrupt(path, sum, want));
        }
        Ok(path)
    }

    /// The sample file of `entry` read whole and checked against its entry: its
    /// checksum when one is recorded, and its content in any case: arrays `pos` and
    /// `neg` of rows `(x, sdf)` with `dim + 1` values, as many rows as the entry
    /// lists, that are samples ([`crate::check_samples`]). Returns the file's
    /// checksum.
    pub fn verified_file(&self, dir: &Path, entry: &ShapeEntry) -> Result<u32, DatasetError> {
        let path = dir.join(&entry.file);
        let bytes = idrag_files::read_file(&path).map_err(|e| DatasetError::io(&path, e))?;
        let sum = idrag_files::checksum(&bytes);
        if let Some(want) = entry.crc32
            && sum != want
        {
            return Err(corrupt(path, sum, want));
        }
        let bad = |message: String| DatasetError::Npz {
            path: path.clone(),
            message,
        };
        let arrays = crate::read_npz_bytes(&path, &bytes)?;
        let width = self.dim as usize + 1;
        for (name, rows) in [("pos", entry.pos), ("neg", entry.neg)] {
            let a = arrays
                .get(name)
                .ok_or_else(|| bad(format!("has no `{name}` array")))?;
            if a.shape.len() != 2 || a.shape[1] != width {
                return Err(bad(format!(
                    "`{name}` has shape {:?}; a {}D dataset has rows of {width}",
                    a.shape, self.dim
                )));
            }
            if a.shape[0] != rows {
                return Err(bad(format!(
                    "`{name}` holds {} rows; the manifest lists {rows} for `{}`",
                    a.shape[0], entry.name
                )));
            }
            crate::check_samples(name, a).map_err(bad)?;
        }
        Ok(sum)
    }

    /// Writes `DIR/manifest.json` atomically.
    pub fn save(&self, dir: &Path) -> Result<(), DatasetError> {
        let path = dir.join("manifest.json");
        let text = serde_json::to_string_pretty(self).expect("a manifest always serialises");
        idrag_files::write_atomic(&path, text.as_bytes()).map_err(|e| DatasetError::io(&path, e))
    }

    /// Every command that made the dataset, in order.
    pub fn recipe(&self) -> impl Iterator<Item = &str> {
        std::iter::once(self.command.as_str()).chain(self.added_by.iter().map(String::as_str))
    }

    pub fn find(&self, name: &str) -> Option<&ShapeEntry> {
        self.shapes.iter().find(|s| s.name == name)
    }
}

fn corrupt(path: std::path::PathBuf, sum: u32, want: u32) -> DatasetError {
    DatasetError::Npz {
        path,
        message: format!(
            "corrupt: its checksum {sum:08x} is not the manifest's {want:08x} (regenerate it: rerun the `gen` command, which replaces corrupt files)"
        ),
    }
}
