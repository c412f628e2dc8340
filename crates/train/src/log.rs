//! `RUN/train_log.csv`: one row per epoch (the application draws it as `RUN/loss.png`).

use crate::{TrainError, io};
use std::path::Path;

/// One epoch's figures.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EpochRecord {
    pub epoch: usize,
    /// Total loss, mean over the epoch's batches.
    pub loss: f64,
    /// Clamped L1 term.
    pub l1: f64,
    pub code_reg: f64,
    pub lipschitz: f64,
    pub lr_weights: f64,
    pub lr_latents: f64,
    /// Wall time of the epoch.
    pub seconds: f64,
    pub samples_per_second: f64,
    /// `ω₀ Π ‖Wᵢ‖∞`, the decoder's Lipschitz bound at the end of the epoch.
    pub lipschitz_bound: f64,
}

const HEADER: &str = "epoch,loss,l1,code_reg,lipschitz,lr_weights,lr_latents,seconds,samples_per_second,lipschitz_bound";

impl EpochRecord {
    fn row(&self) -> String {
        format!(
            "{},{:.8e},{:.8e},{:.8e},{:.8e},{:e},{:e},{:.3},{:.0},{:.6e}",
            self.epoch,
            self.loss,
            self.l1,
            self.code_reg,
            self.lipschitz,
            self.lr_weights,
            self.lr_latents,
            self.seconds,
            self.samples_per_second,
            self.lipschitz_bound
        )
    }
}

/// Reads a training log (rows of [`EpochRecord`]).
pub fn read_log(path: &Path) -> Result<Vec<EpochRecord>, TrainError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = idrag_files::read_text(path).map_err(io(path))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| TrainError::Input {
                path: path.into(),
                message: format!("line {}: {e}", i + 1),
            })?;
        if v.len() != 10 {
            return Err(TrainError::Input {
                path: path.into(),
                message: format!("line {}: expected 10 columns", i + 1),
            });
        }
        out.push(EpochRecord {
            epoch: v[0] as usize,
            loss: v[1],
            l1: v[2],
            code_reg: v[3],
            lipschitz: v[4],
            lr_weights: v[5],
            lr_latents: v[6],
            seconds: v[7],
            samples_per_second: v[8],
            lipschitz_bound: v[9],
        });
    }
    Ok(out)
}

/// Rewrites the log atomically (after a resume it holds the rows up to the checkpoint).
pub(crate) fn write_log(path: &Path, rows: &[EpochRecord]) -> Result<(), TrainError> {
    let mut text = String::from(HEADER);
    text.push('\n');
    for r in rows {
        text.push_str(&r.row());
        text.push('\n');
    }
    idrag_files::write_atomic(path, text.as_bytes()).map_err(io(path))
}
