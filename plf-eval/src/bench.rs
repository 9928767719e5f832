//! `plf-eval bench`: batch reconstruction at scale against this machine's memory bandwidth, and
//! `--scale`: simulation and encoding end to end at 100,000 to 1,000,000 points.

use std::hint::black_box;
use std::time::Instant;

use plf_core::glam::Vec3;
use plf_core::{PointCloud, Representation, backend_of};
use rayon::prelude::*;
use serde::Serialize;

use crate::backends::{BACKENDS, parse_spec, split_spec};
use crate::error::{Context, Error, Result};
use crate::scene::sphere_scene;
use crate::simulate::{simulate, simulate_chunks};

/// One row of the reconstruction bench.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Backend and parameters.
    pub row: String,
    /// Points in the field.
    pub points: usize,
    /// Median ns per point, one thread.
    pub ns_per_point_1t: f64,
    /// Median ns per point, all threads.
    pub ns_per_point_all: f64,
    /// Points per second, all threads.
    pub points_per_s_all: f64,
    /// Bytes of field data a reconstruction reads per point (positions, normals, coefficients).
    pub bytes_per_point: f64,
    /// Bytes a point costs as stored: its position and normal (24) and its share of the field's
    /// payload as the file holds it ([`plf_core::Representation::stored_bytes`]). About
    /// `bytes_per_point` for SH, whose batch reads all of a point as stored; less for the lobes,
    /// whose batch reads lane vectors widened from the stored form; more for SVD, whose lookup
    /// reads one cell of a point's grid.
    pub stored_bytes_per_point: f64,
    /// Bandwidth that implies on one thread, GB/s.
    pub implied_gb_s_1t: f64,
    /// Bandwidth that implies on all threads, GB/s.
    pub implied_gb_s_all: f64,
    /// Implied over measured streaming bandwidth, one thread.
    pub ratio_to_stream_1t: f64,
    /// Implied over measured streaming bandwidth, all threads.
    pub ratio_to_stream_all: f64,
    /// One-thread time over all-thread time.
    pub thread_scaling: f64,
    /// The paper's per-point time (its backend's [`plf_core::Backend::paper_ns_per_point`]: 6 us
    /// SVD, 24 us SH) over ours on all threads, where the paper reports one.
    pub speedup_vs_paper: Option<f64>,
}

/// Size in bytes of the bandwidth probe for fields of `field_bytes` bytes: four times the field,
/// at least 256 MiB (larger than any last cache level here) and at most 2 GiB, and never more
/// than a quarter of the memory budget.
pub fn probe_bytes(field_bytes: f64) -> usize {
    let lo: f64 = 256.0 * 1048576.0;
    let hi = (2048.0 * 1048576.0f64).min(plf_io::files::memory_budget() as f64 / 4.0);
    (4.0 * field_bytes).clamp(lo.min(hi), hi) as usize
}

/// Streaming read bandwidth in GB/s of a plain sum over a buffer of `bytes` bytes (see
/// [`probe_bytes`]), on one thread and on all threads: median of 5 passes after a warm-up.
pub fn stream_bandwidth(bytes: usize) -> (f64, f64) {
    let buf = vec![1.0f32; (bytes / 4).max(1 << 20)];
    let bytes = (buf.len() * 4) as f64;
    let sum1 = |s: &[f32]| -> f32 {
        let mut acc = [0.0f32; 16];
        for c in s.chunks_exact(16) {
            for k in 0..16 {
                acc[k] += c[k];
            }
        }
        acc.iter().sum()
    };
    let time = |par: bool| {
        let mut t = Vec::new();
        for i in 0..6 {
            let s = Instant::now();
            let v = if par {
                buf.par_chunks(1 << 20).map(sum1).sum::<f32>()
            } else {
                sum1(&buf)
            };
            black_box(v);
            if i > 0 {
                t.push(s.elapsed().as_secs_f64());
            }
        }
        t.sort_by(f64::total_cmp);
        bytes / t[t.len() / 2] / 1e9
    };
    (time(false), time(true))
}

/// Tile a fitted field of a few thousand points to `n` points (positions shifted per copy, the
/// same normals and coefficients), so that reconstruction can be timed on a field larger than
/// every cache without encoding a million points first.
///
/// # Errors
/// An input error naming the kind when the backend does not offer [`Representation::tiled`].
pub fn tile(
    cloud: &PointCloud,
    repr: &dyn Representation,
    n: usize,
) -> Result<(PointCloud, Box<dyn Representation>)> {
    let base = cloud.len();
    let idx = |i: usize| i % base;
    let positions = (0..n)
        .map(|i| cloud.positions()[idx(i)] * (1.0 + 1e-4 * (i / base) as f32))
        .collect();
    let normals = (0..n).map(|i| cloud.normals()[idx(i)]).collect();
    let cloud = PointCloud::new(positions, normals)?;
    let repr = repr.tiled(n).ok_or_else(|| {
        Error::input(format!(
            "`{}` fields cannot be tiled for the bench (the backend does not offer it, or the field is empty)",
            repr.kind()
        ))
    })?;
    Ok((cloud, repr))
}

