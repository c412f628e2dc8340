//! Files written whole or not at all, only where a regular file may go, and checked
//! when read back.
//!
//! Every file the toolkit writes goes through [`write_atomic`]: the bytes go to a
//! temporary file beside the target, which is then renamed over it, so a reader never
//! sees half a file. Before that, the target is resolved: a symbolic link is followed
//! to the file it names (the link stays a link), and anything that is not a regular
//! file (a directory, a device such as `/dev/null`, a pipe) is refused, since a rename
//! would replace it by a regular file. [`same_file`] lets a command refuse an output
//! that is one of its inputs, and [`checksum`] / [`file_checksum`] (CRC-32) let
//! checkpoints and datasets notice a corrupted file.
//!
//! Files a command owns (a training run's) are written with [`write_new`], which
//! replaces a link at the path instead of writing through it. Inputs are read with
//! [`read_file`] / [`read_text`], which refuse anything but a regular file: a pipe
//! would block the reader for ever. Temporary files carry the [`TEMP_MARK`] and
//! the writer's process id, so [`sweep_temporaries`] can remove those whose writer is
//! gone (killed, or stopped by a full disk) at the next run in that directory.

use std::io::{Error, ErrorKind, Write};
use std::path::{Path, PathBuf};

/// Writes `bytes` to a temporary file beside `path` (or the file a link at `path`
/// names), then renames it into place. Refuses targets that are not regular files.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    replace_with(&writable_target(path)?, bytes)
}

/// Writes `bytes` to `path` as a new regular file: a link at `path` is replaced, never
/// written through; a directory there is refused.
pub fn write_new(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir()) {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!(
                "`{}` is a directory; refusing to replace it",
                path.display()
            ),
        ));
    }
    replace_with(path, bytes)
}

/// What names a temporary file: `.NAME` + this + the writer's process id.
pub const TEMP_MARK: &str = ".tmp";

/// A temporary file beside `target`, filled with `bytes` and renamed onto it; removed
/// on every error.
fn replace_with(target: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    sweep_once(dir);
    let tmp = dir.join(format!(".{name}{TEMP_MARK}{}", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, target)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Whether files can be made in `dir`: a temporary file made and removed (a
/// directory's mode bits do not tell, e.g. for root or on a read-only mount).
pub fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".probe{TEMP_MARK}{}", std::process::id()));
    std::fs::File::create(&probe)?;
    std::fs::remove_file(&probe)
}

/// Removes the temporary files (and staging directories) in `dir` ([`TEMP_MARK`])
/// whose writing process is no longer running; returns how many. Errors (an unreadable directory) remove nothing.
pub fn sweep_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(pid) = temp_writer(&name) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        // A staging directory (`.bundle.tmpPID`) or a file; never through a link.
        let gone = match e.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(e.path()).is_ok(),
            Ok(t) if t.is_file() => std::fs::remove_file(e.path()).is_ok(),
            _ => false,
        };
        removed += gone as usize;
    }
    removed
}

/// Locks `m` whether or not a thread panicked while holding it. Every user of this
/// idiom keeps its data consistent across a panic (each update is one assignment,
/// or a list that a half-done push leaves valid), so going on is right where failing
/// every later caller is not.
pub fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A lock file holding its owner's process id and start time, so that two processes
/// never own one directory (two trainers never write one run). It is removed when
/// dropped; a lock whose process is gone (killed, or half-written by one killed at
/// once) is taken over, and so is one whose id now belongs to a process that started
/// later (the id was reused). Anything at the path that is not a regular file (a
/// pipe, which would block a reader, or a directory) is refused, not touched.
#[derive(Debug)]
pub struct LockFile(PathBuf);

/// Why a [`LockFile`] could not be taken.
#[derive(Debug)]
pub enum LockError {
    /// A running process holds it.
    Held {
        pid: u32,
    },
    /// Another process took it at the same moment this one took it over.
    Raced,
    /// Something other than a lock file is at the path (`kind`: "a directory", …).
    NotAFile {
        kind: &'static str,
    },
    Io(std::io::Error),
}

/// The holder a lock file names: `PID START` (START: its start time in clock ticks
/// since boot, `/proc/PID/stat`'s field 22), or `PID` alone (older locks).
fn lock_holder(text: &str) -> Option<(u32, Option<u64>)> {
    let mut words = text.split_whitespace();
    let pid = words.next()?.parse().ok()?;
    Some((pid, words.next().and_then(|w| w.parse().ok())))
}

/// A process's start time, in clock ticks since boot (Linux; `None` elsewhere or
/// when it is gone).
fn process_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after = &stat[stat.rfind(')')? + 1..];
    after.split_whitespace().nth(19)?.parse().ok()
}

