//! The `.plf` file: a point light field, versioned and checksummed (`docs/FORMAT.md`).

use std::io::Write;
use std::path::Path;

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{PointCloud, Registry, Representation};

use crate::atomic::write_atomically;
use crate::error::{IoError, Result};

/// The first 8 bytes of every `.plf` file.
pub const MAGIC: [u8; 8] = *b"PLFIELD\x1a";
/// The format version this build writes and the newest it reads. Version 2 added the colour
/// encoding to the header; version 1 files (which have none) read as linear light, the only
/// encoding version 1 ever wrote. Version 3 changed the `sh` payload (its coefficients may be
/// quantised); version 1 and 2 `sh` payloads read through the backend's legacy reader.
pub const VERSION: u32 = 3;
/// Bytes of the fixed part before the header: magic, version, header length.
pub const PREAMBLE_BYTES: usize = 8 + 4 + 4;
/// Bytes per point: position and normal, 6 x f32.
pub const POINT_BYTES: usize = 24;
/// Largest header accepted (kind, parameters and source are short strings).
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// A point light field: the points and one backend's representation.
#[derive(Debug)]
pub struct Field {
    /// Points (positions and unit normals).
    pub points: PointCloud,
    /// The fitted representation.
    pub representation: Box<dyn Representation>,
    /// Where the field came from (scene or dataset), for `inspect`.
    pub source: String,
    /// What the colour values mean: display values (the default) or linear light. A renderer
    /// shows display values as they are and passes linear ones through the sRGB encoding.
    pub encoding: ColorEncoding,
}

/// Why a `.plf` file was refused. Each has its own variant so a caller can act on it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlfError {
    /// The file does not start with [`MAGIC`].
    #[error("not a .plf file (wrong magic)")]
    BadMagic,
    /// Written by a newer version of the format.
    #[error("format version {0} is newer than this reader's {VERSION}")]
    UnsupportedVersion(u32),
    /// Version 0: no such version was ever written (versions start at 1).
    #[error(
        "format version 0 does not exist (versions start at 1; this reader reads 1 to {VERSION})"
    )]
    InvalidVersion,
    /// The file ends before a field that its lengths announce.
    #[error("truncated: {what} needs {need} bytes at offset {at}, only {have} remain")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Bytes needed.
        need: u64,
        /// Offset of the field.
        at: u64,
        /// Bytes that remain.
        have: u64,
    },
    /// Bytes follow the checksum.
    #[error("{0} unexpected bytes after the checksum")]
    TrailingBytes(u64),
    /// The checksum does not match: the file is damaged.
    #[error(
        "checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is damaged"
    )]
    Checksum {
        /// CRC-32 stored in the file.
        stored: u32,
        /// CRC-32 of the bytes read.
        computed: u32,
    },
    /// A header field is invalid.
    #[error("header: {0}")]
    Header(String),
    /// No backend of this kind is registered in the reader.
    #[error("representation kind `{0}` is not registered in this program (known: {1})")]
    UnknownKind(String, String),
    /// The payload does not decode as the representation it claims to be.
    #[error("payload: {0}")]
    Payload(String),
    /// A point is invalid (zero normal, non-finite position).
    #[error("points: {0}")]
    Points(String),
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Serialise a field to bytes (the whole file).
///
/// # Errors
/// [`IoError::Format`] when the representation fails to serialise.
pub fn to_bytes(field: &Field, path: &Path) -> Result<Vec<u8>> {
    let payload = postcard::to_allocvec::<dyn Representation>(field.representation.as_ref())
        .map_err(|e| IoError::format(path, format!("serialising the payload: {e}")))?;
    let mut header = Vec::new();
    let n = field.points.len() as u64;
    header.extend_from_slice(&n.to_le_bytes());
    let kind = field.representation.kind();
    header.push(kind.len() as u8);
    header.extend_from_slice(kind.as_bytes());
    put_str(&mut header, &field.representation.describe());
    put_str(&mut header, &field.source);
    put_str(&mut header, field.encoding.name());
    let mut out = Vec::with_capacity(
        PREAMBLE_BYTES + header.len() + POINT_BYTES * n as usize + payload.len() + 12,
    );
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    for v in field
        .points
        .positions()
        .iter()
        .chain(field.points.normals())
    {
        for c in v.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Write a field to `path` atomically (temporary file, fsync, rename, fsync the folder).
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_field(path: &Path, field: &Field) -> Result<()> {
    let bytes = to_bytes(field, path)?;
    write_atomically(path, |w: &mut dyn Write| {
        w.write_all(&bytes).map_err(|e| IoError::io(path, e))
    })
}

/// A cursor that checks every length against the bytes that remain before using it.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: u64, what: &'static str) -> std::result::Result<&'a [u8], PlfError> {
        let have = (self.bytes.len() - self.at) as u64;
        if n > have {
            return Err(PlfError::Truncated {
                what,
                need: n,
                at: self.at as u64,
                have,
            });
        }
        let s = &self.bytes[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(s)
    }
    fn u8(&mut self, what: &'static str) -> std::result::Result<u8, PlfError> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &'static str) -> std::result::Result<u32, PlfError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, what: &'static str) -> std::result::Result<u64, PlfError> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    fn string(&mut self, what: &'static str) -> std::result::Result<String, PlfError> {
        let n = self.u32(what)?;
        let b = self.take(u64::from(n), what)?;
        String::from_utf8(b.to_vec()).map_err(|_| PlfError::Header(format!("{what} is not UTF-8")))
    }
}

