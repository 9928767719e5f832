//! The samples file (`.plfs`): a captured or simulated sample set, checksummed, so that capture
//! and encode can run as separate steps.
//!
//! Layout: magic `PLFSAMP\x1a`, u32 version, u64 payload length, the payload (postcard encoding
//! of positions, normals, offsets, directions, colours, a source string and, from version 2, the
//! colour encoding of the values), CRC-32 of all that precedes it. Version 1 files read as linear
//! light, the only encoding version 1 wrote.

use std::path::Path;

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{PointCloud, SampleSet};
use serde::{Deserialize, Serialize};

use crate::error::{IoError, Result};
use crate::framed::{unframe, write_framed};

/// Magic of a samples file.
pub const SAMPLES_MAGIC: [u8; 8] = *b"PLFSAMP\x1a";
/// Format version of the samples files this crate writes (it reads 1 to this one).
pub const SAMPLES_VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
struct SamplesData {
    source: String,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    offsets: Vec<u64>,
    directions: Vec<[f32; 3]>,
    values: Vec<[f32; 3]>,
    /// Absent in version 1 (linear).
    encoding: ColorEncoding,
}

/// Version 1: the same without the encoding.
#[derive(Deserialize)]
struct SamplesDataV1 {
    source: String,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    offsets: Vec<u64>,
    directions: Vec<[f32; 3]>,
    values: Vec<[f32; 3]>,
}

/// A samples file as read: the sample set, where it came from, and what its values mean.
#[derive(Debug, Clone)]
pub struct SamplesFile {
    /// The samples.
    pub set: SampleSet,
    /// The source description (scene or dataset).
    pub source: String,
    /// The colour encoding of the sample values.
    pub encoding: ColorEncoding,
}

/// Write a sample set whose values are in `encoding` (atomically).
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_samples(
    path: &Path,
    set: &SampleSet,
    source: &str,
    encoding: ColorEncoding,
) -> Result<()> {
    let pts = set.points();
    let data = SamplesData {
        encoding,
        source: source.to_owned(),
        positions: pts.positions().iter().map(|v| v.to_array()).collect(),
        normals: pts.normals().iter().map(|v| v.to_array()).collect(),
        offsets: set.offsets().iter().map(|&o| o as u64).collect(),
        directions: (0..set.point_count())
            .flat_map(|p| set.point_samples(p).0.iter().map(|d| d.to_array()))
            .collect(),
        values: (0..set.point_count())
            .flat_map(|p| set.point_samples(p).1.iter().copied())
            .collect(),
    };
    let payload = postcard::to_allocvec(&data).map_err(|e| IoError::format(path, e.to_string()))?;
    write_framed(path, SAMPLES_MAGIC, SAMPLES_VERSION, &payload)
}

/// Read a sample set, its source description and its colour encoding.
///
/// # Errors
/// [`IoError::Format`] naming the file for a wrong magic, a newer version, a truncated or
/// damaged file, trailing bytes inside the payload, or a path that is not a regular file;
/// [`IoError::Limit`] for a file larger than [`crate::files::max_binary_bytes`];
/// [`IoError::Data`] for invalid samples (naming the point and sample).
pub fn read_samples(path: &Path) -> Result<SamplesFile> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    samples_from_bytes(&bytes, path)
}

/// As [`read_samples`], from a whole file's bytes already in memory; `path` names the source
/// in errors.
///
/// # Errors
/// As [`read_samples`], less the file's own [`IoError::Io`] and [`IoError::Limit`].
pub fn samples_from_bytes(bytes: &[u8], path: &Path) -> Result<SamplesFile> {
    let bad = |m: &str| IoError::format(path, m.to_owned());
    let (version, payload) = unframe(path, bytes, SAMPLES_MAGIC, SAMPLES_VERSION, "samples")?;
    let end = bytes.len() - 4;
    let decoded = if version == 1 {
        postcard::take_from_bytes::<SamplesDataV1>(payload).map(|(d, rest)| {
            let d = SamplesData {
                source: d.source,
                positions: d.positions,
                normals: d.normals,
                offsets: d.offsets,
                directions: d.directions,
                values: d.values,
                encoding: ColorEncoding::Linear,
            };
            (d, rest)
        })
    } else {
        postcard::take_from_bytes::<SamplesData>(payload)
    };
    let (d, rest) = decoded.map_err(|e| bad(&format!("payload (file offset 20): {e}")))?;
    if !rest.is_empty() {
        return Err(bad(&format!(
            "{} unexpected bytes after the payload's data (file offset {})",
            rest.len(),
            end - rest.len()
        )));
    }
    let v = |a: Vec<[f32; 3]>| a.into_iter().map(Vec3::from_array).collect::<Vec<_>>();
    let data_err = |e| IoError::Data {
        path: path.into(),
        source: e,
    };
    let cloud = PointCloud::new(v(d.positions), v(d.normals)).map_err(data_err)?;
    let offsets = d.offsets.into_iter().map(|o| o as usize).collect();
    let set = SampleSet::new(cloud, offsets, v(d.directions), d.values).map_err(data_err)?;
    Ok(SamplesFile {
        set,
        source: d.source,
        encoding: d.encoding,
    })
}
