//! Embeds the shipped checkpoints (`checkpoints/*` at the workspace root) and examples
//! (`examples/`) so that an installed `idrag` finds them from any directory (see
//! `src/shipped.rs` and `src/examples.rs`).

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
    // Paths relative to this package, and copies in OUT_DIR for the compiler to
    // include: Cargo records both relative to the package or the target directory, so
    // a build cache shared by clones in other folders stays fresh (absolute paths
    // would name the clone that built it).
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    let embedded = out.join("embedded");
    let _ = std::fs::remove_dir_all(&embedded);
    let examples = Path::new("../../examples");
    println!("cargo:rerun-if-changed={}", examples.display());
    let mut all = Vec::new();
    files(examples, &mut all);
    for f in &all {
        let bytes = std::fs::read(f).expect("a readable example file");
        place(
            &embedded
                .join("examples")
                .join(f.strip_prefix(examples).unwrap()),
            &bytes,
        );
    }

    let root = Path::new("../../checkpoints");
    println!("cargo:rerun-if-changed={}", root.display());
    let mut all = Vec::new();
    files(root, &mut all);
    // The CRC-32 of every name, path and byte: it names this build's copy.
    let mut crc = crc32fast::Hasher::new();
    let mut code = String::from(
        "/// (checkpoint, path inside it, bytes) of every shipped checkpoint file.\npub static SHIPPED: &[(&str, &str, &[u8])] = &[\n",
    );
    for f in &all {
        println!("cargo:rerun-if-changed={}", f.display());
        let rel = f.strip_prefix(root).expect("below the root");
        let mut parts = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned());
        let Some(name) = parts.next() else { continue };
        let inner: Vec<String> = parts.collect();
        if inner.is_empty() {
            continue;
        }
        let bytes = std::fs::read(f).expect("a readable checkpoint file");
        crc.update(name.as_bytes());
        crc.update(inner.join("/").as_bytes());
        crc.update(&bytes);
        let copy_at = embedded.join("checkpoints").join(rel);
        place(&copy_at, &bytes);
        writeln!(
            code,
            "    ({name:?}, {:?}, include_bytes!({:?})),",
            inner.join("/"),
            copy_at.display().to_string()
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
    std::fs::write(out.join("shipped.rs"), code).expect("write shipped.rs");
}

/// Writes an embedded file's copy into OUT_DIR (from the bytes already read).
fn place(to: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(to.parent().expect("a file in a folder"))
        .expect("make OUT_DIR folders");
    std::fs::write(to, bytes).expect("write an embedded file into OUT_DIR");
}