/// What the header of a `.plf` file says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlfHeader {
    /// Format version.
    pub version: u32,
    /// Number of points.
    pub points: u64,
    /// Representation kind.
    pub kind: String,
    /// The representation's parameters, as `describe()` wrote them.
    pub parameters: String,
    /// The source description.
    pub source: String,
    /// The colour encoding of the values (version 1: linear).
    pub encoding: ColorEncoding,
    /// Bytes of the payload.
    pub payload_bytes: u64,
    /// Bytes of the whole file.
    pub file_bytes: u64,
}

/// Check a whole file's structure and checksum; returns the header and where the points and
/// payload lie. Allocates nothing proportional to any length read from the file.
fn check(
    bytes: &[u8],
) -> std::result::Result<(PlfHeader, usize, std::ops::Range<usize>), PlfError> {
    let mut c = Cursor { bytes, at: 0 };
    let magic = c.take(8, "magic").map_err(|_| PlfError::BadMagic)?;
    if magic != MAGIC {
        return Err(PlfError::BadMagic);
    }
    let version = c.u32("version")?;
    if version == 0 {
        return Err(PlfError::InvalidVersion);
    }
    if version > VERSION {
        return Err(PlfError::UnsupportedVersion(version));
    }
    let hlen = c.u32("header length")?;
    if hlen as usize > MAX_HEADER_BYTES {
        return Err(PlfError::Header(format!(
            "header length {hlen} exceeds {MAX_HEADER_BYTES}"
        )));
    }
    let header = c.take(u64::from(hlen), "header")?;
    let mut h = Cursor {
        bytes: header,
        at: 0,
    };
    let points = h.u64("point count")?;
    let klen = h.u8("kind length")?;
    let kind = String::from_utf8(h.take(u64::from(klen), "kind")?.to_vec())
        .map_err(|_| PlfError::Header("kind is not UTF-8".into()))?;
    if !plf_core::is_valid_kind(&kind) {
        return Err(PlfError::Header(format!(
            "kind {kind:?} is not a lowercase name (a-z, 0-9, -, _)"
        )));
    }
    let parameters = h.string("parameters")?;
    let source = h.string("source")?;
    let encoding = if version >= 2 {
        let e = h.string("colour encoding")?;
        e.parse::<ColorEncoding>().map_err(|_| {
            PlfError::Header(format!(
                "colour encoding {e:?} is not `display` or `linear`"
            ))
        })?
    } else {
        ColorEncoding::Linear
    };
    if h.at != header.len() {
        return Err(PlfError::Header(format!(
            "{} unexpected bytes after the header's fields",
            header.len() - h.at
        )));
    }
    let points_at = c.at;
    let need = points
        .checked_mul(POINT_BYTES as u64)
        .ok_or_else(|| PlfError::Header(format!("point count {points} is absurd")))?;
    c.take(need, "points")?;
    let plen = c.u64("payload length")?;
    let payload_at = c.at;
    c.take(plen, "payload")?;
    let stored = c.u32("checksum")?;
    let rest = (bytes.len() - c.at) as u64;
    if rest > 0 {
        return Err(PlfError::TrailingBytes(rest));
    }
    let computed = crc32fast::hash(&bytes[..bytes.len() - 4]);
    if stored != computed {
        return Err(PlfError::Checksum { stored, computed });
    }
    let head = PlfHeader {
        version,
        points,
        kind,
        parameters,
        source,
        encoding,
        payload_bytes: plen,
        file_bytes: bytes.len() as u64,
    };
    Ok((head, points_at, payload_at..payload_at + plen as usize))
}

