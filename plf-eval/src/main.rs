//! `plf-eval`: simulate scenes (and, as the workspace grows, encode, render, score, compare).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use plf_eval::dataset::write_dataset;
use plf_eval::scene::Scene;
use plf_eval::simulate::simulate;

/// Point light fields: simulate scenes, and compare representations.
#[derive(Parser)]
#[command(name = "plf-eval", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene file: per point and camera, the colour seen, computing only the effects
    /// the scene lists. Prints the per-effect report (evaluations and time); with `-o`, also
    /// writes the scene as a capture dataset (points.ply, mesh.ply, transforms_*.json, images).
    Simulate {
        /// The scene file (TOML; see scenes/README.md).
        scene: PathBuf,
        /// Write the dataset into this folder (NeRF-synthetic layout).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print the report as JSON instead of a Markdown table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Simulate {
            scene,
            output,
            json,
            quiet,
        } => {
            let s = Scene::load(&scene).map_err(|e| e.to_string())?;
            let sim = simulate(&s, quiet);
            for w in &sim.report.warnings {
                eprintln!("warning: {w}");
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&sim.report).map_err(|e| e.to_string())?
                );
            } else {
                print!("{}", sim.report.to_markdown());
            }
            if let Some(dir) = output {
                let t = std::time::Instant::now();
                write_dataset(&s, &dir).map_err(|e| e.to_string())?;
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
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