/// The eye every field of the reconstruction bench is reconstructed toward.
pub const EYE: Vec3 = Vec3::new(3.0, 2.0, 4.0);

/// Bytes a batch reconstruction reads per point: position and normal, and the field's data
/// (the bench's "bytes/pt read").
pub fn bytes_touched(repr: &dyn Representation) -> f64 {
    24.0 + repr.bytes_read_per_point().unwrap_or(0.0)
}

/// Median of 9 timed runs of `f` after one warm-up run, seconds.
///
/// # Errors
/// The first error `f` returns.
pub fn median_time(f: &mut dyn FnMut() -> plf_core::Result<()>) -> plf_core::Result<f64> {
    f()?;
    let mut t = Vec::with_capacity(9);
    for _ in 0..9 {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

/// The specifications the reconstruction bench times by default: every backend's
/// [`plf_core::Backend::bench_specs`].
pub fn default_specs() -> Vec<&'static str> {
    BACKENDS
        .iter()
        .flat_map(|b| b.bench_specs.iter().copied())
        .collect()
}

/// A bench configuration, `SPEC` or `SPEC OPTIONS` (`sh:2:2560 quantize=q8`, as
/// [`split_spec`] reads it): the backend's paper options with `OPTIONS` on top.
///
/// # Errors
/// As [`parse_spec`].
pub fn parse_bench_spec(text: &str) -> plf_core::Result<Box<dyn plf_core::Encoder>> {
    let (spec, options) = split_spec(text);
    let options = backend_of(BACKENDS, spec)?.paper().with(&options.parse()?);
    parse_spec(spec, &options)
}

/// Run the reconstruction bench on fields of `n` points for each backend spec (`encode --backend`
/// syntax, RGB, fitted with its backend's paper options); returns the rows and the streaming
/// bandwidths (one thread, all threads) in GB/s.
///
/// # Errors
/// A usage error when a spec does not parse; an input error when an encode fails.
pub fn bench(n: usize, specs: &[&str]) -> Result<(Vec<BenchRow>, (f64, f64))> {
    // Every spec parses before anything is simulated or timed.
    let encoders = specs
        .iter()
        .map(|s| parse_bench_spec(s))
        .collect::<plf_core::Result<Vec<_>>>()?;
    // Positions and normals (24 bytes), the point cloud's copy and the output colours: a
    // lower bound on any field's memory, checked before anything is allocated.
    check_points(n, 60.0)?;
    let scene = sphere_scene(None)?;
    let sim = simulate(&scene, true)?;
    let fitted = encoders
        .iter()
        .map(|e| e.encode(&sim.samples, &|_| {}).map(|(r, _)| r))
        .collect::<plf_core::Result<Vec<_>>>()?;
    // The largest field per point, as stored, held twice while it is tiled.
    let base = sim.samples.point_count().max(1) as f64;
    let per_point = fitted
        .iter()
        .map(|r| r.stored_bytes() as f64 / base)
        .fold(0.0, f64::max);
    check_points(n, 60.0 + 2.0 * per_point)?;
    let stream = stream_bandwidth(probe_bytes(n as f64 * (24.0 + per_point)));
    let eye = EYE;
    let mut rows = Vec::new();
    for repr in fitted {
        let stored = 24.0 + repr.stored_bytes() as f64 / base;
        let (cloud, field) = tile(sim.samples.points(), repr.as_ref(), n)?;
        let mut out = vec![[0.0f32; 3]; n];
        let one = median_time(&mut || field.reconstruct_all(&cloud, eye, &mut out))
            .input_at(field.describe())?;
        let all = median_time(&mut || field.par_reconstruct_all(&cloud, eye, &mut out))
            .input_at(field.describe())?;
        let bpp = bytes_touched(field.as_ref());
        let (ns1, nsa) = (one * 1e9 / n as f64, all * 1e9 / n as f64);
        let paper_ns = backend_of(BACKENDS, field.kind())
            .ok()
            .and_then(|b| b.paper_ns_per_point);
        rows.push(BenchRow {
            row: field.describe(),
            points: n,
            ns_per_point_1t: ns1,
            ns_per_point_all: nsa,
            points_per_s_all: 1e9 / nsa,
            bytes_per_point: bpp,
            stored_bytes_per_point: stored,
            implied_gb_s_1t: bpp / ns1,
            implied_gb_s_all: bpp / nsa,
            ratio_to_stream_1t: bpp / ns1 / stream.0,
            ratio_to_stream_all: bpp / nsa / stream.1,
            thread_scaling: one / all,
            speedup_vs_paper: paper_ns.map(|p| p / nsa),
        });
    }
    Ok((rows, stream))
}

/// Refuse a field of `n` points at `bytes_per_point` that would not fit the memory budget.
fn check_points(n: usize, bytes_per_point: f64) -> Result<()> {
    plf_io::files::check_memory(
        "--points".as_ref(),
        &format!("{n} points x {bytes_per_point:.0} bytes per point"),
        n as f64 * bytes_per_point,
    )?;
    Ok(())
}

/// The reconstruction bench as a Markdown table.
pub fn to_markdown(rows: &[BenchRow], stream: (f64, f64), threads: usize) -> String {
    let lanes = match plf_core::lanes::lane_isa() {
        plf_core::lanes::LaneIsa::X86V3 => "AVX2 (x86-64-v3, found at run time)",
        plf_core::lanes::LaneIsa::Portable => "portable (no AVX2, or PLF_SIMD=portable)",
    };
    let mut s = format!(
        "streaming read bandwidth: {:.1} GB/s on one thread, {:.1} GB/s on {threads} threads\nSH, SVD and lobe batch lanes: {lanes}\n\n| row | points | ns/pt 1 thread | ns/pt all | Mpoints/s all | bytes/pt read | bytes/pt stored | GB/s 1t | GB/s all | of stream 1t | of stream all | thread scaling | x paper |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        stream.0, stream.1
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} |\n",
            r.row, r.points, r.ns_per_point_1t, r.ns_per_point_all, r.points_per_s_all / 1e6, r.bytes_per_point, r.stored_bytes_per_point, r.implied_gb_s_1t, r.implied_gb_s_all, r.ratio_to_stream_1t, r.ratio_to_stream_all, r.thread_scaling, r.speedup_vs_paper.map_or_else(|| "-".into(), |x| format!("{x:.0}"))
        ));
    }
    s
}

