//! `.ci/run` and its build cache (`.ci/cache.sh`): the README's test command is the
//! one CI runs, and the cache rebuilds what changed, never reuses a foreign slot, and
//! falls back to `./target` (saying so on one line) when it cannot be used.

use super::{s, tmp};
use std::path::Path;
use std::process::Command;

/// The README's second command is `.ci/run`'s test command.
#[test]
fn the_readme_s_test_command_is_the_one_ci_runs() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let block = readme.split("```sh\n").nth(1).unwrap();
    let mut commands = block.lines().map(|l| l.split('#').next().unwrap().trim());
    assert_eq!(commands.next(), Some("cargo run --release -- demo"));
    let test = commands.next().unwrap();
    let run = std::fs::read_to_string(".ci/run").unwrap();
    let ci = run
        .lines()
        .find_map(|l| l.strip_prefix("test_command=("))
        .and_then(|l| l.strip_suffix(')'))
        .expect("test_command in .ci/run");
    assert_eq!(test, ci);
}

/// Runs `script` in bash in `repo` with `.ci/cache.sh` sourced; (stdout, stderr).
fn cache(repo: &Path, env: &[(&str, &str)], script: &str) -> (String, String) {
    let lib = super::repo().join(".ci/cache.sh");
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "set -euo pipefail; source '{}'; {script}",
            lib.display()
        ))
        .current_dir(repo)
        .env_remove("CARGO_TARGET_DIR")
        .envs(env.iter().copied())
        .output()
        .expect("bash runs");
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    );
    assert!(o.status.success(), "{script}:\n{out}\n{err}");
    (out, err)
}

fn git(repo: &Path, args: &[&str]) {
    let o = Command::new("git")
        .args(["-c", "user.name=ci", "-c", "user.email=ci@localhost"])
        .args(args)
        .current_dir(repo)
        .output()
        .expect("git runs");
    assert!(o.status.success(), "git {args:?}: {o:?}");
}

fn modified_year(p: &Path) -> u64 {
    let t = std::fs::metadata(p).unwrap().modified().unwrap();
    let secs = t.duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
    1970 + secs / 31_556_952
}

#[test]
fn the_ci_cache_rebuilds_what_changed_and_falls_back_when_it_cannot_be_used() {
    let dir = tmp("ci-cache");
    let repo = dir.join("clone");
    std::fs::create_dir_all(repo.join("src")).unwrap();
    std::fs::write(repo.join("Cargo.lock"), "# lock\n").unwrap();
    std::fs::write(repo.join("src/a.rs"), "fn a() {}\n").unwrap();
    std::fs::write(repo.join("src/b.rs"), "fn b() {}\n").unwrap();
    git(&repo, &["init", "-q"]);
    git(&repo, &["add", "."]);
    git(&repo, &["commit", "-q", "-m", "one"]);
    let root = dir.join("cache");
    let env = [("IDRAG_CI_CACHE", s(&root))];
    let open = "cache_open cargo test; echo \"target=${CARGO_TARGET_DIR:-}\"";

    // Cold: a slot is made and used; nothing is known unchanged yet.
    let (out, _) = cache(&repo, &env, &format!("{open}; cache_built"));
    assert!(out.contains("(0 of 3 files unchanged"), "{out}");
    let target = out.lines().find_map(|l| l.strip_prefix("target=")).unwrap();
    assert!(
        target.starts_with(s(&root)) && target.ends_with("/target"),
        "{out}"
    );

    // Warm, after one file changed: the unchanged files get an old time again (so
    // Cargo reuses what was built from them), the changed one keeps its new time.
    std::fs::write(repo.join("src/b.rs"), "fn b() { let _ = 1; }\n").unwrap();
    git(&repo, &["commit", "-q", "-am", "two"]);
    let (out, _) = cache(&repo, &env, &format!("{open}; cache_built"));
    assert!(out.contains("(2 of 3 files unchanged"), "{out}");
    assert_eq!(modified_year(&repo.join("src/a.rs")), 2001);
    assert!(modified_year(&repo.join("src/b.rs")) > 2020);

    // A dirty tree is never taken for the recorded one.
    std::fs::write(repo.join("src/a.rs"), "fn a() { let _ = 2; }\n").unwrap();
    let (out, _) = cache(&repo, &env, open);
    assert!(out.contains("(0 of 3 files unchanged"), "{out}");
    assert!(modified_year(&repo.join("src/a.rs")) > 2020);
    git(&repo, &["checkout", "-q", "src/a.rs"]);
    cache(&repo, &env, &format!("{open}; cache_built"));

    // A build that did not complete leaves no record: the next run trusts nothing.
    let (out, _) = cache(&repo, &env, open);
    assert!(out.contains("(3 of 3 files unchanged"), "{out}");
    let (out, _) = cache(&repo, &env, open);
    assert!(out.contains("(0 of 3 files unchanged"), "{out}");

    let fallback = |env: &[(&str, &str)], script: &str, why: &str| {
        let (out, _) = cache(&repo, env, script);
        let lines: Vec<&str> = out.lines().filter(|l| l.starts_with("ci:")).collect();
        assert_eq!(lines.len(), 1, "{out}");
        assert!(
            lines[0].contains("build cache not used") && lines[0].contains(why),
            "{out}"
        );
        assert!(out.contains("target=\n"), "{out}");
    };
    // Unwritable: the cache root lies under a regular file.
    std::fs::write(dir.join("file"), "").unwrap();
    let under_file = dir.join("file/cache");
    fallback(
        &[("IDRAG_CI_CACHE", s(&under_file))],
        open,
        "is not writable",
    );
    // Full: less room than a build needs.
    fallback(
        &[
            ("IDRAG_CI_CACHE", s(&root)),
            ("IDRAG_CI_CACHE_COLD_KB", "999999999999"),
            ("IDRAG_CI_CACHE_WARM_KB", "999999999999"),
        ],
        open,
        "MB free",
    );
    // Another toolchain's slot (its key says so): not reused.
    let slot = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.is_dir())
        .unwrap();
    let key = std::fs::read_to_string(slot.join("key")).unwrap();
    std::fs::write(slot.join("key"), "rustc 0.1.0\n").unwrap();
    fallback(&env, open, "another toolchain");
    std::fs::write(slot.join("key"), key).unwrap();
    // Busy: another run holds the slot's lock past the wait.
    fallback(
        &[("IDRAG_CI_CACHE", s(&root)), ("IDRAG_CI_CACHE_WAIT", "1")],
        &format!(
            "flock '{}' sleep 5 >/dev/null 2>&1 & sleep 0.5; {open}",
            s(&slot.join("lock"))
        ),
        "locked by another run",
    );
    // Disabled.
    fallback(&[("IDRAG_CI_CACHE", "off")], open, "IDRAG_CI_CACHE=off");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `.ci/one-build.py` (one build for run, test and pip) on cargo messages written
