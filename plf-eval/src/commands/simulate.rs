//! `plf-eval simulate`.

use std::path::PathBuf;
use std::time::Instant;

use plf_io::files::check_output_dir;

use crate::dataset::write_dataset;
use crate::error::{Context, Result};
use crate::input::{DatasetArgs, Input};
use crate::simulate::simulate;

/// Simulate a scene file: per point and camera, the colour seen, computing only the effects the
/// scene lists. Prints the per-effect report; with -o, also writes the scene as a capture
/// dataset (points.ply, mesh.ply, transforms_*.json, images).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scene file (TOML; see scenes/README.md).
    pub scene: PathBuf,
    /// Write the dataset into this folder (NeRF-synthetic layout).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Print the report as JSON instead of a Markdown table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Run it.
///
/// # Errors
/// The scene's, the simulation's or the output's error.
pub fn run(a: Args) -> Result<()> {
    let input = Input::new(Some(&a.scene), &DatasetArgs::default());
    if let Some(dir) = &a.output {
        check_output_dir(dir, &input.files())?;
    }
    // The whole scene is simulated at once here: its memory is checked for that.
    let Some(s) = input.scene(usize::MAX)? else {
        return Err(crate::error::Error::usage(format!(
            "{}: not a scene file (.toml)",
            a.scene.display()
        )));
    };
    let sim = simulate(&s, a.quiet).input_at(a.scene.display())?;
    for w in &sim.report.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&sim.report).input_at("the report")?
        );
    } else {
        print!("{}", sim.report.to_markdown());
    }
    if let Some(dir) = a.output {
        let t = Instant::now();
        write_dataset(&s, &dir)?;
        eprintln!(
            "wrote {} ({} train and {} test images) in {:.2} s",
            dir.display(),
            s.cameras.len(),
            s.test_cameras.len(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
