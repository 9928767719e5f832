//! `plf-eval merge`.

use std::path::{Path, PathBuf};

use plf_core::{EncodeReport, PointCloud};
use plf_io::files::check_output_file;
use plf_io::part::{Part, read_part, shard_range};

use crate::backends::parse_spec;
use crate::error::{Context, Error, Result};
use crate::input::LayoutArgs;

/// Merge the part files of a sharded encode (`encode --shard I/N`) into the .plf file the
/// unsharded `encode` of the same input writes, byte for byte.
///
/// Every part must come from the same input (its identity: digests of the points, cameras and
/// description), the same backend specification, options and colour values, and the shards
/// must cover every point exactly once; a missing, doubled, foreign or damaged part is an
/// error naming it. The parts may be given in any order.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The part files (.plfpart), every shard once.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The .plf file to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// How the file is laid out.
    #[command(flatten)]
    pub layout: LayoutArgs,
}

/// The first field in which `b` differs from `a` as an encode, with both values.
fn disagreement(a: &Part, b: &Part) -> Option<(&'static str, String, String)> {
    let fields: [(&str, String, String); 7] = [
        ("input", a.input.clone(), b.input.clone()),
        ("backend", a.spec.clone(), b.spec.clone()),
        ("options", a.options.clone(), b.options.clone()),
        (
            "colour values",
            a.encoding.to_string(),
            b.encoding.to_string(),
        ),
        ("source", a.source.clone(), b.source.clone()),
        (
            "point count",
            a.total_points.to_string(),
            b.total_points.to_string(),
        ),
        ("shard count", a.shards.to_string(), b.shards.to_string()),
    ];
    fields.into_iter().find(|(_, x, y)| x != y)
}

/// Read and check the parts: one encode, every shard once. Returns them in shard order.
///
/// # Errors
/// An input error naming the part: damaged, from another encode, doubled; or naming the
/// missing shards and their points.
pub fn check_parts(paths: &[PathBuf]) -> Result<Vec<(PathBuf, Part)>> {
    let mut parts = Vec::with_capacity(paths.len());
    for p in paths {
        parts.push((p.clone(), read_part(p)?));
    }
    let Some((first_path, first)) = parts.first().cloned() else {
        return Err(Error::usage("merge: no part given"));
    };
    for (p, part) in &parts[1..] {
        if let Some((what, want, got)) = disagreement(&first, part) {
            return Err(Error::input(format!(
                "{}: not a shard of the same encode as {}: its {what} is `{got}`, not `{want}`",
                p.display(),
                first_path.display()
            )));
        }
    }
    let shards = first.shards as usize;
    let mut slots: Vec<Option<(PathBuf, Part)>> = vec![None; shards];
    for (p, part) in parts {
        let i = part.index as usize;
        if let Some((q, _)) = &slots[i] {
            return Err(Error::input(format!(
                "{} and {} are both shard {i} of {shards}: give each shard once",
                q.display(),
                p.display()
            )));
        }
        slots[i] = Some((p, part));
    }
    let total = usize::try_from(first.total_points).unwrap_or(usize::MAX);
    let missing: Vec<String> = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| {
            let r = shard_range(i as u32, first.shards, total);
            format!("shard {i} (points {}..{})", r.start, r.end)
        })
        .collect();
    if !missing.is_empty() {
        return Err(Error::input(format!(
            "merge: {} of {shards} shards missing: {}",
            missing.len(),
            missing.join(", ")
        )));
    }
    Ok(slots.into_iter().flatten().collect())
}

/// Merge checked parts (in shard order) into a field.
///
/// # Errors
/// The specification's error, a part whose fits do not decode as the backend's (naming it),
/// or the assembly's error.
pub fn merge_parts(parts: &[(PathBuf, Part)]) -> Result<(plf_io::Field, EncodeReport)> {
    let first = &parts[0].1;
    let options = first.options.parse().input_at("the parts' options")?;
    let encoder = parse_spec(&first.spec, &options)?;
    let fits: Vec<&[u8]> = parts.iter().map(|(_, p)| p.fits.as_slice()).collect();
    let representation = encoder.assemble(&fits).map_err(|e| {
        // Name the part whose fits do not decode, if one alone does not.
        let culprit = parts
            .iter()
            .find(|(_, p)| encoder.assemble(&[p.fits.as_slice()]).is_err())
            .map(|(path, _)| path.display().to_string());
        match culprit {
            Some(path) => Error::input(format!("{path}: its fits do not decode: {e}")),
            None => Error::from(e),
        }
    })?;
    let mut points = PointCloud::default();
    let mut report = EncodeReport::default();
    for (path, p) in parts {
        points.append(&p.cloud().input_at(path.display())?);
        let r = p.encode_report();
        report.points += r.points;
        report.samples += r.samples;
        report.dropped_below_horizon += r.dropped_below_horizon;
        report.points_without_samples += r.points_without_samples;
        report.points_single_site += r.points_single_site;
        report.points_collinear += r.points_collinear;
        report.duplicates_merged += r.duplicates_merged;
        report.targets = r.targets;
    }
    let field = plf_io::Field {
        points,
        representation,
        source: first.source.clone(),
        encoding: first.encoding,
    };
    Ok((field, report))
}

/// Run it.
///
/// # Errors
/// A part's error, the merge's or the output's.
pub fn run(a: Args) -> Result<()> {
    check_output_file(&a.output, &a.parts)?;
    let t = std::time::Instant::now();
    let parts = check_parts(&a.parts)?;
    let (field, report) = merge_parts(&parts)?;
    plf_io::plf::write_field_with(&a.output, &field, &a.layout.into())?;
    let bytes = std::fs::metadata(&a.output)
        .io_at(a.output.display())?
        .len();
    eprintln!(
        "merged {} shards ({} points, {} samples) in {:.2} s: {} = {bytes} bytes",
        parts.len(),
        report.points,
        report.samples,
        t.elapsed().as_secs_f64(),
        Path::new(&a.output).display()
    );
    Ok(())
}
