//! Part files (`.plfpart`): one shard of a sharded encode (`plf-eval encode --shard I/N`), the
//! per-point fits of a contiguous range of the input's points, to be merged (`plf-eval merge`)
//! into the field one encode of every point writes, byte for byte.
//!
//! Layout: magic `PLFPART\x1a`, u32 version, u64 payload length, the payload (postcard of
//! [`Part`]), CRC-32 of all that precedes it (`docs/FORMAT.md`).

use std::path::Path;

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{EncodeReport, PointCloud};
use serde::{Deserialize, Serialize};

use crate::error::{IoError, Result};
use crate::framed::{unframe, write_framed};

/// Magic of a part file.
pub const PART_MAGIC: [u8; 8] = *b"PLFPART\x1a";
/// The part format version this build writes.
pub const PART_VERSION: u32 = 1;

/// The points `start..end` of `shards` contiguous ranges over `total` points: shard `index`
/// covers `index * total / shards .. (index + 1) * total / shards`, the same split on every
/// machine.
///
/// # Panics
/// When `shards` is 0 or `index >= shards`.
pub fn shard_range(index: u32, shards: u32, total: usize) -> std::ops::Range<usize> {
    assert!(index < shards, "shard {index} of {shards}");
    let at = |i: u32| (u128::from(i) * total as u128 / u128::from(shards)) as usize;
    at(index)..at(index + 1)
}

/// One shard of an encode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// The backend kind.
    pub kind: String,
    /// The backend specification (`sh:4:2560`).
    pub spec: String,
    /// Its options, as `encode -O` takes them (`SpecOptions` syntax).
    pub options: String,
    /// What the field's values are.
    pub encoding: ColorEncoding,
    /// The source the field records.
    pub source: String,
    /// The identity of the input: a digest of its points, its cameras and its description
    /// (see `plf-eval encode --shard`), the same on every machine for the same input.
    pub input: String,
    /// Points of the whole input.
    pub total_points: u64,
    /// Which shard, from 0.
    pub index: u32,
    /// Of how many.
    pub shards: u32,
    /// First point of the shard.
    pub start: u64,
    /// One past its last point.
    pub end: u64,
    /// The shard's encode report, field by field (points, samples, dropped below the horizon,
    /// without samples, single site, collinear, duplicates merged, targets).
    pub report: [u64; 8],
    /// The shard's positions.
    pub positions: Vec<[f32; 3]>,
    /// The shard's unit normals.
    pub normals: Vec<[f32; 3]>,
    /// The backend's per-point fits, serialized (`plf_core::encode_fits`).
    pub fits: Vec<u8>,
}

impl Part {
    /// The report as the core's type.
    pub fn encode_report(&self) -> EncodeReport {
        let r = self
            .report
            .map(|v| usize::try_from(v).unwrap_or(usize::MAX));
        EncodeReport {
            points: r[0],
            samples: r[1],
            dropped_below_horizon: self.report[2],
            points_without_samples: r[3],
            points_single_site: r[4],
            points_collinear: r[5],
            duplicates_merged: r[6],
            targets: r[7],
        }
    }

    /// The report's fields in the stored order.
    pub fn report_fields(r: &EncodeReport) -> [u64; 8] {
        [
            r.points as u64,
            r.samples as u64,
            r.dropped_below_horizon,
            r.points_without_samples as u64,
            r.points_single_site as u64,
            r.points_collinear as u64,
            r.duplicates_merged as u64,
            r.targets as u64,
        ]
    }

    /// The shard's cloud.
    ///
    /// # Errors
    /// The core's error for invalid points (a damaged part that passed its checksum).
    pub fn cloud(&self) -> plf_core::Result<PointCloud> {
        let v = |a: &[[f32; 3]]| a.iter().map(|&p| Vec3::from_array(p)).collect();
        PointCloud::new(v(&self.positions), v(&self.normals))
    }
}

/// Write a part atomically.
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_part(path: &Path, part: &Part) -> Result<()> {
    let payload = postcard::to_allocvec(part).map_err(|e| IoError::format(path, e.to_string()))?;
    write_framed(path, PART_MAGIC, PART_VERSION, &payload)
}

