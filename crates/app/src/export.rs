//! `idrag export`: a checkpoint's effective decoder weights and latent table in a
//! format other tools read (`.safetensors` or `.npz`, see `idrag_train::export`).

use crate::{Context, Result, refuse};
use std::path::Path;

/// Writes the export of `checkpoint` to `out`; refuses another extension, an
/// existing `out` unless `force`, and an `out` inside the checkpoint.
pub fn export_checkpoint(
    checkpoint: &Path,
    out: &Path,
    force: bool,
) -> Result<idrag_train::ExportedDecoder> {
    if idrag_train::ExportFormat::of(out).is_none() {
        return refuse!(
            "out",
            "`{}` must end in .safetensors or .npz",
            out.display()
        );
    }
    if !force && out.exists() {
        return refuse!("out", "`{}` exists; replace it with force", out.display());
    }
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    if let (Some(dir), Ok(ck)) = (
        parent.and_then(|p| std::fs::canonicalize(p).ok()),
        std::fs::canonicalize(checkpoint),
    ) && dir.starts_with(&ck)
    {
        return refuse!(
            "out",
            "`{}` is inside the checkpoint `{}`: write the export elsewhere",
            out.display(),
            checkpoint.display()
        );
    }
    let located = crate::shipped::locate(checkpoint)?;
    // Through links and hard links too: `out` may name one of the checkpoint's files.
    crate::bundle::refuse_overwriting(&[out.to_path_buf()], &crate::bundle::files_of(&located))?;
    let ck = idrag_model::Checkpoint::load(&located, &burn::tensor::Device::flex())
        .with_context(|| format!("checkpoint `{}`", checkpoint.display()))?;
    let exported = idrag_train::ExportedDecoder::of(&ck);
    exported.write(out)?;
    Ok(exported)
}
