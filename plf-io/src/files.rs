//! Safe handling of the user's files: outputs that never alias inputs or replace special files,
//! inputs read by length with a limit (never a FIFO, a device or a file that grows), sizes
//! bounded by this machine's memory before allocation, and untrusted text escaped for a terminal.

use std::fs::{File, Metadata};
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::{IoError, Result};

/// What kind of file a metadata describes, in words for an error message.
fn file_kind(m: &Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = m.file_type();
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_file() {
        "a regular file"
    } else {
        "not a regular file"
    }
}

/// The same file: same device and inode (so a hard link or a symbolic link is caught).
fn same_file(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

/// Check an output path before any work: it is not one of `inputs` (by device and inode, which
/// catches symbolic and hard links, or by canonical path), and when it exists it is a regular
/// file (a FIFO, a device, a socket or a folder is never replaced). `inputs` may name files that
/// do not exist; they are skipped.
///
/// # Errors
/// [`IoError::Output`] naming the output and, for an alias, the input.
pub fn check_output_file(output: &Path, inputs: &[impl AsRef<Path>]) -> Result<()> {
    let refuse = |reason: String| IoError::Output {
        path: output.to_path_buf(),
        reason,
    };
    let out_meta = match std::fs::metadata(output) {
        Ok(m) => Some(m),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(IoError::io(output, e)),
    };
    if let Some(m) = &out_meta
        && !m.is_file()
    {
        return Err(refuse(format!(
            "it exists and is {}; only a regular file is replaced",
            file_kind(m)
        )));
    }
    if inputs.is_empty() {
        return Ok(());
    }
    let out_canon = canonical_target(output);
    for input in inputs {
        let input = input.as_ref();
        let alias = match (&out_meta, std::fs::metadata(input)) {
            (Some(o), Ok(i)) => same_file(o, &i),
            _ => false,
        } || (out_canon.is_some() && out_canon == canonical_target(input));
        if alias {
            return Err(refuse(format!(
                "it is the input {}; writing it would destroy the input (choose another output)",
                input.display()
            )));
        }
    }
    Ok(())
}

/// Check an output folder before any work: it is not one of `inputs` or a folder holding one
/// (by canonical path), and when it exists it is a folder.
///
/// # Errors
/// [`IoError::Output`] naming the folder and the input.
pub fn check_output_dir(output: &Path, inputs: &[impl AsRef<Path>]) -> Result<()> {
    let refuse = |reason: String| IoError::Output {
        path: output.to_path_buf(),
        reason,
    };
    match std::fs::metadata(output) {
        Ok(m) if !m.is_dir() => {
            return Err(refuse(format!(
                "it exists and is {}, not a folder",
                file_kind(&m)
            )));
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(IoError::io(output, e)),
    }
    let Some(out) = canonical_target(output) else {
        return Ok(());
    };
    for input in inputs {
        let input = input.as_ref();
        if let Some(i) = canonical_target(input)
            && (i == out || i.starts_with(&out))
        {
            return Err(refuse(format!(
                "it holds the input {}; writing it would destroy the input (choose another folder)",
                input.display()
            )));
        }
    }
    Ok(())
}

/// The canonical path of `p`, or of its parent joined with its name when `p` does not exist yet.
fn canonical_target(p: &Path) -> Option<PathBuf> {
    if let Ok(c) = p.canonicalize() {
        return Some(c);
    }
    let name = p.file_name()?;
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    parent.canonicalize().ok().map(|d| d.join(name))
}

/// Open `path` for reading only when it is a regular file, so that a FIFO with no writer or a
/// device never blocks or streams forever. Returns the file and its length.
///
/// # Errors
/// [`IoError::Io`] when it cannot be opened, [`IoError::Format`] when it is not a regular file.
pub fn open_regular(path: &Path) -> Result<(File, u64)> {
    let m = std::fs::metadata(path).map_err(|e| IoError::io(path, e))?;
    if !m.is_file() {
        return Err(IoError::format(
            path,
            format!("is {}, not a regular file; refused", file_kind(&m)),
        ));
    }
    let f = File::open(path).map_err(|e| IoError::io(path, e))?;
    let len = f.metadata().map_err(|e| IoError::io(path, e))?.len();
    Ok((f, len))
}

/// Read a regular file whole, by its length, refusing one larger than `limit` bytes (before
/// anything is allocated) or one that grows while it is read.
///
/// # Errors
/// As [`open_regular`]; [`IoError::Limit`] for a file over the limit or one that changed size.
pub fn read_regular(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let (f, len) = open_regular(path)?;
    if len > limit {
        return Err(IoError::Limit {
            path: path.to_path_buf(),
            reason: format!(
                "{} is larger than the limit of {} for this file",
                human_bytes(len),
                human_bytes(limit)
            ),
        });
    }
    let mut bytes = Vec::with_capacity(len as usize);
    f.take(len + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| IoError::io(path, e))?;
    if bytes.len() as u64 != len {
        return Err(IoError::Limit {
            path: path.to_path_buf(),
            reason: format!(
                "its size changed while it was read ({len} bytes, then {}): refused",
                bytes.len()
            ),
        });
    }
    Ok(bytes)
}

/// As [`read_regular`], as UTF-8 text.
///
/// # Errors
/// As [`read_regular`], and [`IoError::Format`] when the file is not UTF-8.
pub fn read_regular_text(path: &Path, limit: u64) -> Result<String> {
    let bytes = read_regular(path, limit)?;
    String::from_utf8(bytes).map_err(|e| {
        IoError::format(
            path,
            format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Largest text file (scene, transforms, matrix specification) read whole: 64 MiB.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// Bytes of memory this machine has (`MemTotal` of `/proc/meminfo`), or 8 GiB where that cannot
/// be read. Size limits are derived from it.
pub fn machine_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("MemTotal:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(8 << 30, |kib| kib.saturating_mul(1024))
}

/// The most a single allocation plan of this program may take: half of [`machine_memory`].
pub fn memory_budget() -> u64 {
    machine_memory() / 2
}

/// Largest binary file (`.plf`, `.plfs`, PLY) read whole: the [`memory_budget`].
pub fn max_binary_bytes() -> u64 {
    memory_budget()
}

/// Check that an estimated allocation fits the [`memory_budget`].
///
/// # Errors
/// [`IoError::Limit`] naming `what` (for example "`cameras.count` = 1000000000") and giving
/// the estimate beside the budget. `path` names the file or flag the size comes from.
pub fn check_memory(path: &Path, what: &str, estimate: f64) -> Result<()> {
    match memory_refusal(what, estimate) {
        None => Ok(()),
        Some(reason) => Err(IoError::Limit {
            path: path.to_path_buf(),
            reason,
        }),
    }
}

/// The reason an estimated allocation is refused (`None` when it fits the [`memory_budget`]):
/// `what` and the estimate beside the budget, for callers with their own error type.
pub fn memory_refusal(what: &str, estimate: f64) -> Option<String> {
    let budget = memory_budget();
    if estimate.is_finite() && estimate <= budget as f64 {
        return None;
    }
    Some(format!(
        "{what} would need about {} of memory; this program allows {} (half of this machine's {})",
        human_bytes_f(estimate),
        human_bytes(budget),
        human_bytes(machine_memory())
    ))
}

/// Bytes in words: `39.2 GB`, `512.0 MiB`-style decimal units (kB, MB, GB, TB, PB).
pub fn human_bytes(b: u64) -> String {
    human_bytes_f(b as f64)
}

fn human_bytes_f(b: f64) -> String {
    if !b.is_finite() {
        return "an unbounded amount".into();
    }
    const UNITS: [&str; 7] = ["bytes", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{b:.0} bytes")
    } else if v >= 1000.0 {
        format!("{:.3e} bytes", b)
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// Untrusted text for a terminal: every control character (C0, DEL and C1, which include the
/// escape sequences a terminal obeys) is shown as `\u{..}`; `keep_newlines` keeps `\n` (for
/// multi-line messages of this program's own).
pub fn escape_control(text: &str, keep_newlines: bool) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() && !(keep_newlines && c == '\n') {
            out.push_str(&format!("\\u{{{:x}}}", c as u32));
        } else {
            out.push(c);
        }
    }
    out
}

/// JSON text (as `serde_json` writes it) with the C1 control characters and DEL, which JSON
/// leaves raw, written as `\u00XX` escapes: the same JSON value, safe for a terminal.
pub fn escape_json_for_terminal(json: &str) -> String {
    let mut out = String::with_capacity(json.len());
    for c in json.chars() {
        if c.is_control() && c != '\n' {
            out.push_str(&format!("\\u{:04x}", c as u32));
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(escape_control("a\u{1b}[2Jb\n", false), "a\\u{1b}[2Jb\\u{a}");
        assert_eq!(escape_control("a\u{9b}b\nc", true), "a\\u{9b}b\nc");
        let j = serde_json::to_string("x\u{9b}\u{1b}").unwrap();
        let e = escape_json_for_terminal(&j);
        assert!(!e.chars().any(|c| c.is_control()), "{e}");
        assert_eq!(serde_json::from_str::<String>(&e).unwrap(), "x\u{9b}\u{1b}");
    }

    #[test]
    fn outputs_that_alias_inputs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.toml");
        std::fs::write(&a, "x").unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&a, &link).unwrap();
        let hard = dir.path().join("hard");
        std::fs::hard_link(&a, &hard).unwrap();
        for out in [&a, &link, &hard] {
            let e = check_output_file(out, &[&a]).unwrap_err().to_string();
            assert!(e.contains("destroy the input"), "{e}");
        }
        let dotted = dir.path().join(".").join("a.toml");
        assert!(check_output_file(&dotted, &[&a]).is_err());
        check_output_file(&dir.path().join("new.plf"), &[&a]).unwrap();
        let e = check_output_file(dir.path(), &[&a])
            .unwrap_err()
            .to_string();
        assert!(e.contains("a folder"), "{e}");
        let e = check_output_dir(dir.path(), &[&a]).unwrap_err().to_string();
        assert!(e.contains("holds the input"), "{e}");
        check_output_dir(&dir.path().join("sub"), &[&a]).unwrap();
    }

    #[test]
    fn reads_are_bounded_and_only_of_regular_files() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a");
        std::fs::write(&a, [7u8; 100]).unwrap();
        assert_eq!(read_regular(&a, 100).unwrap().len(), 100);
        let e = read_regular(&a, 99).unwrap_err().to_string();
        assert!(e.contains("larger than the limit"), "{e}");
        let e = read_regular(Path::new("/dev/zero"), 1 << 20)
            .unwrap_err()
            .to_string();
        assert!(e.contains("character device"), "{e}");
        let e = read_regular(dir.path(), 1 << 20).unwrap_err().to_string();
        assert!(e.contains("a folder"), "{e}");
    }

    #[test]
    fn memory_estimates_beyond_the_budget_are_refused_with_the_estimate() {
        let e = check_memory(Path::new("s.toml"), "`cameras.count` = 1000000000", 3.9e13)
            .unwrap_err()
            .to_string();
        assert!(e.contains("39.0 TB") && e.contains("cameras.count"), "{e}");
        check_memory(Path::new("s.toml"), "small", 1e6).unwrap();
        assert!(check_memory(Path::new("s.toml"), "nan", f64::NAN).is_err());
    }
}
