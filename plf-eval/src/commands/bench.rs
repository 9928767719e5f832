//! `plf-eval bench`.

use std::time::Instant;

use crate::bench;
use crate::error::{Context, Error, Result};

/// Batch reconstruction at scale: fields of N points (a fitted sphere tiled) for every listed
/// backend's bench configurations (RGB, each with its backend's paper options, or its defaults
/// where the paper has no such backend); one thread and all threads, median of repeated runs after a warm-up, beside this
/// machine's streaming read bandwidth. The SH, SVD and lobe batches run on AVX2 where the CPU has it (the
/// table says which lanes ran); PLF_SIMD=portable runs them on the portable lanes. Per row, the
/// bytes a point's reconstruction reads (its position and normal and what the batch reads of its
/// field as the batch lays it out in memory; the GB/s and "of stream" columns use these) and the
/// bytes it costs as stored (position and normal, 24, and its share of the field's payload as
/// the file holds it): about the same for SH, whose batch reads all of a point as stored; fewer
/// stored than read for the lobes, whose batch reads lane vectors widened from the file's
/// form; far more stored than read for SVD, whose lookup reads one cell of a point's grid. With --scale: the sphere scene simulated and encoded
/// (SH l = 2, in chunks of 65,536 points) at 100,000, 300,000 and 1,000,000 points, with time
/// and peak memory of each (each size in its own process).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Points per field (at least 1).
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub points: u64,
    /// JSON instead of a Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Run the end-to-end scale bench instead.
    #[arg(long)]
    pub scale: bool,
    /// Internal: one size of the scale bench, in this process.
    #[arg(long, hide = true)]
    pub scale_one: Option<usize>,
    /// Backends to time instead of the defaults (repeatable), in `encode --backend` syntax
    /// (`sh:L:N`, `svd:MxN:T%`, `svd:MxN:k=K`, `sg:K`), optionally followed by a space and
    /// options as `-O` takes them, on top of the backend's paper options: `"sh:4:2560
    /// quantize=q8"`.
    #[arg(long = "spec", value_name = "SPEC")]
    pub specs: Vec<String>,
}

fn json(v: &impl serde::Serialize) -> Result<String> {
    serde_json::to_string_pretty(v).input_at("the bench report")
}

/// Run it.
///
/// # Errors
/// A specification's, the encode's or a scale run's error.
pub fn run(a: Args) -> Result<()> {
    if let Some(n) = a.scale_one {
        let t = Instant::now();
        let (sim_s, enc_s, samples) = bench::scale_once(n)?;
        let v = serde_json::json!({"points": n, "samples": samples, "simulate_s": sim_s, "encode_s": enc_s, "total_s": t.elapsed().as_secs_f64(), "peak_rss_bytes": bench::peak_rss_bytes()});
        println!("{v}");
        return Ok(());
    }
    if a.scale {
        return scale(a.json);
    }
    let specs: Vec<&str> = if a.specs.is_empty() {
        bench::default_specs()
    } else {
        a.specs.iter().map(String::as_str).collect()
    };
    let points = usize::try_from(a.points).unwrap_or(usize::MAX);
    let (rows, stream) = bench::bench(points, &specs)?;
    let threads = rayon::current_num_threads();
    if a.json {
        let v = serde_json::json!({"threads": threads, "stream_gb_s_1t": stream.0, "stream_gb_s_all": stream.1, "rows": rows});
        println!("{}", json(&v)?);
    } else {
        print!("{}", bench::to_markdown(&rows, stream, threads));
    }
    Ok(())
}

/// The scale bench: each size in its own process, so that peak memory is that size's.
fn scale(as_json: bool) -> Result<()> {
    let exe = std::env::current_exe().io_at("this program's path")?;
    let mut rows = Vec::new();
    for n in [100_000usize, 300_000, 1_000_000] {
        let out = std::process::Command::new(&exe)
            .args(["bench", "--scale-one", &n.to_string()])
            .output()
            .io_at(format!("the scale run at {n} points"))?;
        if !out.status.success() {
            return Err(Error::input(format!(
                "scale run at {n} points failed: {}",
                String::from_utf8_lossy(&out.stderr)
            )));
        }
        let v: serde_json::Value =
            serde_json::from_slice(&out.stdout).input_at(format!("the scale run at {n} points"))?;
        rows.push(v);
    }
    if as_json {
        println!("{}", json(&rows)?);
        return Ok(());
    }
    println!(
        "| points | samples | simulate s | encode s | total s | peak RSS MiB |\n|---:|---:|---:|---:|---:|---:|"
    );
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    for r in &rows {
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} |",
            r["points"],
            r["samples"],
            f(&r["simulate_s"]),
            f(&r["encode_s"]),
            f(&r["total_s"]),
            f(&r["peak_rss_bytes"]) / 1048576.0
        );
    }
    Ok(())
}
