//! Files written so that a crash never leaves a half-written one: temp file, fsync, rename.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

/// A file could not be read, written or placed, or will not be writable. (The I/O error is part of the message,
/// not a `source`, so that an error chain prints it once.)
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// A file step (creating a directory, reading, writing, syncing, renaming) failed: `what`
    /// names the step and the path.
    #[error("{what}: {error}")]
    Io {
        /// The step and its path, e.g. `writing out/summary.json`.
        what: String,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The path names a directory.
    #[error("{} is a directory, not a file", .0.display())]
    IsDirectory(PathBuf),
    /// The nearest existing ancestor of the path is not a directory.
    #[error("cannot write {}: {} is not a directory", .path.display(), .dir.display())]
    NotUnderDirectory {
        /// The path asked for.
        path: PathBuf,
        /// Its nearest existing ancestor.
        dir: PathBuf,
    },
    /// The value does not encode as JSON.
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// `result`'s error as [`FileError::Io`] for the step `what` (built only on an error).
pub fn step<T>(result: std::io::Result<T>, what: impl FnOnce() -> String) -> Result<T, FileError> {
    result.map_err(|error| FileError::Io {
        what: what(),
        error,
    })
}

/// Temporary files of [`write_atomic`] are named `.rlfc-NAME.XXXXXX.tmp`: a process killed
/// between their creation and the rename leaves one, which [`remove_stale_temps`] removes.
const TEMP_PREFIX: &str = ".rlfc-";
const TEMP_SUFFIX: &str = ".tmp";

/// Removes the temporary files [`write_atomic`] left in `dir` (not below it) when a process was
/// killed half way through a write; returns how many. Call it where one writer owns `dir` (a
/// run directory at the start of a run). A missing `dir` holds none.
pub fn remove_stale_temps(dir: &Path) -> std::io::Result<usize> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(TEMP_PREFIX)
            && name.ends_with(TEMP_SUFFIX)
            && entry.file_type()?.is_file()
        {
            fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory is written,
/// flushed to disk and renamed over `path`. Readers see the old file or the new one, never a
/// mixture. Creates the parent directory if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    step(fs::create_dir_all(dir), || {
        format!("creating directory {}", dir.display())
    })?;
    let name = path
        .file_name()
        .map_or("file".into(), |n| n.to_string_lossy());
    let mut tmp = step(
        tempfile::Builder::new()
            .prefix(&format!("{TEMP_PREFIX}{name}."))
            .suffix(TEMP_SUFFIX)
            .tempfile_in(dir),
        || format!("creating a temporary file in {}", dir.display()),
    )?;
    step(tmp.write_all(bytes), || {
        format!("writing {}", path.display())
    })?;
    step(tmp.as_file().sync_all(), || {
        format!("syncing {}", path.display())
    })?;
    step(tmp.persist(path).map_err(|e| e.error), || {
        format!("renaming into {}", path.display())
    })?;
    Ok(())
}

/// Checks, before the work that produces it, that a file can be written at `path`: it is not
/// a directory, and its nearest existing ancestor is a directory that takes a new file (tried
/// with a temporary file, removed again). Creates nothing that stays.
pub fn check_writable(path: &Path) -> Result<(), FileError> {
    if path.is_dir() {
        return Err(FileError::IsDirectory(path.to_path_buf()));
    }
    let mut dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    while !dir.exists() {
        dir = match dir.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
    }
    if !dir.is_dir() {
        return Err(FileError::NotUnderDirectory {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
        });
    }
    step(
        tempfile::Builder::new()
            .prefix(".rlfc-check")
            .tempfile_in(dir)
            .map(drop),
        || {
            format!(
                "cannot write {}: {} is not writable",
                path.display(),
                dir.display()
            )
        },
    )
}

/// Writes `value` as pretty JSON (with a trailing newline) to `path` atomically.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), FileError> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_the_whole_file_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("file.txt");
        write_atomic(&path, b"first version, longer").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        let entries: Vec<_> = fs::read_dir(path.parent().unwrap()).unwrap().collect();
        assert_eq!(entries.len(), 1, "only the target file remains");
    }

    #[test]
    fn stale_temp_files_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let keep = dir.path().join("state.bin");
        write_atomic(&keep, b"state").unwrap();
        // What a write killed before its rename leaves behind.
        let stale = dir.path().join(".rlfc-state.bin.a1B2c3.tmp");
        fs::write(&stale, b"half").unwrap();
        let other = dir.path().join("notes.tmp");
        fs::write(&other, b"a user's file").unwrap();
        assert_eq!(remove_stale_temps(dir.path()).unwrap(), 1);
        assert!(!stale.exists());
        assert!(keep.exists() && other.exists());
        assert_eq!(remove_stale_temps(&dir.path().join("missing")).unwrap(), 0);
    }

    #[test]
    fn check_writable_refuses_directories_and_unwritable_places_and_creates_nothing() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_writable(dir.path()).is_err(), "a directory");
        let file = dir.path().join("file");
        fs::write(&file, b"x").unwrap();
        assert!(check_writable(&file.join("below")).is_err(), "under a file");
        assert!(check_writable(&dir.path().join("new").join("out.json")).is_ok());
        let entries: Vec<_> = fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(entries.len(), 1, "the check left nothing behind");
    }
}