/// as cargo writes them: a test build that reuses the run build's burn passes; one
/// that built a burn crate into another file (other features), or compiled it
/// where the first had none, fails naming the crate; so does a burn library that
/// `pip install` wrote after the marker.
#[test]
fn the_one_build_check_fails_when_burn_is_compiled_twice() {
    let dir = tmp("one-build");
    std::fs::create_dir_all(&dir).unwrap();
    let artifact = |name: &str, file: &str, fresh: bool| {
        serde_json::json!({
            "reason": "compiler-artifact",
            "package_id": format!("registry+https://github.com/rust-lang/crates.io-index#{name}@0.22.1"),
            "target": {"name": name.replace('-', "_"), "kind": ["lib"]},
            "features": ["std"],
            "filenames": [format!("/t/release/deps/lib{}-{file}.rlib", name.replace('-', "_"))],
            "fresh": fresh,
        })
        .to_string()
    };
    let write = |name: &str, lines: &[String]| {
        let p = dir.join(name);
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
        p
    };
    let run = write(
        "run.json",
        &[
            artifact("burn-core", "aaaa", false),
            artifact("rand", "cccc", false),
        ],
    );
    let check = |test: &Path| {
        Command::new("python3")
            .arg(super::repo().join(".ci/one-build.py"))
            .args(["builds".as_ref(), run.as_os_str(), test.as_os_str()])
            .output()
            .expect("python3 runs")
    };
    let same = write("same.json", &[artifact("burn-core", "aaaa", true)]);
    let o = check(&same);
    assert!(o.status.success(), "{o:?}");
    for (name, lines) in [
        ("other.json", vec![artifact("burn-core", "bbbb", false)]),
        ("cached.json", vec![artifact("burn-core", "bbbb", true)]),
        (
            "new.json",
            vec![
                artifact("burn-core", "aaaa", true),
                artifact("burn-nn", "dddd", false),
            ],
        ),
    ] {
        let o = check(&write(name, &lines));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains("compiled burn_"),
            "{name}: {err}"
        );
    }
    let target = dir.join("target");
    std::fs::create_dir_all(target.join("release/deps")).unwrap();
    let marker = dir.join("before-pip");
    std::fs::write(&marker, "").unwrap();
    let pip = || {
        Command::new("python3")
            .arg(super::repo().join(".ci/one-build.py"))
            .args(["pip".as_ref(), target.as_os_str(), marker.as_os_str()])
            .output()
            .expect("python3 runs")
    };
    assert!(pip().status.success());
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(target.join("release/deps/libburn_core-eeee.rlib"), "").unwrap();
    let o = pip();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("libburn_core-eeee"),
        "{o:?}"
    );
}
