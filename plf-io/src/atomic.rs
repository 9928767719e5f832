//! Atomic file writes: a temporary file in the same folder, fsync, rename, fsync the folder.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::{IoError, Result};

/// Write `path` atomically: `write` fills a temporary file in the same folder, which is flushed,
/// fsynced and renamed over `path`; then the folder is fsynced. A failure at any step (including
/// one returned by `write`) leaves any earlier file at `path` intact and removes the temporary.
///
/// # Errors
/// [`IoError::Io`] naming the file for any system error, or the error `write` returned.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".plf-tmp-")
        .tempfile_in(dir)
        .map_err(|e| IoError::io(dir, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        write(&mut w)?;
        w.flush().map_err(|e| IoError::io(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| IoError::io(path, e))?;
    tmp.persist(path).map_err(|e| IoError::io(path, e.error))?;
    // Make the rename durable. Opening a folder for fsync is not possible on every platform;
    // where it fails, the rename is still atomic.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}