/// Read a part, checking its frame, its checksum and that its fields agree with one another
/// (range within the total, the shard's range by its index, one position and normal per
/// point).
///
/// # Errors
/// [`IoError::Format`] naming the file for a wrong magic, a newer version, a truncated or
/// damaged file, or fields that disagree; [`IoError::Limit`] for a file larger than
/// [`crate::files::max_binary_bytes`].
pub fn read_part(path: &Path) -> Result<Part> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    let (_, payload) = unframe(path, &bytes, PART_MAGIC, PART_VERSION, "part")?;
    let (part, rest): (Part, _) = postcard::take_from_bytes(payload)
        .map_err(|e| IoError::format(path, format!("payload: {e}")))?;
    let bad = |m: String| Err(IoError::format(path, m));
    if !rest.is_empty() {
        return bad(format!("{} bytes after the part's data", rest.len()));
    }
    if part.shards == 0 || part.index >= part.shards {
        return bad(format!("shard {} of {}", part.index, part.shards));
    }
    let total = usize::try_from(part.total_points).unwrap_or(usize::MAX);
    let want = shard_range(part.index, part.shards, total);
    if (part.start, part.end) != (want.start as u64, want.end as u64) {
        return bad(format!(
            "points {}..{} are not shard {} of {} over {} points ({}..{})",
            part.start, part.end, part.index, part.shards, part.total_points, want.start, want.end
        ));
    }
    let n = want.len();
    if part.positions.len() != n || part.normals.len() != n || part.report[0] != n as u64 {
        return bad(format!(
            "{} positions, {} normals and {} fitted points for a shard of {n} points",
            part.positions.len(),
            part.normals.len(),
            part.report[0]
        ));
    }
    Ok(part)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(index: u32, shards: u32, total: u64) -> Part {
        let r = shard_range(index, shards, total as usize);
        let n = r.len();
        Part {
            kind: "sh".into(),
            spec: "sh:2:2560".into(),
            options: String::new(),
            encoding: ColorEncoding::Display,
            source: "test".into(),
            input: "points 9 crc32 00000000".into(),
            total_points: total,
            index,
            shards,
            start: r.start as u64,
            end: r.end as u64,
            report: [n as u64, 0, 0, 0, 0, 0, 0, 10],
            positions: vec![[0.0, 0.0, 1.0]; n],
            normals: vec![[0.0, 0.0, 1.0]; n],
            fits: vec![1, 2, 3],
        }
    }

    #[test]
    fn a_part_reads_back_as_written_and_inconsistent_fields_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.plfpart");
        let good = part(1, 3, 9);
        write_part(&path, &good).unwrap();
        assert_eq!(read_part(&path).unwrap(), good);
        for (bad, needle) in [
            (
                Part {
                    index: 3,
                    ..good.clone()
                },
                "shard 3 of 3",
            ),
            (
                Part {
                    start: 2,
                    ..good.clone()
                },
                "are not shard 1 of 3",
            ),
            (
                Part {
                    total_points: 12,
                    ..good.clone()
                },
                "are not shard 1 of 3",
            ),
            (
                Part {
                    positions: vec![[0.0; 3]; 2],
                    ..good.clone()
                },
                "2 positions",
            ),
            (
                Part {
                    report: [4, 0, 0, 0, 0, 0, 0, 10],
                    ..good.clone()
                },
                "4 fitted points",
            ),
        ] {
            write_part(&path, &bad).unwrap();
            let e = read_part(&path).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("p.plfpart"), "{e}");
        }
        write_part(&path, &good).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        for cut in [0, 10, 24, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            assert!(read_part(&path).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn shard_ranges_cover_every_point_once_in_order() {
        for total in [0usize, 1, 7, 100, 4902, 1_000_003] {
            for shards in [1u32, 2, 3, 4, 8, 100] {
                let mut next = 0;
                for i in 0..shards {
                    let r = shard_range(i, shards, total);
                    assert_eq!(r.start, next);
                    assert!(r.len() <= total.div_ceil(shards as usize));
                    next = r.end;
                }
                assert_eq!(next, total);
            }
        }
    }
}
