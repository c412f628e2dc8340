//! The Python package (`python/`, the extension built from `crates/python`): its
//! pytest suite, run against the `idrag` binary of this build, and the feature check
//! that lets `pip install ./python` reuse the workspace's build instead of compiling
//! burn a second time.

use super::repo;
use std::collections::BTreeMap;
use std::process::Command;

/// Whether the installed package can be tested here; under `.ci/run`
/// (IDRAG_REQUIRE_PYTHON), which installs it with `pip install ./python`, it must.
fn python_ready() -> bool {
    let ready = Command::new("python3")
        .args(["-c", "import idrag, pytest, trimesh"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ready {
        assert!(
            std::env::var_os("IDRAG_REQUIRE_PYTHON").is_none(),
            "the Python tests need the package (`pip install ./python`), pytest and trimesh"
        );
        eprintln!("skipped: no idrag Python package (pip install ./python pytest trimesh)");
    }
    ready
}

#[test]
fn the_python_package_passes_its_tests() {
    if !python_ready() {
        return;
    }
    let o = Command::new("python3")
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .env("IDRAG_BIN", env!("CARGO_BIN_EXE_idrag"))
        .current_dir(repo())
        .output()
        .expect("python3 runs");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "pytest failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{}", out.lines().last().unwrap_or(""));
}

/// Each package's features as `cargo tree` resolves them for `args`.
fn features(args: &[&str]) -> BTreeMap<String, String> {
    let cargo = std::env::var("CARGO").unwrap_or("cargo".into());
    let o = Command::new(cargo)
        .args(["tree", "--locked", "--offline", "--prefix", "none"])
        .args(["--format", "{p}|{f}"])
        .args(args)
        .current_dir(repo())
        .output()
        .expect("cargo runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            let (package, features) = l.trim_end_matches(" (*)").split_once('|')?;
            // `name vX.Y.Z (path)` → `name vX.Y.Z`.
            let id: Vec<&str> = package.split(' ').take(2).collect();
            Some((id.join(" "), features.to_string()))
        })
        .collect()
}

/// maturin builds the extension alone; a dependency it shares with the workspace's
/// test build is reused only when its features are the same there.
#[test]
fn the_extension_shares_the_workspace_build() {
    let workspace = features(&["--workspace", "-e", "normal,build,dev"]);
    let extension = features(&["-p", "idrag-python", "-e", "normal,build"]);
    let differ: Vec<String> = extension
        .iter()
        .filter_map(|(p, f)| {
            let w = workspace.get(p)?;
            (w != f).then(|| format!("{p}: workspace [{w}], extension [{f}]"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "give crates/python/Cargo.toml the workspace's features:\n{}",
        differ.join("\n")
    );
}
