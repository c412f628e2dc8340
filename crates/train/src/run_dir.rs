//! A training run's directory: `config.json` (the settings it trains with),
//! `manifest.json` (a copy of its dataset's), `train_log.csv`, the checkpoints, and
//! `train.lock` while a trainer owns it.

use crate::{Dataset, Engine, TrainConfig, TrainError, io};
use idrag_files::{LockError, LockFile};
use idrag_model::Checkpoint;
use std::path::{Path, PathBuf};

/// A run directory this process trains into: opened, checked against its dataset,
/// and locked until dropped.
pub(crate) struct RunDir {
    pub(crate) path: PathBuf,
    _lock: LockFile,
}

impl RunDir {
    /// Opens `run` for training on `dataset` (read from `data`) on `devices` devices.
    /// A new run refuses a directory that holds a checkpoint; a resumed one trains
    /// with the config saved there, `config` giving only `epochs`. Returns the run and
    /// the config it trains with, written into it with the dataset's manifest.
    pub(crate) fn open(
        run: &Path,
        data: &Path,
        dataset: &Dataset,
        config: &TrainConfig,
        resume: bool,
        devices: usize,
    ) -> Result<(RunDir, TrainConfig), TrainError> {
        let config_path = run.join("config.json");
        let mut config = config.clone();
        if resume {
            let text = idrag_files::read_text(&config_path).map_err(io(&config_path))?;
            let saved: TrainConfig =
                serde_json::from_str(&text).map_err(|e| TrainError::Input {
                    path: config_path.clone(),
                    message: e.to_string(),
                })?;
            config = TrainConfig {
                epochs: config.epochs,
                ..saved
            };
        } else if Checkpoint::latest_dir(run).ok().flatten().is_some() {
            return Err(TrainError::Input {
                path: run.into(),
                message:
                    "already holds a checkpoint: resume it (`resume`), or choose another run directory"
                        .into(),
            });
        }
        config.validate()?;
        if devices > 1 && config.engine == Engine::Fused {
            return Err(TrainError::Config(format!(
                "the fused engine computes on this CPU alone; training on {devices} devices needs the burn engine"
            )));
        }
        if config.decoder.dim != dataset.dim {
            return Err(TrainError::Input {
                path: data.join("manifest.json"),
                message: format!(
                    "is a {}D dataset; the decoder config is {}D",
                    dataset.dim, config.decoder.dim
                ),
            });
        }
        std::fs::create_dir_all(run).map_err(io(run))?;
        let lock = take_lock(run)?;
        if resume {
            let done = Checkpoint::latest_dir(run)?.map(|(e, _)| e).unwrap_or(0);
            if config.epochs < done {
                return Err(TrainError::Input {
                    path: run.into(),
                    message: format!(
                        "has trained {done} epochs; `epochs` = {} would end before it starts (give at least {done})",
                        config.epochs
                    ),
                });
            }
        }
        // The run's own files are written as new files: a link planted at one of them
        // is replaced, never written through (it could name the user's config).
        let text = serde_json::to_string_pretty(&config).expect("config serialises");
        idrag_files::write_new(&config_path, text.as_bytes()).map_err(io(&config_path))?;
        let manifest =
            serde_json::to_string_pretty(&dataset.manifest).expect("manifest serialises");
        let manifest_path = run.join("manifest.json");
        idrag_files::write_new(&manifest_path, manifest.as_bytes()).map_err(io(&manifest_path))?;
        let run = RunDir {
            path: run.into(),
            _lock: lock,
        };
        Ok((run, config))
    }

    /// The run's log, one line per epoch.
    pub(crate) fn log(&self) -> PathBuf {
        self.path.join("train_log.csv")
    }
}

/// `RUN/train.lock`, so that two trainers never write one run.
fn take_lock(run: &Path) -> Result<LockFile, TrainError> {
    let path = run.join("train.lock");
    LockFile::take(&path).map_err(|e| match e {
        LockError::Held { pid } => TrainError::Input {
            path: run.into(),
            message: format!(
                "is being trained by process {pid} (lock file `{}`); wait for it to end, or choose another run directory",
                path.display()
            ),
        },
        LockError::Raced => TrainError::Input {
            path: run.into(),
            message: "another trainer took its lock file at the same moment".into(),
        },
        LockError::NotAFile { kind } => TrainError::Input {
            path: run.into(),
            message: format!(
                "has {kind} at `{}`, where its lock file goes; move it away (it is not a lock this program wrote)",
                path.display()
            ),
        },
        LockError::Io(e) => io(&path)(e),
    })
}
