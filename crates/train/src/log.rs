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

/// Reads a training log (rows of [`EpochRecord`]); its columns are found by the
/// header's names, so a log whose columns were reordered (by a spreadsheet, say)
/// reads the same, and one that lacks a column is refused naming it.
pub fn read_log(path: &Path) -> Result<Vec<EpochRecord>, TrainError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = idrag_files::read_text(path).map_err(io(path))?;
    let bad = |message: String| TrainError::Input {
        path: path.into(),
        message,
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    // Where each of HEADER's columns stands in this file.
    let at: Vec<usize> = HEADER
        .split(',')
        .map(|name| {
            header.iter().position(|h| *h == name).ok_or_else(|| {
                bad(format!(
                    "line 1: the header has no column `{name}` (a training log's columns: {HEADER})"
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| bad(format!("line {}: {e}", i + 2)))?;
        if cells.len() != header.len() {
            return Err(bad(format!(
                "line {}: {} columns, but the header names {}",
                i + 2,
                cells.len(),
                header.len()
            )));
        }
        let v = |k: usize| cells[at[k]];
        out.push(EpochRecord {
            epoch: v(0) as usize,
            loss: v(1),
            l1: v(2),
            code_reg: v(3),
            lipschitz: v(4),
            lr_weights: v(5),
            lr_latents: v(6),
            seconds: v(7),
            samples_per_second: v(8),
            lipschitz_bound: v(9),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_is_read_by_its_header_and_a_missing_column_is_named() {
        let dir = std::env::temp_dir().join(format!("idrag-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("train_log.csv");
        let rows: Vec<EpochRecord> = (0..3)
            .map(|e| EpochRecord {
                epoch: e,
                loss: 1.0 / (e + 1) as f64,
                l1: 0.5 / (e + 1) as f64,
                code_reg: 1e-4,
                lipschitz: 2.0,
                lr_weights: 1e-4,
                lr_latents: 1e-3,
                seconds: 0.5,
                samples_per_second: 1000.0,
                lipschitz_bound: 30.0 + e as f64,
            })
            .collect();
        write_log(&path, &rows).unwrap();
        // As written (to the row's printed precision).
        let rows = read_log(&path).unwrap();
        assert_eq!(rows.len(), 3);
        assert!((rows[2].loss - 1.0 / 3.0).abs() < 1e-8 && rows[2].lipschitz_bound == 32.0);
        // The same table with its columns reversed reads the same records.
        let text = std::fs::read_to_string(&path).unwrap();
        let reversed: String = text
            .lines()
            .map(|l| l.split(',').rev().collect::<Vec<_>>().join(",") + "\n")
            .collect();
        std::fs::write(&path, reversed).unwrap();
        assert_eq!(read_log(&path).unwrap(), rows);
        // Without a column, the header's error names it.
        let dropped: String = text
            .lines()
            .map(|l| l.split(',').skip(1).collect::<Vec<_>>().join(",") + "\n")
            .collect();
        std::fs::write(&path, dropped).unwrap();
        let e = read_log(&path).unwrap_err().to_string();
        assert!(e.contains("no column `epoch`"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
