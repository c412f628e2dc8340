//! Checkpoint files. A run directory describes itself:
//!
//! ```text
//! RUN/config.json        {"decoder": DecoderConfig, ...the training settings}
//! RUN/latest.json        {"epoch": 500, "dir": "epoch-000500"}
//! RUN/epoch-000500/      decoder.bpk, latents.bpk (burnpack), latents.json, state.json,
//!                        and whatever the trainer adds (optimiser states)
//! ```
//!
//! A checkpoint directory is written under a temporary name and renamed when
//! complete, then `latest.json` is replaced atomically; older epochs are removed
//! only after that. A run killed at any moment keeps its last complete checkpoint.

use crate::{Decoder, DecoderConfig, Latents, ModelError};
use burn::module::Module;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The pointer file naming the newest complete checkpoint of a run.
pub const LATEST: &str = "latest.json";

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Latest {
    epoch: usize,
    dir: String,
}

/// What a checkpoint records besides the weights.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Epochs completed.
    pub epoch: usize,
    /// Names of the training shapes, in latent order.
    pub names: Vec<String>,
    /// The trainer's own state (losses, schedule), kept as JSON.
    #[serde(default)]
    pub extra: serde_json::Value,
    /// CRC-32 of every other file of the checkpoint, checked when it is loaded
    /// (checkpoints written before the field have none).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub files: std::collections::BTreeMap<String, u32>,
    /// CRC-32 of the `decoder` section of the run's `config.json` (its keys sorted)
    /// when this checkpoint was written, so that an edited architecture is refused
    /// rather than loaded into the wrong network. (The training settings beside it
    /// only steer a resumed run.)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<u32>,
}

/// [`CheckpointState::config`] of a run's `config.json`.
pub fn config_checksum(run: &Path) -> Result<u32, ModelError> {
    let path = run.join("config.json");
    let value: serde_json::Value = read_json(&path)?;
    let decoder = value
        .get("decoder")
        .ok_or_else(|| ModelError::file(&path, "no `decoder` section"))?;
    Ok(idrag_files::checksum(canonical(decoder).as_bytes()))
}

/// JSON text with every object's keys sorted (whatever order the file had).
fn canonical(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Object(map) => {
            let sorted: std::collections::BTreeMap<_, _> = map.iter().collect();
            let parts: Vec<String> = sorted
                .into_iter()
                .map(|(k, v)| format!("{}:{}", serde_json::Value::from(k.as_str()), canonical(v)))
                .collect();
            format!("{{{}}}", parts.join(","))
        }
        serde_json::Value::Array(items) => {
            format!(
                "[{}]",
                items.iter().map(canonical).collect::<Vec<_>>().join(",")
            )
        }
        other => other.to_string(),
    }
}

#[derive(Serialize, Deserialize)]
struct LatentsFile {
    names: Vec<String>,
    codes: Vec<Vec<f32>>,
}

/// A loaded checkpoint: the decoder, its latent table and the run's state.
#[derive(Debug)]
pub struct Checkpoint {
    pub run: PathBuf,
    /// The epoch directory loaded.
    pub dir: PathBuf,
    pub config: DecoderConfig,
    pub decoder: Decoder,
    pub latents: Latents,
    pub state: CheckpointState,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = idrag_files::read_text(path).map_err(|e| ModelError::Io {
        path: path.into(),
        source: e,
    })?;
    serde_json::from_str(&text).map_err(|e| {
        ModelError::file(
            path,
            format!("line {}, column {}: {e}", e.line(), e.column()),
        )
    })
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ModelError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| ModelError::file(path, e))?;
    idrag_files::write_atomic(path, text.as_bytes()).map_err(|e| ModelError::Io {
        path: path.into(),
        source: e,
    })
}

