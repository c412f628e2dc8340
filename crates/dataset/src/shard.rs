//! Datasets made in parts: `--shard I/N` generates the I-th of N disjoint, contiguous
//! ranges of shape indices (a job array's task), and [`merge`] joins the parts into
//! the dataset one run would have written, file for file and byte for byte.

use crate::{DatasetError, Manifest, ShapeEntry};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The `index`-th of `count` parts (`0/1` is the whole).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard::WHOLE
    }
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The shape indices of this part of `total`: contiguous, sizes differing by at
    /// most one, the earlier parts the larger.
    pub fn range(self, total: usize) -> Range<usize> {
        let (base, extra) = (total / self.count, total % self.count);
        let start = self.index * base + self.index.min(extra);
        start..start + base + usize::from(self.index < extra)
    }

    pub fn is_whole(self) -> bool {
        self.count == 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("`{text}` is not a part I/N with 0 ≤ I < N (e.g. 0/4)");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// Joins datasets made with `--shard I/N` for every I of one N into `out`: their
/// settings must agree, every part must be there once and complete (an empty part
/// is a part), and each sample file is checked against its content
/// ([`Manifest::verified_file`]). `out` must not hold a dataset; nothing in it is
/// replaced, and a refusal leaves it as it was. The merged manifest records every
/// file's checksum.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<Merged, DatasetError> {
    let invalid = |m: String| DatasetError::Invalid(m);
    let mut loaded: Vec<(PathBuf, Manifest)> = parts
        .iter()
        .map(|p| Manifest::load(p).map(|m| (p.clone(), m)))
        .collect::<Result<_, _>>()?;
    loaded.sort_by_key(|(_, m)| m.shard.map(|s| s.index));
    let Some((first_dir, first)) = loaded.first() else {
        return Err(invalid("merge: no parts given".into()));
    };
    let count = first
        .shard
        .ok_or_else(|| {
            invalid(format!(
                "merge: `{}` is a whole dataset, not a part (one made with a `shard` setting)",
                first_dir.display()
            ))
        })?
        .count;
    for (dir, m) in &loaded {
        let differs = |what: &str| {
            invalid(format!(
                "merge: `{}` and `{}` differ in {what}: they are parts of different runs",
                first_dir.display(),
                dir.display()
            ))
        };
        let Some(s) = m.shard else {
            return Err(invalid(format!(
                "merge: `{}` is a whole dataset, not a part (one made with a `shard` setting)",
                dir.display()
            )));
        };
        if s.count != count {
            return Err(differs("their number of parts"));
        }
        if (m.dim, m.samples_per_shape, m.seed) != (first.dim, first.samples_per_shape, first.seed)
        {
            return Err(differs("dimension, samples per shape or seed"));
        }
        if m.command != first.command
            || m.added_by != first.added_by
            || m.family != first.family
            || m.model != first.model
            || m.total != first.total
        {
            return Err(differs("the command that made them"));
        }
    }
    // A shape listed in two parts (or twice in one): a manifest that was edited or
    // copied, which no rerun of gen mends.
    let mut seen: std::collections::HashMap<&str, &Path> = std::collections::HashMap::new();
    for (dir, m) in &loaded {
        for e in &m.shapes {
            if let Some(other) = seen.insert(&e.name, dir) {
                return Err(invalid(format!(
                    "merge: the shape `{}` is listed in `{}` and in `{}`: each shape belongs to one part, so one of the manifests was edited or copied; remake that part with its gen command into a new directory",
                    e.name,
                    other.display(),
                    dir.display()
                )));
            }
        }
    }
    // gen records a checksum for every file; a part without them (an edited
    // manifest, an older idrag) is checked by content alone, and the merge says so.
    let notes: Vec<String> = loaded
        .iter()
        .filter_map(|(dir, m)| {
            let unsummed = m.shapes.iter().filter(|e| e.crc32.is_none()).count();
            (unsummed > 0).then(|| {
                format!(
                    "`{}` lists no checksum for {unsummed} of its {} shapes (gen records one for each: was the manifest edited?); their files were checked by their content only",
                    dir.display(),
                    m.shapes.len()
                )
            })
        })
        .collect();
    for (k, (dir, m)) in loaded.iter().enumerate() {
        let s = m.shard.expect("checked above");
        if s.index != k {
            let missing = (0..count)
                .filter(|i| {
                    !loaded
                        .iter()
                        .any(|(_, m)| m.shard.is_some_and(|s| s.index == *i))
                })
                .map(|i| format!("{i}/{count}"))
                .collect::<Vec<_>>();
            return Err(invalid(if missing.is_empty() {
                format!("merge: part {s} is given twice (`{}`)", dir.display())
            } else {
                format!("merge: part {} is missing", missing.join(", "))
            }));
        }
        if let Some(total) = m.total {
            let want = s.range(total).len();
            if m.shapes.len() > want {
                return Err(invalid(format!(
                    "merge: `{}` (part {s}) lists {} shapes, more than its {want}: its manifest was edited; remake the part with its gen command",
                    dir.display(),
                    m.shapes.len()
                )));
            }
            if m.shapes.len() != want {
                return Err(invalid(format!(
                    "merge: `{}` (part {s}) holds {} of its {want} shapes: finish it first (rerun its gen command)",
                    dir.display(),
                    m.shapes.len()
                )));
            }
        }
    }
    if loaded.len() != count {
        return Err(invalid(format!(
            "merge: {} of {count} parts given",
            loaded.len()
        )));
    }
    if out.join("manifest.json").exists() {
        return Err(DatasetError::Manifest {
            path: out.join("manifest.json"),
            message: "already holds a dataset; merge into a new directory".into(),
        });
    }
    let mut merged = Manifest::new(
        first.dim,
        first.samples_per_shape,
        first.seed,
        &first.command,
    );
    merged.family = first.family.clone();
    merged.added_by = first.added_by.clone();
    merged.model = first.model.clone();
    // Every file is read and checked against its content before one is written, and
    // none may clash with a different file in `out`: a refusal leaves `out` as it was.
    let mut files = Vec::new();
    for (dir, m) in &loaded {
        for e in &m.shapes {
            let sum = m.verified_file(dir, e)?;
            let to = out.join(&e.file);
            // Left by an interrupted merge of these parts, or someone else's file.
            let there = to.exists();
            if there && idrag_files::file_checksum(&to).ok() != Some(sum) {
                return Err(invalid(format!(
                    "merge: `{}` exists and is not the part's file; merge into a new directory",
                    to.display()
                )));
            }
            merged.shapes.push(ShapeEntry {
                crc32: Some(sum),
                ..e.clone()
            });
            if !there {
                files.push((dir.join(&e.file), to, sum));
            }
        }
    }
    // The copies go to a staging directory in `out` (swept if this process dies),
    // then are renamed into place, the manifest last.
    std::fs::create_dir_all(out).map_err(|e| DatasetError::io(out, e))?;
    let staging = out.join(format!(
        ".merge{}{}",
        idrag_files::TEMP_MARK,
        std::process::id()
    ));
    let staged = (|| {
        std::fs::create_dir_all(&staging).map_err(|e| DatasetError::io(&staging, e))?;
        for (from, to, sum) in &files {
            let bytes = idrag_files::read_file(from).map_err(|e| DatasetError::io(from, e))?;
            if idrag_files::checksum(&bytes) != *sum {
                return Err(invalid(format!(
                    "merge: `{}` changed while the parts were merged",
                    from.display()
                )));
            }
            let name = to.file_name().expect("a plain file name");
            idrag_files::write_new(&staging.join(name), &bytes)
                .map_err(|e| DatasetError::io(to, e))?;
        }
        Ok(())
    })();
    let placed = staged.and_then(|()| {
        for (_, to, _) in &files {
            let name = to.file_name().expect("a plain file name");
            std::fs::rename(staging.join(name), to).map_err(|e| DatasetError::io(to, e))?;
        }
        merged.save(out)
    });
    let _ = std::fs::remove_dir_all(&staging);
    placed?;
    Ok(Merged {
        manifest: merged,
        notes,
    })
}

/// A merged dataset's manifest, and what the merge noticed on the way.
#[derive(Debug)]
pub struct Merged {
    pub manifest: Manifest,
    pub notes: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_cover_the_indices_once() {
        for total in [0, 1, 5, 7, 160] {
            for count in 1..=6 {
                let mut seen = Vec::new();
                for index in 0..count {
                    seen.extend(Shard { index, count }.range(total));
                }
                assert_eq!(seen, (0..total).collect::<Vec<_>>(), "{total} in {count}");
            }
        }
        assert_eq!(
            "1/4".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 4 }
        );
        for bad in ["4/4", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().unwrap_err().contains(bad), "{bad}");
        }
    }
}