/// The configuration the scale bench encodes (with its backend's paper options): the paper's
/// smallest SH row, so that the time is the pipeline's (simulation, resampling), not a large fit.
pub const SCALE_SPEC: &str = "sh:2:320";

/// Points per chunk in the scale bench (as the default of `encode --chunk-points`).
pub const SCALE_CHUNK: usize = 65_536;

/// One end-to-end run of the sphere scene at `points` points (144 views, SH l = 2 on 320
/// directions), simulated and encoded in chunks of [`SCALE_CHUNK`] points so that memory holds
/// one chunk's samples: seconds spent simulating, seconds fitting, and the number of samples.
///
/// # Errors
/// An input error when the scene or the encode fails.
pub fn scale_once(points: usize) -> Result<(f64, f64, usize)> {
    let scene = sphere_scene(Some(points))?;
    let spec = SCALE_SPEC;
    let encoder = parse_spec(spec, &backend_of(BACKENDS, spec)?.paper())?;
    let t = Instant::now();
    let mut sim_s = 0.0;
    let mut chunks = simulate_chunks(&scene, SCALE_CHUNK, true);
    let mut timed = std::iter::from_fn(|| {
        let t = Instant::now();
        let c = chunks.next();
        sim_s += t.elapsed().as_secs_f64();
        c.map(|c| c.map(|c| c.samples))
    });
    let (repr, cloud, report) = encoder.encode_chunks(&mut timed, &|_| {})?;
    let total = t.elapsed().as_secs_f64();
    black_box((repr.point_count(), cloud.len()));
    Ok((sim_s, total - sim_s, report.samples))
}

/// Peak resident memory of this process (VmHWM), bytes, where the system reports it.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()
        .map(|kb| kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bandwidth_probe_follows_the_field_and_the_machine() {
        let quarter = plf_io::files::memory_budget() as f64 / 4.0;
        let cap = |b: f64| b.min(quarter) as usize;
        // A tiny field still gets a probe larger than any cache; a huge one at most 2 GiB.
        assert_eq!(probe_bytes(100.0), cap(256.0 * 1048576.0));
        assert_eq!(probe_bytes(1e12), cap(2048.0 * 1048576.0));
        // In between, four times the field.
        assert_eq!(probe_bytes(100e6), cap(400e6));
    }
}