impl Checkpoint {
    /// The decoder config recorded in `RUN/config.json`.
    pub fn read_config(run: &Path) -> Result<DecoderConfig, ModelError> {
        let path = run.join("config.json");
        if !run.is_dir() {
            return Err(ModelError::file(run, "no such checkpoint directory"));
        }
        let value: serde_json::Value = read_json(&path)?;
        let decoder = value
            .get("decoder")
            .ok_or_else(|| ModelError::file(&path, "no `decoder` section"))?;
        let config: DecoderConfig = serde_json::from_value(decoder.clone())
            .map_err(|e| ModelError::file(&path, format!("`decoder`: {e}")))?;
        config.validate().map_err(|e| ModelError::file(&path, e))?;
        Ok(config)
    }

    /// The newest complete epoch directory of a run, if any.
    pub fn latest_dir(run: &Path) -> Result<Option<(usize, PathBuf)>, ModelError> {
        let path = run.join(LATEST);
        if !path.exists() {
            return Ok(None);
        }
        let latest: Latest = read_json(&path)?;
        if !idrag_files::is_plain_name(&latest.dir) {
            return Err(ModelError::file(
                &path,
                format!(
                    "names `{}`; a checkpoint is a directory inside the run",
                    latest.dir
                ),
            ));
        }
        let dir = run.join(&latest.dir);
        if !dir.is_dir() {
            return Err(ModelError::file(
                &path,
                format!("names `{}`, which does not exist", latest.dir),
            ));
        }
        Ok(Some((latest.epoch, dir)))
    }

    /// Loads the newest checkpoint of `run` onto `device`.
    pub fn load(run: &Path, device: &Device) -> Result<Checkpoint, ModelError> {
        let config = Checkpoint::read_config(run)?;
        let (epoch, dir) = Checkpoint::latest_dir(run)?
            .ok_or_else(|| ModelError::file(run, "holds no checkpoint yet (no latest.json)"))?;
        let state: CheckpointState = read_json(&dir.join("state.json"))?;
        if state.epoch != epoch {
            return Err(ModelError::file(
                run.join(LATEST),
                format!(
                    "names epoch {epoch}, but `{}` records epoch {}: the run's files disagree",
                    dir.join("state.json").display(),
                    state.epoch
                ),
            ));
        }
        state.verify(&dir)?;
        if let Some(want) = state.config
            && config_checksum(run)? != want
        {
            return Err(ModelError::file(
                run.join("config.json"),
                "`decoder` differs from the one this checkpoint was trained with (checksum): restore it, or train anew",
            ));
        }
        let decoder = load_module(config.init(device, 0), &dir.join("decoder.bpk"))?;
        let latents_template = Latents::from_values(
            vec![0.0; state.names.len() * config.latent],
            state.names.len(),
            config.latent,
            device,
        );
        let latents = load_module(latents_template, &dir.join("latents.bpk"))?;
        if latents.codes.val().dims() != [state.names.len(), config.latent] {
            return Err(ModelError::file(
                dir.join("latents.bpk"),
                "shape does not match state.json and config.json",
            ));
        }
        Ok(Checkpoint {
            run: run.into(),
            dir,
            config,
            decoder,
            latents,
            state,
        })
    }

