//! Crash-safe file writes, the one mechanism every PonNet writer uses (weights, checkpoints,
//! metrics, caches, reports): [`write_atomic`] writes a temporary sibling
//! (`.NAME.tmp-PID`), syncs it and renames it over the target, so a crash leaves the old
//! file or the new one, never half of one; [`remove_stale_temps`] clears what a killed
//! process left; [`append_line`] and [`read_record_lines`] keep a record log whose
//! complete lines survive a crash.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};

/// An I/O failure on a named file or folder.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct FileError {
    /// The file or folder.
    pub path: PathBuf,
    /// What the system said.
    #[source]
    pub source: std::io::Error,
}

impl FileError {
    /// The failure `source` on `path`.
    pub fn new(path: &Path, source: std::io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Creates `dir` and its parents (nothing when they exist); the error names the folder.
pub fn create_dir_all(dir: &Path) -> Result<(), FileError> {
    std::fs::create_dir_all(dir).map_err(|e| FileError::new(dir, e))
}

/// The temporary sibling [`write_atomic`] writes before the rename: `.NAME.tmp-PID`.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Runs `write` on [`temp_path`]`(path)`, syncs it, renames it over `path` and syncs the
/// folder (created if missing). On any error the temporary file is removed and `path` is
/// untouched; `io` turns an I/O failure on a named file into the caller's error type.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(&Path, std::io::Error) -> E,
) -> Result<(), E> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let tmp = temp_path(path);
    // The data reaches the disk before the rename, and the rename before we return.
    let sync = |p: &Path| {
        std::fs::File::open(p)
            .and_then(|f| f.sync_all())
            .map_err(|e| io(p, e))
    };
    let done = write(&tmp)
        .and_then(|()| sync(&tmp))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io(path, e)))
        .and_then(|()| sync(dir));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Writes `bytes` to `path` with [`write_atomic`].
pub fn write_bytes_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), FileError> {
    write_atomic(
        path,
        |tmp| std::fs::write(tmp, bytes.as_ref()).map_err(|e| FileError::new(tmp, e)),
        FileError::new,
    )
}

/// Appends `line` and a newline to `path` (created if missing) and syncs it to disk: a
/// record log whose complete lines survive a crash (see [`cut_torn_tail`] for the rest).
pub fn append_line(path: &Path, line: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let mut bytes = line.to_vec();
    bytes.push(b'\n');
    file.write_all(&bytes)?;
    file.sync_data()
}

/// Cuts a line-oriented file back to its last complete line (what a writer killed in the
/// middle of a line leaves); returns whether anything was cut.
pub fn cut_torn_tail(path: &Path) -> std::io::Result<bool> {
    let bytes = std::fs::read(path)?;
    let keep = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    if keep == bytes.len() {
        return Ok(false);
    }
    let file = std::fs::OpenOptions::new().write(true).open(path)?;
    file.set_len(keep as u64)?;
    file.sync_all()?;
    Ok(true)
}

/// What [`read_record_lines`] does with a torn last line (a writer killed in the middle of it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TornTail {
    /// Cut it off the file: for the log's own writer, which appends next.
    Cut,
    /// Skip it and leave the file alone: for a reader of a log another process may be
    /// writing.
    Skip,
}

/// The complete lines of a record log, as [`append_line`] writes them.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct RecordLines {
    /// Each non-blank complete line with its 1-based line number in the file, in order.
    pub lines: Vec<(usize, String)>,
    /// Whether the file ended in a torn line (cut off or skipped, as asked).
    pub torn: bool,
}

/// Reads the record log `path` (missing: no lines), handling a torn last line as `torn`
/// says; the error names the file.
pub fn read_record_lines(path: &Path, torn: TornTail) -> Result<RecordLines, FileError> {
    if !path.exists() {
        return Ok(RecordLines::default());
    }
    let err = |e| FileError::new(path, e);
    let cut = match torn {
        TornTail::Cut => cut_torn_tail(path).map_err(err)?,
        TornTail::Skip => false,
    };
    let text = std::fs::read_to_string(path).map_err(err)?;
    let complete = text.rfind('\n').map_or("", |end| &text[..end]);
    let lines = complete
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.to_string()))
        .collect();
    Ok(RecordLines {
        lines,
        torn: cut || !(text.is_empty() || text.ends_with('\n')),
    })
}

/// Removes the temporary files [`write_atomic`] leaves when its process is killed
/// (`.NAME.tmp-PID`) from `dir`. Only for a folder the caller holds the lock of: another
/// live writer's temporary file would go too.
pub fn remove_stale_temps(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') && name.contains(".tmp-") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appended_lines_survive_and_a_torn_tail_is_cut() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        append_line(&path, b"one").unwrap();
        append_line(&path, b"two").unwrap();
        assert!(!cut_torn_tail(&path).unwrap());
        std::fs::write(&path, b"one\ntwo\nthr").unwrap();
        assert!(cut_torn_tail(&path).unwrap());
        assert_eq!(std::fs::read(&path).unwrap(), b"one\ntwo\n");
    }

    #[test]
    fn record_lines_are_numbered_and_a_torn_tail_is_cut_or_skipped_as_asked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let none = read_record_lines(&path, TornTail::Cut).unwrap();
        assert_eq!(none, RecordLines::default());
        std::fs::write(&path, b"one\n\nthree\nfou").unwrap();
        let want = vec![(1, "one".to_string()), (3, "three".to_string())];
        let skipped = read_record_lines(&path, TornTail::Skip).unwrap();
        assert_eq!((&skipped.lines, skipped.torn), (&want, true));
        assert_eq!(std::fs::read(&path).unwrap(), b"one\n\nthree\nfou");
        let cut = read_record_lines(&path, TornTail::Cut).unwrap();
        assert_eq!((&cut.lines, cut.torn), (&want, true));
        assert_eq!(std::fs::read(&path).unwrap(), b"one\n\nthree\n");
        let whole = read_record_lines(&path, TornTail::Skip).unwrap();
        assert_eq!((&whole.lines, whole.torn), (&want, false));
        std::fs::write(&path, b"torn").unwrap();
        let only = read_record_lines(&path, TornTail::Skip).unwrap();
        assert!(only.lines.is_empty() && only.torn);
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_bytes_atomic(&path, "old").unwrap();
        let full = || std::io::Error::other("disk full");
        let err = write_atomic(
            &path,
            |tmp| {
                std::fs::write(tmp, "half").unwrap();
                Err(FileError::new(tmp, full()))
            },
            FileError::new,
        )
        .unwrap_err();
        assert_eq!(err.path, temp_path(&path));
        assert!(err.to_string().ends_with(": disk full"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert!(!temp_path(&path).exists());
        write_bytes_atomic(&path, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
    }

    #[test]
    fn stale_temporaries_are_removed_and_other_files_kept() {
        let dir = tempfile::tempdir().unwrap();
        let keep = dir.path().join("best.safetensors");
        std::fs::write(&keep, "w").unwrap();
        let stale = dir.path().join(".best.safetensors.tmp-123");
        std::fs::write(&stale, "half").unwrap();
        remove_stale_temps(dir.path());
        assert!(keep.exists());
        assert!(!stale.exists());
    }
}
