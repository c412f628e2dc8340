//! Embeds the shipped checkpoints (`checkpoints/*` at the workspace root) so that an
//! installed `idrag` finds them from any directory (see `src/shipped.rs`).

use std::fmt::Write;
use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        let hidden = p
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with('.'));
        if hidden {
            continue;
        }
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../checkpoints");
    println!("cargo:rerun-if-changed={}", root.display());
    let mut all = Vec::new();
    files(&root, &mut all);
    // The CRC-32 of every name, path and byte: it names this build's copy.
    let mut crc = crc32fast::Hasher::new();
    let mut code = String::from(
        "/// (checkpoint, path inside it, bytes) of every shipped checkpoint file.\npub static SHIPPED: &[(&str, &str, &[u8])] = &[\n",
    );
    for f in &all {
        println!("cargo:rerun-if-changed={}", f.display());
        let rel = f.strip_prefix(&root).expect("below the root");
        let mut parts = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned());
        let Some(name) = parts.next() else { continue };
        let inner: Vec<String> = parts.collect();
        if inner.is_empty() {
            continue;
        }
        let abs = std::fs::canonicalize(f).expect("a readable checkpoint file");
        crc.update(name.as_bytes());
        crc.update(inner.join("/").as_bytes());
        crc.update(&std::fs::read(&abs).expect("a readable checkpoint file"));
        writeln!(
            code,
            "    ({name:?}, {:?}, include_bytes!({:?})),",
            inner.join("/"),
            abs.display().to_string()
        )
        .expect("write to a string");
    }
    code.push_str("];\n");
    writeln!(
        code,
        "/// The CRC-32 of [`SHIPPED`] (names, paths, bytes).\npub const SHIPPED_CRC: u32 = {:#010x};",
        crc.finalize()
    )
    .expect("write to a string");
    let out = Path::new(&std::env::var("OUT_DIR").expect("OUT_DIR")).join("shipped.rs");
    std::fs::write(out, code).expect("write shipped.rs");
}