/// Read only the header of a `.plf` file in memory (structure and checksum verified).
///
/// # Errors
/// A [`PlfError`] saying what is wrong.
pub fn header_from_bytes(bytes: &[u8]) -> std::result::Result<PlfHeader, PlfError> {
    check(bytes).map(|(h, _, _)| h)
}

/// Decode a whole `.plf` file in memory with the backends of `registry`.
///
/// # Errors
/// A [`PlfError`]: each damage has its own variant; never a panic, and no allocation larger
/// than the input.
pub fn from_bytes(bytes: &[u8], registry: &Registry) -> std::result::Result<Field, PlfError> {
    let (head, points_at, payload) = check(bytes)?;
    let reg = registry.get(&head.kind).map_err(|_| {
        PlfError::UnknownKind(
            head.kind.clone(),
            registry.kinds().collect::<Vec<_>>().join(", "),
        )
    })?;
    let n = head.points as usize;
    let floats = |start: usize, count: usize| -> Vec<Vec3> {
        (0..count)
            .map(|i| {
                let b = &bytes[start + 12 * i..start + 12 * i + 12];
                let f = |k: usize| {
                    f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])
                };
                Vec3::new(f(0), f(1), f(2))
            })
            .collect()
    };
    let positions = floats(points_at, n);
    let normals = floats(points_at + 12 * n, n);
    let points =
        PointCloud::new(positions, normals).map_err(|e| PlfError::Points(e.to_string()))?;
    let payload_bytes = &bytes[payload.clone()];
    let mut de = postcard::Deserializer::from_bytes(payload_bytes);
    let decoded = {
        let mut erased = <dyn erased_serde::Deserializer<'_>>::erase(&mut de);
        (reg.deserializer(head.version))(&mut erased)
    };
    // Where decoding stopped: the bytes the deserializer did not consume.
    let used = payload_bytes.len() - de.finalize().map_or(0, <[u8]>::len);
    let representation = decoded.map_err(|e| {
        // postcard keeps no text for errors raised by serde's derived code (an enum tag or a
        // value out of range): say what such an error means.
        let e = match e.to_string() {
            m if m == "Serde Deserialization Error" => {
                "a malformed value (an enum tag, length or number out of range for its field)"
                    .to_owned()
            }
            m => m,
        };
        PlfError::Payload(format!(
            "does not decode as `{}` (stopped at payload byte {used} of {}, file offset {}): {e}",
            head.kind,
            payload_bytes.len(),
            payload.start + used
        ))
    })?;
    if used != payload_bytes.len() {
        return Err(PlfError::Payload(format!(
            "{} unexpected bytes after the `{}` data (payload byte {used} of {}, file offset {})",
            payload_bytes.len() - used,
            head.kind,
            payload_bytes.len(),
            payload.start + used
        )));
    }
    if representation.point_count() != n {
        return Err(PlfError::Payload(format!(
            "{} points in the payload, {n} in the header",
            representation.point_count()
        )));
    }
    if representation.kind() != head.kind {
        return Err(PlfError::Payload(format!(
            "payload is of kind `{}`",
            representation.kind()
        )));
    }
    Ok(Field {
        points,
        representation,
        source: head.source,
        encoding: head.encoding,
    })
}

/// Read a `.plf` file with the backends of `registry`.
///
/// # Errors
/// [`IoError::Io`] when the file cannot be read, [`IoError::Format`] naming the file and the
/// [`PlfError`] (also for a FIFO, a device or a folder, which are never read),
/// [`IoError::Limit`] for a file larger than [`crate::files::max_binary_bytes`].
pub fn read_field(path: &Path, registry: &Registry) -> Result<Field> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    from_bytes(&bytes, registry).map_err(|e| IoError::format(path, e.to_string()))
}

/// Read only the header of a `.plf` file (the whole file is verified).
///
/// # Errors
/// As [`read_field`].
pub fn read_header(path: &Path) -> Result<PlfHeader> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    header_from_bytes(&bytes).map_err(|e| IoError::format(path, e.to_string()))
}
