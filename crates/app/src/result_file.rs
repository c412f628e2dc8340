//! `result.json`: where an edit ended, in a form the next command reads back
//! (`--params` for procedural models, `--latent` for checkpoints).

use crate::{Context, Result, invalid, refuse};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// An edit's result: a procedural model's parameters by name, or a checkpoint's
/// latent code.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ResultFile {
    Params {
        /// The model's name (absent in hand-written parameter files).
        #[serde(default, skip_serializing_if = "String::is_empty")]
        model: String,
        params: BTreeMap<String, f64>,
    },
    Latent {
        #[serde(default)]
        checkpoint: PathBuf,
        latent: Vec<f64>,
    },
}

impl ResultFile {
    /// Reads a result file; the error names the file and what it should hold.
    pub fn read(path: &Path) -> Result<ResultFile> {
        let text = idrag_files::read_text(path)
            .with_context(|| format!("cannot read `{}`", path.display()))?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("`{}` is not JSON", path.display()))?;
        match serde_json::from_value(value) {
            Ok(r) => Ok(r),
            Err(_) => invalid!(
                "`{}`: expected {{\"params\": {{\"NAME\": number, ...}}}} or {{\"latent\": [numbers]}}",
                path.display()
            ),
        }
    }

    /// The parameter overrides of a procedural result; `path` names the file in errors.
    pub fn params(&self, path: &Path) -> Result<Vec<(String, f64)>> {
        match self {
            ResultFile::Params { params, .. } => {
                Ok(params.iter().map(|(k, v)| (k.clone(), *v)).collect())
            }
            ResultFile::Latent { .. } => refuse!(
                "params",
                "`{}` holds a latent code; a checkpoint's result is read as a latent",
                path.display()
            ),
        }
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::bundle::save_json(self, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_read_back_as_written() {
        let dir = std::env::temp_dir().join(format!("idrag-result-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("result.json");
        for r in [
            ResultFile::Params {
                model: "circle".into(),
                params: [("r".to_string(), 0.25)].into_iter().collect(),
            },
            ResultFile::Latent {
                checkpoint: "checkpoints/glyphs".into(),
                latent: vec![0.5, -1.0, 1e-7],
            },
        ] {
            r.write(&path).unwrap();
            assert_eq!(ResultFile::read(&path).unwrap(), r);
        }
        std::fs::write(&path, r#"{"params": {"r": 0.3}}"#).unwrap();
        assert_eq!(
            ResultFile::read(&path).unwrap().params(&path).unwrap(),
            vec![("r".to_string(), 0.3)]
        );
        std::fs::write(&path, r#"{"params": {"r": "big"}}"#).unwrap();
        let e = ResultFile::read(&path).unwrap_err().to_string();
        assert!(e.contains("expected {\"params\""), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
