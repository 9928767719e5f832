//! The `.plf` file: a point light field, versioned and checksummed (`docs/FORMAT.md`).

use std::io::Write;
use std::path::Path;

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{PointCloud, PointOrder, Registry, Representation};

use crate::atomic::write_atomically;
use crate::error::{IoError, Result};

/// The first 8 bytes of every `.plf` file.
pub const MAGIC: [u8; 8] = *b"PLFIELD\x1a";
/// The format version this build writes and the newest it reads. Version 2 added the colour
/// encoding to the header; version 1 files (which have none) read as linear light, the only
/// encoding version 1 ever wrote. Version 3 changed the `sh` payload (its coefficients may be
/// quantised); version 1 and 2 `sh` payloads read through the backend's legacy reader.
/// Version 4 added the point order to the header. Version 5 added the `svd` payload's packed
/// codes of 6, 5 and 4 bits and the `sg` payload's packed amplitudes (a variant of each; the
/// payloads of versions 4 and 5 are otherwise the same, so version 4 files read as they are).
/// Version 6 added the `sg` payload's half floats (`quantize=f16`, a fourth variant; otherwise
/// the same again).
pub const VERSION: u32 = 6;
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

/// How a file stores its points (`docs/FORMAT.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PointForm {
    /// Positions and normals as 3 x f32 each (24 bytes a point): exact.
    #[default]
    F32,
    /// Positions as 3 x u16 steps of the points' bounding box (the error at most half a step,
    /// the box's extent / 131070 per axis) and normals in the octahedral encoding on 2 x u16
    /// (below 1e-4 rad; [`plf_core::octahedral`]): 10 bytes a point.
    Compact,
}

impl PointForm {
    /// Every form, in the order of [`PointForm::NAMES`].
    pub const ALL: [PointForm; 2] = [PointForm::F32, PointForm::Compact];
    /// The names files and command lines use.
    pub const NAMES: [&'static str; 2] = ["f32", "compact"];

    /// The name of this form.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The points as a file of this form reads them back, bit for bit.
    ///
    /// # Errors
    /// [`plf_core::Error`] when a decoded point is invalid (a compact form of positions so far
    /// apart that a step overflows `f32`).
    pub fn apply(self, cloud: &PointCloud) -> plf_core::Result<PointCloud> {
        match self {
            PointForm::F32 => Ok(cloud.clone()),
            PointForm::Compact => {
                let mut bytes = Vec::new();
                write_points(&mut bytes, cloud, self);
                let (positions, normals) = compact_points(&bytes, cloud.len())
                    .map_err(|e| plf_core::Error::Layout(e.to_string()))?;
                PointCloud::new(positions, normals)
            }
        }
    }
}

/// The value of `all` whose name in `names` is `s`, or an error naming `what` and the choices.
fn by_name<T: Copy>(
    s: &str,
    names: &[&str],
    all: &[T],
    what: &str,
) -> std::result::Result<T, String> {
    names
        .iter()
        .position(|n| *n == s)
        .map(|i| all[i])
        .ok_or_else(|| format!("{what} {s:?} is not one of `{}`", names.join("`, `")))
}

impl std::str::FromStr for PointForm {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        by_name(s, &Self::NAMES, &Self::ALL, "point form")
    }
}

/// How a file compresses what follows its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Compression {
    /// Stored as it is.
    #[default]
    None,
    /// One Zstandard frame (lossless).
    Zstd,
}

impl Compression {
    /// Every compression, in the order of [`Compression::NAMES`].
    pub const ALL: [Compression; 2] = [Compression::None, Compression::Zstd];
    /// The names files and command lines use.
    pub const NAMES: [&'static str; 2] = ["none", "zstd"];

    /// The name of this compression.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        by_name(s, &Self::NAMES, &Self::ALL, "compression")
    }
}

/// How [`to_bytes_with`] lays a file out. The default is exact points and no compression,
/// what [`to_bytes`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriteOptions {
    /// The points' form.
    pub points: PointForm,
    /// The compression of what follows the header.
    pub compression: Compression,
    /// The order of the points in the file: as the field holds them, or sorted along a
    /// space-filling curve (the writer reorders the points and the representation; each point
    /// keeps its colours bit for bit).
    pub order: PointOrder,
}

