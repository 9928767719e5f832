//! The dataset manifest: `plf-manifest.json`, written last by the dataset writer, lists every
//! file of the dataset with its size and CRC-32, so that a dataset left half-written (a killed
//! writer, old images beside new points) is refused by capture instead of read as whole.
//!
//! ```json
//! { "format": "plf-dataset-manifest", "version": 1,
//!   "files": [ { "path": "points.ply", "bytes": 117820, "crc32": "b27497aa" }, ... ] }
//! ```
//!
//! Paths are relative to the dataset folder, with `/` separators. A hand-made dataset (real
//! photographs) has no manifest; capture accepts it only when asked
//! (`capture::CaptureOptions::require_manifest` = false).

use std::collections::BTreeMap;
use std::path::{Component, Path};

use serde::{Deserialize, Serialize};

use crate::error::{IoError, Result};

/// File name of the manifest inside a dataset folder.
pub const MANIFEST_NAME: &str = "plf-manifest.json";
const FORMAT: &str = "plf-dataset-manifest";
const VERSION: u32 = 1;

/// One listed file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// Path relative to the dataset folder, `/`-separated.
    pub path: String,
    /// Size in bytes.
    pub bytes: u64,
    /// CRC-32 of the contents, 8 lowercase hex digits.
    pub crc32: String,
}

/// A dataset's manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always `plf-dataset-manifest`.
    pub format: String,
    /// Manifest version (1).
    pub version: u32,
    /// Every file of the dataset.
    pub files: Vec<ManifestEntry>,
}

fn crc_of(path: &Path) -> Result<(u64, String)> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    Ok((
        bytes.len() as u64,
        format!("{:08x}", crc32fast::hash(&bytes)),
    ))
}

/// A relative path inside the dataset, checked: no absolute path, no `..`.
fn relative(rel: &str) -> Option<&Path> {
    let p = Path::new(rel);
    stays_inside(p).then_some(p)
}

/// Whether a path, taken relative to a folder, stays inside it: relative, with no `..`.
pub fn stays_inside(p: &Path) -> bool {
    p.components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// Write the manifest of `files` (relative paths inside `dir`), atomically. Call it last, once
/// every listed file is complete.
///
/// # Errors
/// [`IoError`] naming the file that could not be read or the manifest that could not be
/// written.
pub fn write_manifest(dir: &Path, files: &[String]) -> Result<()> {
    let mut entries = Vec::with_capacity(files.len());
    for rel in files {
        let (bytes, crc32) = crc_of(&dir.join(rel))?;
        entries.push(ManifestEntry {
            path: rel.clone(),
            bytes,
            crc32,
        });
    }
    let m = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        files: entries,
    };
    let path = dir.join(MANIFEST_NAME);
    crate::write_atomically(&path, |w| {
        serde_json::to_writer_pretty(&mut *w, &m).map_err(|e| IoError::format(&path, e.to_string()))
    })
}

/// Read `dir`'s manifest and check every listed file against it, then check that each of
/// `used` (relative paths the caller is about to read) is listed.
///
/// # Errors
/// [`IoError::Missing`] when the manifest is missing (the message says how to accept a
/// hand-made dataset), [`IoError::Format`] naming the manifest and the first file that is
/// missing, of another size or content, or not listed.
pub fn verify_manifest(dir: &Path, used: &[String]) -> Result<Manifest> {
    let path = dir.join(MANIFEST_NAME);
    if !path.exists() {
        return Err(IoError::Missing {
            path,
            what: "the dataset manifest: the dataset was not written whole by plf-eval (a writer \
                   killed mid-run leaves none). Write it again, or pass --no-manifest for a \
                   hand-made dataset such as real photographs"
                .into(),
        });
    }
    let text = crate::files::read_regular_text(&path, crate::files::MAX_TEXT_BYTES)?;
    let m: Manifest =
        serde_json::from_str(&text).map_err(|e| IoError::format(&path, e.to_string()))?;
    if m.format != FORMAT || m.version != VERSION {
        return Err(IoError::format(
            &path,
            format!(
                "format {:?} version {} is not {FORMAT} version {VERSION}",
                m.format, m.version
            ),
        ));
    }
    let mut listed = BTreeMap::new();
    for e in &m.files {
        let Some(rel) = relative(&e.path) else {
            return Err(IoError::format(
                &path,
                format!("lists {:?}, which is not inside the dataset", e.path),
            ));
        };
        let file = dir.join(rel);
        let (bytes, crc) = crc_of(&file).map_err(|err| {
            IoError::format(
                &path,
                format!(
                    "lists {} but it cannot be read ({err}): the dataset is incomplete",
                    e.path
                ),
            )
        })?;
        if bytes != e.bytes || crc != e.crc32 {
            return Err(IoError::format(
                &path,
                format!(
                    "{} is {bytes} bytes with CRC-32 {crc}, the manifest says {} bytes, {}: the dataset was changed or partly rewritten",
                    e.path, e.bytes, e.crc32
                ),
            ));
        }
        listed.insert(normalise(rel), ());
    }
    for u in used {
        if !listed.contains_key(&normalise(Path::new(u))) {
            return Err(IoError::format(
                &path,
                format!(
                    "does not list {u}, which the capture reads: the dataset was changed after it was written"
                ),
            ));
        }
    }
    Ok(m)
}

