//! Atomic file writes: a temporary file in the same folder, fsync, rename, fsync the folder.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::error::{IoError, Result};

/// Name prefix of this program's temporary files and folders.
pub const TEMP_PREFIX: &str = ".plf-tmp-";

/// Age after which a temporary file or folder of this program (name starting with
/// [`TEMP_PREFIX`], not modified since) is taken as left by a killed writer and removed at the
/// next write into the same folder: one hour.
pub const STALE_TEMP_AGE: Duration = Duration::from_secs(3600);

/// The folder a path is written in (`.` for a bare file name).
pub(crate) fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Remove this program's temporary files and folders in `dir` older than [`STALE_TEMP_AGE`]
/// (only ours, by name prefix and age; errors are ignored: this is housekeeping).
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let now = SystemTime::now();
    for e in entries.flatten() {
        let name = e.file_name();
        if !name.to_string_lossy().starts_with(TEMP_PREFIX) {
            continue;
        }
        let Ok(m) = e.metadata() else { continue };
        let old = m
            .modified()
            .ok()
            .and_then(|t| now.duration_since(t).ok())
            .is_some_and(|age| age > STALE_TEMP_AGE);
        if !old {
            continue;
        }
        let _ = if m.is_dir() {
            std::fs::remove_dir_all(e.path())
        } else {
            std::fs::remove_file(e.path())
        };
    }
}

/// Permissions of a new file: read and write for all, less the process's umask (applied by the
/// system at creation), as for any file a program creates.
fn new_file_permissions() -> std::fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    std::fs::Permissions::from_mode(0o666)
}

/// Check that the folder `path` would be written in exists, naming the user's path.
pub(crate) fn check_parent(path: &Path) -> Result<()> {
    let dir = parent_dir(path);
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(IoError::Output {
            path: path.to_path_buf(),
            reason: format!("{} is not a folder", dir.display()),
        }),
        Err(e) => Err(IoError::Output {
            path: path.to_path_buf(),
            reason: format!("its folder {} cannot be used: {e}", dir.display()),
        }),
    }
}

/// Write `path` atomically: `write` fills a temporary file in the same folder, which is flushed,
/// fsynced and renamed over `path`; then the folder is fsynced. A failure at any step (including
/// one returned by `write`) leaves any earlier file at `path` intact and removes the temporary.
/// The new file takes the umask's permissions; stale temporaries of this program in the folder
/// (older than an hour) are removed first. An existing `path` that is not a regular
/// file (a FIFO, a device) is refused, never replaced.
///
/// # Errors
/// [`IoError::Output`] for a missing folder or a special file at `path`, [`IoError::Io`] naming
/// `path` for any system error, or the error `write` returned.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    check_parent(path)?;
    crate::files::check_output_file(path, &[] as &[&Path])?;
    let dir = parent_dir(path);
    remove_stale_temporaries(dir);
    let tmp = tempfile::Builder::new()
        .prefix(TEMP_PREFIX)
        .permissions(new_file_permissions())
        .tempfile_in(dir)
        .map_err(|e| IoError::io(path, std::io::Error::new(e.kind(), strip_path(&e))))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        write(&mut w)?;
        w.flush().map_err(|e| IoError::io(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| IoError::io(path, e))?;
    tmp.persist(path).map_err(|e| IoError::io(path, e.error))?;
    // Make the rename durable. Opening a folder for fsync is not possible on every platform;
    // where it fails, the rename is still atomic.
    sync_dir(dir);
    Ok(())
}

/// fsync a folder (best effort: not every platform can open a folder).
pub(crate) fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// The system's message of an error without the temporary file's name that tempfile adds.
fn strip_path(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.split_once(" at path ") {
        Some((head, _)) => head.to_owned(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_temporaries_of_ours_are_removed_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join(format!("{TEMP_PREFIX}old"));
        let fresh = dir.path().join(format!("{TEMP_PREFIX}fresh"));
        let other = dir.path().join("keep.tmp");
        for p in [&old, &fresh, &other] {
            std::fs::write(p, b"x").unwrap();
        }
        let past = SystemTime::now() - STALE_TEMP_AGE - Duration::from_secs(60);
        for p in [&old, &other] {
            File::options()
                .write(true)
                .open(p)
                .unwrap()
                .set_modified(past)
                .unwrap();
        }
        write_atomically(&dir.path().join("out"), |w| {
            w.write_all(b"y").map_err(|e| IoError::io("out", e))
        })
        .unwrap();
        assert!(!old.exists() && fresh.exists() && other.exists());
    }

    #[test]
    fn a_missing_folder_is_named_not_the_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("no/such/out.plf");
        let e = write_atomically(&out, |_| Ok(())).unwrap_err().to_string();
        assert!(
            e.contains("no/such/out.plf") && !e.contains(TEMP_PREFIX),
            "{e}"
        );
    }
}