impl WriteOptions {
    /// The Zstandard level [`Compression::Zstd`] writes with (readers need no level).
    pub const ZSTD_LEVEL: i32 = 19;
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

/// Serialise a field to bytes (the whole file), with exact points and no compression.
///
/// # Errors
/// [`IoError::Format`] when the representation fails to serialise.
pub fn to_bytes(field: &Field, path: &Path) -> Result<Vec<u8>> {
    to_bytes_with(field, path, &WriteOptions::default())
}

/// The points section of a file in `form` (`docs/FORMAT.md`).
fn write_points(out: &mut Vec<u8>, cloud: &PointCloud, form: PointForm) {
    match form {
        PointForm::F32 => {
            for v in cloud.positions().iter().chain(cloud.normals()) {
                for c in v.to_array() {
                    out.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        PointForm::Compact => {
            // Per axis the smallest coordinate and a step of 1/65535 of the extent.
            let (lo, hi) = cloud
                .positions()
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(*p), hi.max(*p))
                });
            let lo = if cloud.is_empty() { Vec3::ZERO } else { lo };
            let step: [f32; 3] = std::array::from_fn(|k| {
                ((f64::from(hi[k]) - f64::from(lo[k])).max(0.0) / 65535.0) as f32
            });
            for c in lo.to_array().into_iter().chain(step) {
                out.extend_from_slice(&c.to_le_bytes());
            }
            for p in cloud.positions() {
                for k in 0..3 {
                    let q = if step[k] > 0.0 {
                        ((f64::from(p[k]) - f64::from(lo[k])) / f64::from(step[k]))
                            .round()
                            .clamp(0.0, 65535.0) as u16
                    } else {
                        0
                    };
                    out.extend_from_slice(&q.to_le_bytes());
                }
            }
            for n in cloud.normals() {
                for q in plf_core::octahedral::encode(n.to_array()) {
                    out.extend_from_slice(&q.to_le_bytes());
                }
            }
        }
    }
}

/// Bytes of the points section of `n` points in `form`, `None` when it overflows.
fn points_bytes(n: u64, form: PointForm) -> Option<u64> {
    match form {
        PointForm::F32 => n.checked_mul(POINT_BYTES as u64),
        PointForm::Compact => n.checked_mul(10)?.checked_add(24),
    }
}

/// Decode a compact points section of `n` points (its length checked by the caller): the
/// positions min + q step (f32) and the octahedral normals.
fn compact_points(bytes: &[u8], n: usize) -> std::result::Result<(Vec<Vec3>, Vec<Vec3>), PlfError> {
    let f = |i: usize| f32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let u = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let lo = Vec3::new(f(0), f(4), f(8));
    let step = Vec3::new(f(12), f(16), f(20));
    if !(lo.is_finite() && step.is_finite() && step.min_element() >= 0.0) {
        return Err(PlfError::Points(format!(
            "compact positions: origin {lo} and step {step} must be finite, the step >= 0"
        )));
    }
    let positions = (0..n)
        .map(|i| {
            let at = 24 + 6 * i;
            let q = Vec3::new(f32::from(u(at)), f32::from(u(at + 2)), f32::from(u(at + 4)));
            lo + q * step
        })
        .collect();
    let normals = (0..n)
        .map(|i| {
            let at = 24 + 6 * n + 4 * i;
            Vec3::from(plf_core::octahedral::decode([u(at), u(at + 2)]))
        })
        .collect();
    Ok((positions, normals))
}

/// Serialise a field to bytes (the whole file) with the points in `options.points` and what
/// follows the header compressed as `options.compression`.
///
/// # Errors
/// [`IoError::Format`] when the points and the representation disagree in number, the
/// representation fails to serialise or cannot be reordered (`options.order`), or the
/// compression fails.
pub fn to_bytes_with(field: &Field, path: &Path, options: &WriteOptions) -> Result<Vec<u8>> {
    let (n, m) = (field.points.len(), field.representation.point_count());
    if n != m {
        return Err(IoError::format(
            path,
            format!(
                "the field has {n} points but its representation {m}: no reader would accept the file"
            ),
        ));
    }
    let ordered;
    let field = match options.order.permutation(&field.points) {
        None => field,
        Some(order) => {
            let representation = field.representation.reordered(&order).ok_or_else(|| {
                IoError::format(
                    path,
                    format!(
                        "the `{}` backend cannot reorder its points: write it with `--order input`",
                        field.representation.kind()
                    ),
                )
            })?;
            ordered = Field {
                points: field.points.reordered(&order),
                representation,
                source: field.source.clone(),
                encoding: field.encoding,
            };
            &ordered
        }
    };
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
    put_str(&mut header, options.points.name());
    put_str(&mut header, options.compression.name());
    put_str(&mut header, options.order.name());
    let mut body = Vec::with_capacity(POINT_BYTES * n as usize + payload.len() + 8);
    write_points(&mut body, &field.points, options.points);
    body.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    body.extend_from_slice(&payload);
    let mut out = Vec::with_capacity(PREAMBLE_BYTES + header.len() + body.len() + 12);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    match options.compression {
        Compression::None => out.extend_from_slice(&body),
        Compression::Zstd => {
            let frame = zstd::bulk::compress(&body, WriteOptions::ZSTD_LEVEL)
                .map_err(|e| IoError::format(path, format!("compressing: {e}")))?;
            out.extend_from_slice(&(body.len() as u64).to_le_bytes());
            out.extend_from_slice(&frame);
        }
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Write a field to `path` atomically (temporary file, fsync, rename, fsync the folder).
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_field(path: &Path, field: &Field) -> Result<()> {
    write_field_with(path, field, &WriteOptions::default())
}

/// Write a field to `path` atomically, laid out as `options` says ([`to_bytes_with`]).
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_field_with(path: &Path, field: &Field, options: &WriteOptions) -> Result<()> {
    let bytes = to_bytes_with(field, path, options)?;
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
    /// How the points are stored (before version 3: f32).
    pub point_form: PointForm,
    /// How what follows the header is compressed (before version 3: not).
    pub compression: Compression,
    /// The order of the points (before version 4: as the field held them, `input`).
    pub order: PointOrder,
    /// Bytes of the payload.
    pub payload_bytes: u64,
    /// Bytes of the whole file.
    pub file_bytes: u64,
}

/// A checked file: its header, and the bytes after it (the file itself, or the decompressed
/// body) with where the points and the payload lie in them.
struct Checked<'a> {
    head: PlfHeader,
    body: std::borrow::Cow<'a, [u8]>,
    points_at: usize,
    payload: std::ops::Range<usize>,
}

/// The body in the zstd `frame`, which states that it holds `len` bytes, decompressed: at most
/// `len + 1` bytes of it (one more, so that a frame holding more than it states is told from
/// one that holds exactly that). The room for it grows with what the frame yields, not with
/// `len`, which a damaged or hostile file may state far above what its frame holds (a
/// reservation of `len` up front made a 1,263-byte file stating 1 GiB reserve 1 GiB).
///
/// # Errors
/// [`PlfError::Payload`] when the frame does not decompress.
fn decompress(frame: &[u8], len: u64) -> std::result::Result<Vec<u8>, PlfError> {
    use std::io::Read;
    let bad = |e: std::io::Error| {
        PlfError::Payload(format!("the compressed body does not decompress: {e}"))
    };
    // A first reservation that no stated length can make larger than the frame justifies
    // (zstd at level 19 rarely passes 64 to 1 on a field's bodies), then growth as needed.
    let first = len.min(64 * frame.len() as u64 + 4096) as usize;
    let mut body = Vec::with_capacity(first);
    zstd::stream::read::Decoder::with_buffer(frame)
        .map_err(bad)?
        .take(len.saturating_add(1))
        .read_to_end(&mut body)
        .map_err(bad)?;
    Ok(body)
}

/// Check a whole file's structure and checksum (and decompress it). Allocates nothing
/// proportional to any length read from the file: a compressed body's room grows with what
/// its frame yields, up to its stated length, which is checked against the memory limit first.
fn check(bytes: &[u8]) -> std::result::Result<Checked<'_>, PlfError> {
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
    let (point_form, compression) = if version >= 3 {
        let p = h.string("point form")?;
        let z = h.string("compression")?;
        (
            p.parse::<PointForm>().map_err(PlfError::Header)?,
            z.parse::<Compression>().map_err(PlfError::Header)?,
        )
    } else {
        (PointForm::F32, Compression::None)
    };
    let order = if version >= 4 {
        let o = h.string("point order")?;
        o.parse::<PointOrder>().map_err(PlfError::Header)?
    } else {
        PointOrder::Input
    };
    if h.at != header.len() {
        return Err(PlfError::Header(format!(
            "{} unexpected bytes after the header's fields",
            header.len() - h.at
        )));
    }
    let need = points_bytes(points, point_form)
        .ok_or_else(|| PlfError::Header(format!("point count {points} is absurd")))?;
    // The checksum covers every stored byte: check it first when the body must be
    // decompressed, after the lengths otherwise (a truncation is then named by its field).
    let crc = |bytes: &[u8]| -> std::result::Result<(), PlfError> {
        let end = bytes.len() - 4;
        let stored =
            u32::from_le_bytes([bytes[end], bytes[end + 1], bytes[end + 2], bytes[end + 3]]);
        let computed = crc32fast::hash(&bytes[..end]);
        if stored == computed {
            Ok(())
        } else {
            Err(PlfError::Checksum { stored, computed })
        }
    };
    let body = match compression {
        Compression::None => std::borrow::Cow::Borrowed(bytes),
        Compression::Zstd => {
            let len = c.u64("decompressed length")?;
            let have = (bytes.len() - c.at) as u64;
            if have < 4 {
                return Err(PlfError::Truncated {
                    what: "checksum",
                    need: 4,
                    at: c.at as u64,
                    have,
                });
            }
            crc(bytes)?;
            let limit = crate::files::max_binary_bytes();
            if len > limit {
                return Err(PlfError::Header(format!(
                    "a decompressed length of {len} bytes exceeds this machine's limit of {limit}"
                )));
            }
            let frame = &bytes[c.at..bytes.len() - 4];
            let body = decompress(frame, len)?;
            if body.len() as u64 != len {
                return Err(PlfError::Payload(if body.len() as u64 > len {
                    format!("the compressed body decompresses to more than the {len} bytes stated")
                } else {
                    format!(
                        "the compressed body decompresses to {} bytes, not the {len} stated",
                        body.len()
                    )
                }));
            }
            std::borrow::Cow::Owned(body)
        }
    };
    // Offsets in the file, or in the decompressed body.
    let mut b = Cursor {
        bytes: &body,
        at: if compression == Compression::None {
            c.at
        } else {
            0
        },
    };
    let points_at = b.at;
    b.take(need, "points")?;
    let plen = b.u64("payload length")?;
    let payload_at = b.at;
    b.take(plen, "payload")?;
    match compression {
        Compression::None => {
            b.u32("checksum")?;
            let rest = (bytes.len() - b.at) as u64;
            if rest > 0 {
                return Err(PlfError::TrailingBytes(rest));
            }
            crc(bytes)?;
        }
        Compression::Zstd => {
            let rest = (body.len() - b.at) as u64;
            if rest > 0 {
                return Err(PlfError::TrailingBytes(rest));
            }
        }
    }
    let head = PlfHeader {
        version,
        points,
        kind,
        parameters,
        source,
        encoding,
        point_form,
        compression,
        order,
        payload_bytes: plen,
        file_bytes: bytes.len() as u64,
    };
    Ok(Checked {
        head,
        body,
        points_at,
        payload: payload_at..payload_at + plen as usize,
    })
}

/// Read only the header of a `.plf` file in memory (structure and checksum verified).
///
/// # Errors
/// A [`PlfError`] saying what is wrong.
pub fn header_from_bytes(bytes: &[u8]) -> std::result::Result<PlfHeader, PlfError> {
    check(bytes).map(|c| c.head)
}

/// Decode a whole `.plf` file in memory with the backends of `registry`.
///
/// # Errors
/// A [`PlfError`]: each damage has its own variant; never a panic, and no allocation larger
/// than the input.
pub fn from_bytes(bytes: &[u8], registry: &Registry) -> std::result::Result<Field, PlfError> {
    let Checked {
        head,
        body,
        points_at,
        payload,
    } = check(bytes)?;
    let bytes: &[u8] = &body;
    let where_ = match head.compression {
        Compression::None => "file offset",
        Compression::Zstd => "decompressed body offset",
    };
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
    let (positions, normals) = match head.point_form {
        PointForm::F32 => (floats(points_at, n), floats(points_at + 12 * n, n)),
        PointForm::Compact => compact_points(&bytes[points_at..], n)?,
    };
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
            "does not decode as `{}` (stopped at payload byte {used} of {}, {where_} {}): {e}",
            head.kind,
            payload_bytes.len(),
            payload.start + used
        ))
    })?;
    if used != payload_bytes.len() {
        return Err(PlfError::Payload(format!(
            "{} unexpected bytes after the `{}` data (payload byte {used} of {}, {where_} {})",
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
