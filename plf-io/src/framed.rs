//! The frame of this crate's binary side files (samples files, part files): magic, u32 version,
//! u64 payload length, the payload, CRC-32 of all that precedes it.

use std::io::Write;
use std::path::Path;

use crate::atomic::write_atomically;
use crate::error::{IoError, Result};

/// Bytes of the frame before the payload.
pub const HEADER_BYTES: usize = 8 + 4 + 8;

/// Frame `payload` and write it to `path` atomically.
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_framed(path: &Path, magic: [u8; 8], version: u32, payload: &[u8]) -> Result<()> {
    let mut out = Vec::with_capacity(payload.len() + HEADER_BYTES + 4);
    out.extend_from_slice(&magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    write_atomically(path, |w: &mut dyn Write| {
        w.write_all(&out).map_err(|e| IoError::io(path, e))
    })
}

/// Check the frame of `bytes` (read from `path`, a `what` file): its magic, a version from 1
/// to `max_version`, its length and its checksum; returns the version and the payload.
///
/// # Errors
/// [`IoError::Format`] naming the file and what is wrong.
pub fn unframe<'a>(
    path: &Path,
    bytes: &'a [u8],
    magic: [u8; 8],
    max_version: u32,
    what: &str,
) -> Result<(u32, &'a [u8])> {
    let bad = |m: String| IoError::format(path, m);
    if bytes.len() < HEADER_BYTES + 4 || bytes[..8] != magic {
        return Err(bad(format!("not a {what} file (wrong magic or too short)")));
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version == 0 || version > max_version {
        return Err(bad(format!(
            "{what} format version {version} is not one this reader reads (1 to {max_version})"
        )));
    }
    let mut l = [0u8; 8];
    l.copy_from_slice(&bytes[12..20]);
    let len = u64::from_le_bytes(l);
    if len != (bytes.len() - HEADER_BYTES - 4) as u64 {
        return Err(bad(format!(
            "payload length {len} does not match the file ({} bytes)",
            bytes.len()
        )));
    }
    let end = bytes.len() - 4;
    let stored = u32::from_le_bytes([bytes[end], bytes[end + 1], bytes[end + 2], bytes[end + 3]]);
    if stored != crc32fast::hash(&bytes[..end]) {
        return Err(bad("checksum mismatch: the file is damaged".into()));
    }
    Ok((version, &bytes[HEADER_BYTES..end]))
}
