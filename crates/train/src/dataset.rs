//! A dataset directory in memory: the manifest and every shape's samples.

use crate::{TrainError, io};
use idrag_dataset::{Manifest, read_npz};
use std::path::{Path, PathBuf};

/// One shape's samples, rows `(x, [y, z,] sdf)` flattened.
#[derive(Clone, Debug)]
pub struct ShapeSamples {
    pub pos: Vec<f32>,
    pub neg: Vec<f32>,
}

impl ShapeSamples {
    /// Appends `count` rows drawn with replacement, the first half from `pos` and the
    /// rest from `neg` (DeepSDF), all from one side if the other is empty.
    pub fn draw(
        &self,
        count: usize,
        dim: usize,
        rng: &mut impl rand::Rng,
        points: &mut Vec<f32>,
        sdf: &mut Vec<f32>,
    ) {
        let w = dim + 1;
        let (np, nn) = (self.pos.len() / w, self.neg.len() / w);
        for k in 0..count {
            let from_pos = nn == 0 || (np > 0 && k < count / 2);
            let (rows, n) = if from_pos {
                (&self.pos, np)
            } else {
                (&self.neg, nn)
            };
            let r = rng.random_range(0..n);
            points.extend_from_slice(&rows[r * w..r * w + dim]);
            sdf.push(rows[r * w + dim]);
        }
    }
}

/// The samples of every shape of a dataset, in manifest order.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
    pub dim: usize,
    pub shapes: Vec<ShapeSamples>,
}

impl Dataset {
    pub fn load(dir: &Path) -> Result<Dataset, TrainError> {
        if !dir.join("manifest.json").is_file() {
            return Err(TrainError::Input {
                path: dir.into(),
                message: "no manifest.json: not a dataset directory (make one with `idrag gen`)"
                    .into(),
            });
        }
        let manifest = Manifest::load(dir)?;
        let dim = manifest.dim as usize;
        if manifest.shapes.is_empty() {
            return Err(TrainError::Input {
                path: dir.join("manifest.json"),
                message: "lists no shapes".into(),
            });
        }
        let mut shapes = Vec::new();
        for e in &manifest.shapes {
            let path = Manifest::checked_file(dir, e)?;
            let s = read_samples(&path, dim)?;
            let rows = (s.pos.len() / (dim + 1), s.neg.len() / (dim + 1));
            if rows != (e.pos, e.neg) {
                return Err(TrainError::Input {
                    path,
                    message: format!(
                        "holds {} + {} samples; the manifest says {} + {}",
                        rows.0, rows.1, e.pos, e.neg
                    ),
                });
            }
            shapes.push(s);
        }
        Ok(Dataset {
            dir: dir.into(),
            manifest,
            dim,
            shapes,
        })
    }

    pub fn names(&self) -> Vec<String> {
        self.manifest
            .shapes
            .iter()
            .map(|e| e.name.clone())
            .collect()
    }

    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }
}

/// Reads one DeepSDF `.npz` (arrays `pos` and `neg`, rows of `dim + 1`).
pub fn read_samples(path: &Path, dim: usize) -> Result<ShapeSamples, TrainError> {
    if !path.is_file() {
        return Err(io(path)(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "sample file missing",
        )));
    }
    let mut arrays = read_npz(path)?;
    let mut take = |name: &str| -> Result<Vec<f32>, TrainError> {
        let a = arrays.remove(name).ok_or_else(|| TrainError::Input {
            path: path.into(),
            message: format!("has no `{name}` array (DeepSDF samples need `pos` and `neg`)"),
        })?;
        if a.shape.len() != 2 || a.shape[1] != dim + 1 {
            return Err(TrainError::Input {
                path: path.into(),
                message: format!(
                    "`{name}` has shape {:?}; a {dim}D dataset needs rows of {}",
                    a.shape,
                    dim + 1
                ),
            });
        }
        idrag_dataset::check_samples(name, &a).map_err(|message| TrainError::Input {
            path: path.into(),
            message,
        })?;
        Ok(a.data)
    };
    Ok(ShapeSamples {
        pos: take("pos")?,
        neg: take("neg")?,
    })
}
