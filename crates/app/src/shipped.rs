//! The shipped checkpoints, embedded in the binary: `--model checkpoints/glyphs` (and
//! the demo, the examples, the studio) works from any directory. A name of the form
//! `checkpoints/NAME` that is not a directory here is looked up in the data
//! directory — `$IDRAG_DATA`, else `$XDG_DATA_HOME/idrag`, else
//! `~/.local/share/idrag` — under a folder named for this build's copy
//! (`shipped-<version>-<crc32>`), and written there from the embedded files the first
//! time. Nothing else in the data directory is touched, and a folder for another
//! build's checkpoints never replaces one already there.

use crate::{Context, Result};
use std::path::{Path, PathBuf};

include!(concat!(env!("OUT_DIR"), "/shipped.rs"));

/// The names of the embedded checkpoints.
pub fn names() -> Vec<&'static str> {
    let mut n: Vec<&str> = SHIPPED.iter().map(|(name, _, _)| *name).collect();
    n.dedup();
    n
}

/// Where the data directory is.
pub fn data_dir() -> Option<PathBuf> {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    env("IDRAG_DATA")
        .or_else(|| env("XDG_DATA_HOME").map(|d| d.join("idrag")))
        .or_else(|| env("HOME").map(|h| h.join(".local/share/idrag")))
}

/// The folder of this build's embedded checkpoints inside the data directory.
fn build_folder(data: &Path) -> PathBuf {
    let version = env!("CARGO_PKG_VERSION");
    data.join(format!("shipped-{version}-{SHIPPED_CRC:08x}"))
}

/// `path` itself when it exists (or is not a shipped name); else the embedded
/// checkpoint it names, written into the data directory when it is not there yet.
pub fn locate(path: &Path) -> Result<PathBuf> {
    let mut parts = path.components();
    let (Some(first), Some(name), None) = (parts.next(), parts.next(), parts.next()) else {
        return Ok(path.into());
    };
    let name = name.as_os_str().to_string_lossy();
    if path.exists() || first.as_os_str() != "checkpoints" || !names().contains(&name.as_ref()) {
        return Ok(path.into());
    }
    let Some(data) = data_dir() else {
        return Ok(path.into());
    };
    let dir = build_folder(&data).join("checkpoints").join(name.as_ref());
    if dir.join("latest.json").is_file() {
        return Ok(dir);
    }
    // Written into a temporary folder and renamed, so that a half-written copy is
    // never taken for a checkpoint.
    let tmp = dir.with_extension(format!("tmp-{}", std::process::id()));
    for (_, inner, bytes) in SHIPPED.iter().filter(|(n, _, _)| *n == name) {
        let file = tmp.join(inner);
        if let Some(parent) = file.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create `{}`", parent.display()))?;
        }
        idrag_files::write_atomic(&file, bytes)
            .with_context(|| format!("cannot write `{}`", file.display()))?;
    }
    match std::fs::rename(&tmp, &dir) {
        Ok(()) => Ok(dir),
        // Another process got there first: its copy is the same bytes.
        Err(_) if dir.join("latest.json").is_file() => {
            let _ = std::fs::remove_dir_all(&tmp);
            Ok(dir)
        }
        Err(e) => Err(e).with_context(|| format!("cannot move `{}` into place", tmp.display())),
    }
}