impl LockFile {
    /// Takes the lock at `path`.
    pub fn take(path: &Path) -> Result<LockFile, LockError> {
        for _ in 0..2 {
            let created = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path);
            match created {
                Ok(mut f) => {
                    use std::io::Write;
                    let me = std::process::id();
                    let start = process_start(me)
                        .map(|s| format!(" {s}"))
                        .unwrap_or_default();
                    write!(f, "{me}{start}").map_err(LockError::Io)?;
                    return Ok(LockFile(path.into()));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    // Read only a regular file: a pipe would block the read forever.
                    let meta = std::fs::symlink_metadata(path).map_err(LockError::Io)?;
                    if !meta.is_file() {
                        return Err(LockError::NotAFile {
                            kind: if meta.is_dir() {
                                "a directory"
                            } else if meta.file_type().is_symlink() {
                                "a symbolic link"
                            } else {
                                "a pipe, device or socket"
                            },
                        });
                    }
                    let holder = std::fs::read_to_string(path).ok();
                    match holder.as_deref().and_then(lock_holder) {
                        Some((pid, start))
                            if process_alive(pid)
                                && (start.is_none() || start == process_start(pid)) =>
                        {
                            return Err(LockError::Held { pid });
                        }
                        _ => {
                            let _ = std::fs::remove_file(path);
                        }
                    }
                }
                Err(e) => return Err(LockError::Io(e)),
            }
        }
        Err(LockError::Raced)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for LockFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// [`sweep_temporaries`] the first time this process writes into `dir`.
fn sweep_once(dir: &Path) {
    use std::sync::Mutex;
    static SWEPT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut swept = lock(&SWEPT);
    if !swept.contains(&dir) {
        sweep_temporaries(&dir);
        swept.push(dir);
    }
}

/// The writer's process id, if `name` is a temporary file's.
fn temp_writer(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    let at = name.rfind(TEMP_MARK)?;
    name[at + TEMP_MARK.len()..].parse().ok()
}

/// Whether a process with this id runs (on Linux, `/proc/PID`; elsewhere, assumed).
pub fn process_alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

/// Refuses a path that is not a regular file (after links): a pipe or a device would
/// block or never end, and a directory is not a file.
pub fn regular_file(path: &Path) -> std::io::Result<()> {
    let m = std::fs::metadata(path)?;
    if m.is_file() {
        return Ok(());
    }
    let kind = if m.is_dir() {
        "a directory"
    } else {
        "a pipe, device or socket"
    };
    Err(Error::new(
        ErrorKind::InvalidInput,
        format!("`{}` is {kind}, not a regular file", path.display()),
    ))
}

/// The bytes of a regular file ([`regular_file`]).
pub fn read_file(path: &Path) -> std::io::Result<Vec<u8>> {
    regular_file(path)?;
    std::fs::read(path)
}

/// The text of a regular file ([`regular_file`]).
pub fn read_text(path: &Path) -> std::io::Result<String> {
    regular_file(path)?;
    std::fs::read_to_string(path)
}

/// Where a write to `path` lands: `path` itself, or the end of its chain of links;
/// an error when that exists and is not a regular file.
pub fn writable_target(path: &Path) -> std::io::Result<PathBuf> {
    let mut target = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&target) {
            Err(e) if e.kind() == ErrorKind::NotFound => return Ok(target),
            Err(e) => return Err(e),
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&target)?;
                target = match target.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            Ok(m) if m.is_file() => return Ok(target),
            Ok(m) => {
                let kind = if m.is_dir() {
                    "a directory"
                } else {
                    "a device, pipe or socket"
                };
                return Err(Error::new(
                    ErrorKind::InvalidInput,
                    format!(
                        "`{}` is {kind}, not a regular file; refusing to replace it",
                        target.display()
                    ),
                ));
            }
        }
    }
    Err(Error::new(
        ErrorKind::InvalidInput,
        format!("`{}`: too many levels of symbolic links", path.display()),
    ))
}

