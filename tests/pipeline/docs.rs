//! The repository stands alone: every relative link of its Markdown resolves, every
//! page under docs/ a source names exists (and the section it quotes, when it quotes
//! one, is a heading there), and nothing points to files outside the repository.

use super::repo;
use std::path::{Path, PathBuf};

/// The text files of the repository a reader follows references in.
fn sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if p.is_dir() {
                if !["node_modules", "target"].contains(&name.as_str()) && !name.starts_with('.') {
                    walk(&p, out);
                }
            } else if ["rs", "md", "js", "mjs", "html", "py", "sh", "toml"]
                .iter()
                .any(|x| name.ends_with(&format!(".{x}")))
            {
                out.push(p);
            }
        }
    }
    let root = repo();
    let mut out = vec![
        root.join("README.md"),
        root.join("Cargo.toml"),
        root.join(".ci/run"),
    ];
    for d in [
        "crates",
        "src",
        "tests",
        "datasets-gen",
        "examples",
        "docs",
        "checkpoints",
        ".ci",
    ] {
        walk(&root.join(d), &mut out);
    }
    out.sort();
    out.dedup();
    out
}

/// The headings of a Markdown file, without their `#`s.
fn headings(file: &Path) -> Vec<String> {
    std::fs::read_to_string(file)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|l| l.trim_start_matches('#').trim().to_string())
        .collect()
}

#[test]
fn every_link_and_docs_reference_resolves_inside_the_repository() {
    let root = repo();
    let files = sources();
    assert!(files.len() > 100, "{} files", files.len());
    let mut broken = Vec::new();
    // Spelled in two parts so that this file does not name them itself.
    let outside = [
        format!("{}{}", "SPEC ", "§"),
        format!("{}{}", "../", "shared"),
    ];
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let at = file.strip_prefix(&root).unwrap().display().to_string();
        for o in &outside {
            if text.contains(o.as_str()) {
                broken.push(format!("{at}: names `{o}`, outside the repository"));
            }
        }
        // Markdown links `[text](target)` to files of the repository.
        if at.ends_with(".md") {
            for part in text.split("](").skip(1) {
                let target = part.split(')').next().unwrap_or("");
                let target = target.split('#').next().unwrap_or("");
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                if !file.parent().unwrap().join(target).exists() {
                    broken.push(format!("{at}: link to `{target}`"));
                }
            }
        }
        // A page under docs/ by name, perhaps with a quoted section after a comma.
        for (k, _) in text.match_indices("docs/") {
            let rest = &text[k + 5..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || "-_.".contains(*c))
                .collect();
            let Some(stem) = name
                .strip_suffix(".md")
                .or_else(|| name.find(".md").map(|i| &name[..i]))
            else {
                continue;
            };
            let doc = root.join("docs").join(format!("{stem}.md"));
            if !doc.is_file() {
                broken.push(format!(
                    "{at}: names `docs/{stem}.md`, which does not exist"
                ));
                continue;
            }
            let after = &rest[stem.len() + 3..];
            if let Some(quoted) = after.strip_prefix(", \"") {
                let section = quoted.split('"').next().unwrap_or("");
                if !headings(&doc).iter().any(|h| h == section) {
                    broken.push(format!(
                        "{at}: `docs/{stem}.md` has no section \"{section}\""
                    ));
                }
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
    // The README is the front door; the rest lives in docs/.
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(
        readme.lines().count() <= 200,
        "{} lines",
        readme.lines().count()
    );
}