    /// Writes a complete checkpoint for `state.epoch`: `extra` may add files to the
    /// (temporary) directory before it is renamed into place. Returns its directory.
    pub fn save(
        run: &Path,
        decoder: &Decoder,
        latents: &Latents,
        state: &CheckpointState,
        extra: &mut dyn FnMut(&Path) -> Result<(), ModelError>,
    ) -> Result<PathBuf, ModelError> {
        let name = format!("epoch-{:06}", state.epoch);
        let tmp = run.join(format!(".{name}.tmp"));
        let dir = run.join(&name);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        // A failure (a full disk, a file-size limit) leaves no half checkpoint behind.
        let filled = (|| -> Result<CheckpointState, ModelError> {
            save_module(decoder.clone(), &tmp.join("decoder.bpk"))?;
            save_module(latents.clone(), &tmp.join("latents.bpk"))?;
            write_json(
                &tmp.join("latents.json"),
                &LatentsFile {
                    names: state.names.clone(),
                    codes: latents.rows(),
                },
            )?;
            extra(&tmp)?;
            let mut state = state.clone();
            state.files = std::collections::BTreeMap::new();
            for entry in std::fs::read_dir(&tmp).map_err(io(&tmp))?.flatten() {
                let name = entry.file_name().to_string_lossy().to_string();
                if entry.path().is_file() && name != "state.json" {
                    let sum =
                        idrag_files::file_checksum(&entry.path()).map_err(io(&entry.path()))?;
                    state.files.insert(name, sum);
                }
            }
            state.config = run
                .join("config.json")
                .is_file()
                .then(|| config_checksum(run))
                .transpose()?;
            write_json(&tmp.join("state.json"), &state)?;
            Ok(state)
        })();
        let state = match filled {
            Ok(state) => state,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                return Err(e);
            }
        };
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
        std::fs::rename(&tmp, &dir).map_err(io(&dir))?;
        write_json(
            &run.join(LATEST),
            &Latest {
                epoch: state.epoch,
                dir: name.clone(),
            },
        )?;
        // Only now is the old checkpoint redundant.
        for entry in std::fs::read_dir(run).map_err(io(run))?.flatten() {
            let n = entry.file_name().to_string_lossy().to_string();
            if n.starts_with("epoch-") && n != name {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        Ok(dir)
    }

    /// The code of shape `index`, or an error naming the valid range.
    pub fn code(&self, index: usize) -> Result<Vec<f32>, ModelError> {
        if index >= self.latents.len() {
            return Err(ModelError::file(
                &self.run,
                format!(
                    "has {} shapes (0..{}); no shape {index}",
                    self.latents.len(),
                    self.latents.len()
                ),
            ));
        }
        Ok(self.latents.code(index))
    }
}

impl CheckpointState {
    /// Checks every file `files` lists against its checksum, naming the first that
    /// differs or is missing.
    pub fn verify(&self, dir: &Path) -> Result<(), ModelError> {
        for (name, want) in &self.files {
            let path = dir.join(name);
            if !idrag_files::is_plain_name(name) {
                return Err(ModelError::file(
                    dir.join("state.json"),
                    format!("lists `{name}`, which is not a file of the checkpoint"),
                ));
            }
            let sum = idrag_files::file_checksum(&path).map_err(io(&path))?;
            if sum != *want {
                return Err(ModelError::file(
                    &path,
                    format!(
                        "corrupt: its checksum {sum:08x} is not the {want:08x} recorded in state.json"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Reads a latent file: `{"latent": [...]}` (an edit result) or a bare array.
pub fn read_latent(path: &Path, latent: usize) -> Result<Vec<f32>, ModelError> {
    let value: serde_json::Value = read_json(path)?;
    let arr = value.get("latent").unwrap_or(&value);
    let v: Vec<f32> = serde_json::from_value(arr.clone())
        .map_err(|e| ModelError::file(path, format!("expected {{\"latent\": [numbers]}}: {e}")))?;
    if v.len() != latent {
        return Err(ModelError::file(
            path,
            format!("latent has {} numbers; the decoder takes {latent}", v.len()),
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::file(
            path,
            "latent holds NaN or infinite numbers",
        ));
    }
    Ok(v)
}

fn io(p: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |e| ModelError::Io {
        path: p.into(),
        source: e,
    }
}

fn save_module<M: Module>(m: M, path: &Path) -> Result<(), ModelError> {
    m.save_file(path)
        .map_err(|e| ModelError::file(path, format!("cannot write: {e}")))
}

fn load_module<M: Module>(template: M, path: &Path) -> Result<M, ModelError> {
    if let Err(e) = idrag_files::regular_file(path) {
        return Err(ModelError::Io {
            path: path.into(),
            source: e,
        });
    }
    // burnpack validates shapes and names; a truncated or foreign file is an error.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        template.try_load_file(path)
    }))
    .map_err(|_| ModelError::file(path, "corrupt checkpoint file"))?
    .map_err(|e| {
        ModelError::file(
            path,
            format!("corrupt or incompatible checkpoint file: {e}"),
        )
    })
}
