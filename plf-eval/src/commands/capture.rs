//! `plf-eval capture`.

use std::path::PathBuf;

use plf_io::capture::{CAPTURE_ENCODING, Dataset, dataset_files};
use plf_io::files::check_output_file;
use plf_io::samples::write_samples;

use crate::error::{Context, Result};
use crate::input::DatasetArgs;

/// Capture samples from a dataset folder (NeRF-synthetic layout): per point and camera,
/// projection, facing, alpha and depth tests, bilinear sample. Prints what each test removed.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// Which transforms file: train, val or test.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// The samples file to write (.plfs), for `encode`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// How a dataset folder is read.
    #[command(flatten)]
    pub dataset_args: DatasetArgs,
}

/// Run it.
///
/// # Errors
/// The dataset's or the output's error.
pub fn run(a: Args) -> Result<()> {
    check_output_file(&a.output, &dataset_files(&a.dataset))?;
    let d = Dataset::load_with(&a.dataset, &a.split, &a.dataset_args.options())?;
    let (set, _, r) = d.capture()?;
    for w in r.warnings() {
        eprintln!("warning: {}: {w}", a.dataset.display());
    }
    let mut report = serde_json::to_value(&r).input_at("the capture report")?;
    if let (Some(o), Some(map)) = (d.orientation, report.as_object_mut()) {
        map.insert(
            "orientation".into(),
            serde_json::to_value(o).input_at("the capture report")?,
        );
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&report).input_at("the capture report")?
    );
    let source = crate::input::capture_source(&a.dataset, &a.split);
    write_samples(&a.output, &set, &source, CAPTURE_ENCODING)?;
    Ok(())
}