/// Whether `a` and `b` name the same existing file (through links, `..`, hard links).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// CRC-32 (IEEE, as zlib and Python's `zlib.crc32`) of some bytes.
pub fn checksum(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// [`checksum`] of a file's contents.
pub fn file_checksum(path: &Path) -> std::io::Result<u32> {
    Ok(checksum(&read_file(path)?))
}

/// Whether `name` is a plain file name (no directory part, not `.` or `..`), so that
/// a pointer read from a file can only name a file beside it.
pub fn is_plain_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(std::path::Component::Normal(_)), None)
    ) && !name.contains('/')
        && !name.contains('\\')
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_lock_is_held_while_its_process_runs_and_taken_over_after() {
        let dir = std::env::temp_dir().join(format!("idrag-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("train.lock");
        let held = LockFile::take(&path).unwrap();
        let written = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            lock_holder(&written),
            Some((std::process::id(), process_start(std::process::id())))
        );
        assert!(
            matches!(LockFile::take(&path), Err(LockError::Held { pid }) if pid == std::process::id())
        );
        drop(held);
        assert!(!path.exists(), "a dropped lock is removed");
        // A lock of a process that is gone (no pid is this large) is taken over.
        std::fs::write(&path, "4294967295").unwrap();
        let taken = LockFile::take(&path).unwrap();
        assert_eq!(taken.path(), path);
        drop(taken);
        // A running process whose id the lock names, but which started at another
        // time, is not the holder (the id was reused): the lock is taken over.
        if let Some(start) = process_start(std::process::id()) {
            std::fs::write(&path, format!("{} {}", std::process::id(), start + 1)).unwrap();
            let taken = LockFile::take(&path).unwrap();
            drop(taken);
            // The same id and start time: held.
            std::fs::write(&path, format!("{} {start}", std::process::id())).unwrap();
            assert!(matches!(LockFile::take(&path), Err(LockError::Held { .. })));
            std::fs::remove_file(&path).unwrap();
        }
        // A directory or a pipe at the lock's path is refused as what it is, and left.
        std::fs::create_dir(&path).unwrap();
        assert!(matches!(
            LockFile::take(&path),
            Err(LockError::NotAFile {
                kind: "a directory"
            })
        ));
        assert!(path.is_dir());
        std::fs::remove_dir(&path).unwrap();
        if std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .is_ok_and(|s| s.success())
        {
            assert!(matches!(
                LockFile::take(&path),
                Err(LockError::NotAFile {
                    kind: "a pipe, device or socket"
                })
            ));
            std::fs::remove_file(&path).unwrap();
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("idrag-write-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn temporaries_of_gone_writers_are_swept_and_pipes_refused() {
        let d = scratch("sweep");
        // A pid far above any Linux pid_max is never running.
        let stale = d.join(".out.obj.tmp4000000000");
        let live = d.join(format!(".other.obj.tmp{}", std::process::id()));
        std::fs::write(&stale, b"x").unwrap();
        std::fs::write(&live, b"x").unwrap();
        std::fs::write(d.join("keep.tmp123"), b"x").unwrap();
        write_atomic(&d.join("out.obj"), b"mesh").unwrap();
        assert!(!stale.exists(), "a dead writer's temporary is swept");
        assert!(live.exists() && d.join("keep.tmp123").exists());
        assert!(
            read_text(&d)
                .unwrap_err()
                .to_string()
                .contains("a directory")
        );
        #[cfg(unix)]
        {
            let link = d.join("link.json");
            std::os::unix::fs::symlink("out.obj", &link).unwrap();
            write_new(&link, b"new").unwrap();
            assert_eq!(std::fs::read(d.join("out.obj")).unwrap(), b"mesh");
            assert!(
                !std::fs::symlink_metadata(&link)
                    .unwrap()
                    .file_type()
                    .is_symlink()
            );
            let fifo = d.join("fifo");
            let made = std::process::Command::new("mkfifo").arg(&fifo).status();
            if made.is_ok_and(|s| s.success()) {
                let e = read_file(&fifo).unwrap_err().to_string();
                assert!(e.contains("not a regular file"), "{e}");
            }
        }
    }

    #[test]
    fn writes_replace_regular_files_and_follow_links() {
        let d = scratch("links");
        let real = d.join("real.txt");
        write_atomic(&real, b"one").unwrap();
        write_atomic(&real, b"two").unwrap();
        assert_eq!(std::fs::read(&real).unwrap(), b"two");
        #[cfg(unix)]
        {
            let link = d.join("link.txt");
            std::os::unix::fs::symlink("real.txt", &link).unwrap();
            write_atomic(&link, b"three").unwrap();
            assert!(
                std::fs::symlink_metadata(&link)
                    .unwrap()
                    .file_type()
                    .is_symlink()
            );
            assert_eq!(std::fs::read(&real).unwrap(), b"three");
            assert!(same_file(&link, &real));
            // A dangling link gets its target created.
            let dangling = d.join("dangling.txt");
            std::os::unix::fs::symlink("new.txt", &dangling).unwrap();
            write_atomic(&dangling, b"four").unwrap();
            assert_eq!(std::fs::read(d.join("new.txt")).unwrap(), b"four");
        }
        assert!(!same_file(&real, &d.join("missing")));
    }

    #[test]
    fn directories_and_special_files_are_refused() {
        let d = scratch("special");
        let e = write_atomic(&d, b"x").unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        #[cfg(unix)]
        {
            // A pipe stands for any special file (creating a device needs root).
            let fifo = d.join("fifo");
            let ok = std::process::Command::new("mkfifo").arg(&fifo).status();
            if ok.is_ok_and(|s| s.success()) {
                let e = write_atomic(&fifo, b"x").unwrap_err();
                assert!(e.to_string().contains("device, pipe or socket"), "{e}");
                assert!(!std::fs::symlink_metadata(&fifo).unwrap().is_file());
            }
        }
    }

    #[test]
    fn checksums_and_plain_names() {
        // The CRC-32 check value of "123456789".
        assert_eq!(checksum(b"123456789"), 0xCBF4_3926);
        for good in ["epoch-000010", "table_0001.npz"] {
            assert!(is_plain_name(good), "{good}");
        }
        for bad in ["", ".", "..", "/etc", "../x.npz", "a/b", "a\\b"] {
            assert!(!is_plain_name(bad), "{bad}");
        }
    }
}
