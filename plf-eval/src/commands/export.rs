//! `plf-eval export`.

use std::path::PathBuf;

use plf_io::files::check_output_file;

use crate::backends::gaussian_splatting::{ExportMethod, REFIT_DIRECTIONS, export_3dgs};
use crate::backends::registry;
use crate::error::{Context, Result};
use crate::export::{size_splats, write_splats};

/// Formats a field exports to.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Format {
    /// Gaussian-splatting PLY in display values: SH fields of order <= 3 in display values
    /// exactly, any other field refitted to degree-3 SH from its reconstruction.
    #[value(name = "3dgs")]
    Gs,
}

/// Export a field for other tools.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file.
    pub field: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: Format,
    /// The file to write.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Run it.
///
/// # Errors
/// The field's, the conversion's or the output's error.
pub fn run(a: Args) -> Result<()> {
    check_output_file(&a.output, &[&a.field])?;
    let f = plf_io::read_field(&a.field, &registry())?;
    match a.format {
        Format::Gs => {
            let (mut splats, method) =
                export_3dgs(f.representation.as_ref(), &f.points, f.encoding)
                    .input_at(a.field.display())?;
            size_splats(&mut splats, &f.points);
            write_splats(&a.output, &splats)?;
            let (n, out) = (splats.len(), a.output.display());
            match method {
                ExportMethod::Exact => eprintln!(
                    "wrote {n} Gaussians to {out}: the field's SH coefficients, converted exactly (display values)"
                ),
                ExportMethod::Refitted { reason, rms } => eprintln!(
                    "wrote {n} Gaussians to {out}: {reason}, so refitted to degree-3 SH in display values from its reconstruction at {REFIT_DIRECTIONS} directions per point (RMS refit error {rms:.4})"
                ),
            }
        }
    }
    Ok(())
}