/// Write a dataset folder as a unit: `fill` writes every file into a new temporary folder
/// beside `dir` and returns their paths relative to it; the manifest is written last; then the
/// temporary folder takes `dir`'s place (an earlier dataset there is moved aside first and
/// removed after). A writer killed at any moment leaves either the earlier dataset, or no
/// dataset at `dir` (the earlier one kept beside it under a `.plf-tmp-` name, removed by a
/// later write once stale), never a mix; `fill`'s error removes the temporary folder.
///
/// An existing `dir` must be a folder that is empty or holds a manifest (a dataset this
/// program wrote): anything else is refused, so no folder of the user's is ever replaced.
///
/// # Errors
/// [`IoError::Output`] for a `dir` that may not be replaced or has no usable parent folder;
/// [`IoError::Io`] naming the folder for a system error; `fill`'s error.
pub fn write_folder_as_unit(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<Vec<String>>,
) -> Result<()> {
    let refuse = |reason: String| IoError::Output {
        path: dir.to_path_buf(),
        reason,
    };
    let existing = match std::fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => {
            let empty = std::fs::read_dir(dir)
                .map_err(|e| IoError::io(dir, e))?
                .next()
                .is_none();
            if !empty && !dir.join(MANIFEST_NAME).is_file() {
                return Err(refuse(format!(
                    "it is a folder that is not empty and holds no {MANIFEST_NAME}, so it is not a dataset written by plf-eval; choose a new or empty folder"
                )));
            }
            true
        }
        Ok(_) => return Err(refuse("it exists and is not a folder".into())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err(IoError::io(dir, e)),
    };
    let name = dir
        .file_name()
        .filter(|n| *n != "." && *n != "..")
        .ok_or_else(|| {
            refuse("it has no folder name of its own (write to a named folder)".into())
        })?;
    let parent = crate::atomic::parent_dir(dir);
    if !parent.is_dir() {
        return Err(refuse(format!(
            "its folder {} does not exist",
            parent.display()
        )));
    }
    crate::atomic::remove_stale_temporaries(parent);
    let tmp = tempfile::Builder::new()
        .prefix(crate::atomic::TEMP_PREFIX)
        .tempdir_in(parent)
        .map_err(|e| IoError::io(dir, std::io::Error::new(e.kind(), e.to_string())))?;
    let files = fill(tmp.path())?;
    write_manifest(tmp.path(), &files)?;
    crate::atomic::sync_dir(tmp.path());
    let tmp = tmp.keep();
    if existing {
        let aside = parent.join(format!(
            "{}old-{}-{}",
            crate::atomic::TEMP_PREFIX,
            name.to_string_lossy(),
            std::process::id()
        ));
        std::fs::rename(dir, &aside).map_err(|e| IoError::io(dir, e))?;
        std::fs::rename(&tmp, dir).map_err(|e| IoError::io(dir, e))?;
        crate::atomic::sync_dir(parent);
        let _ = std::fs::remove_dir_all(&aside);
    } else {
        std::fs::rename(&tmp, dir).map_err(|e| IoError::io(dir, e))?;
        crate::atomic::sync_dir(parent);
    }
    Ok(())
}

/// A relative path without `.` components, `/`-separated, for comparison.
pub(crate) fn normalise(p: &Path) -> String {
    p.components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_is_written_as_a_unit_and_only_over_a_dataset() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("ds");
        let fill = |v: &'static [u8]| {
            move |d: &Path| -> Result<Vec<String>> {
                std::fs::write(d.join("points.ply"), v).unwrap();
                Ok(vec!["points.ply".into()])
            }
        };
        write_folder_as_unit(&dir, fill(b"one")).unwrap();
        verify_manifest(&dir, &["points.ply".into()]).unwrap();
        write_folder_as_unit(&dir, fill(b"two")).unwrap();
        assert_eq!(std::fs::read(dir.join("points.ply")).unwrap(), b"two");
        let e = write_folder_as_unit(&dir, |_| Err(IoError::format("x", "failed"))).unwrap_err();
        assert!(e.to_string().contains("failed"));
        assert_eq!(std::fs::read(dir.join("points.ply")).unwrap(), b"two");
        // Only the dataset is left: no temporary folders.
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
        let mine = root.path().join("mine");
        std::fs::create_dir(&mine).unwrap();
        std::fs::write(mine.join("notes.txt"), b"keep").unwrap();
        let e = write_folder_as_unit(&mine, fill(b"x"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a dataset written by plf-eval"), "{e}");
        assert!(mine.join("notes.txt").exists());
    }

    #[test]
    fn a_changed_missing_or_unlisted_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join("train")).unwrap();
        std::fs::write(d.join("points.ply"), b"points").unwrap();
        std::fs::write(d.join("train/r_000.png"), b"image").unwrap();
        let files = vec!["points.ply".to_owned(), "train/r_000.png".to_owned()];
        let e = verify_manifest(d, &files).unwrap_err().to_string();
        assert!(e.contains("--no-manifest"), "{e}");
        write_manifest(d, &files).unwrap();
        verify_manifest(d, &["./train/r_000.png".into(), "points.ply".into()]).unwrap();
        let e = verify_manifest(d, &["mesh.ply".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not list mesh.ply"), "{e}");
        std::fs::write(d.join("train/r_000.png"), b"imagf").unwrap();
        let e = verify_manifest(d, &files).unwrap_err().to_string();
        assert!(e.contains("train/r_000.png") && e.contains("CRC-32"), "{e}");
        std::fs::remove_file(d.join("train/r_000.png")).unwrap();
        let e = verify_manifest(d, &files).unwrap_err().to_string();
        assert!(e.contains("incomplete"), "{e}");
    }
}
