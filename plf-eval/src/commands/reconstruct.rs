//! `plf-eval reconstruct`.

use std::io::Write;
use std::path::{Path, PathBuf};

use plf_core::glam::Vec3;
use plf_io::IoError;
use plf_io::files::check_output_file;
use plf_io::write_atomically;

use crate::backends::registry;
use crate::error::{Context, Error, Result};

/// Reconstruct the colour of every point of a field for one eye position with the batch kernel
/// (`par_reconstruct_all`), and write the colours, one RGB row per point in the field's order
/// and in its values (`inspect` names them: display or linear).
///
/// The output's extension picks its form: `.npy` (NumPy, little-endian float32, shape (N, 3),
/// the exact bits the kernel returned) or `.csv` (a header line `r,g,b`, then shortest
/// round-trip decimals: reading them back as float32 gives the same bits).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file.
    pub field: PathBuf,
    /// The eye position in world coordinates, `X,Y,Z`.
    #[arg(long, allow_hyphen_values = true)]
    pub eye: String,
    /// The file to write: `.npy` or `.csv`.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `X,Y,Z`, three finite numbers.
///
/// # Errors
/// A usage error naming the value.
pub fn parse_eye(text: &str) -> Result<Vec3> {
    let parts: Vec<f32> = text
        .split(',')
        .map(|s| s.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| Error::usage(format!("--eye `{text}`: {e} (expected X,Y,Z)")))?;
    match parts[..] {
        [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => Ok(Vec3::new(x, y, z)),
        _ => Err(Error::usage(format!(
            "--eye `{text}`: expected three finite numbers X,Y,Z"
        ))),
    }
}

/// The NumPy `.npy` (format 1.0) header of an (N, 3) little-endian float32 array of `rows`
/// rows: magic, version, length, and the dictionary padded so that the data starts at a
/// multiple of 64 bytes.
pub fn npy_header(rows: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, 3), }}");
    // Magic (6), version (2), header length (2), then the header padded with spaces and ended
    // by a newline so that the data starts at a multiple of 64 bytes.
    let unpadded = 10 + dict.len() + 1;
    let header_len = dict.len() + 1 + (64 - unpadded % 64) % 64;
    let mut out = Vec::with_capacity(10 + header_len);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    // The header of a (N, 3) shape is far below 65,535 bytes.
    out.extend_from_slice(&u16::try_from(header_len).unwrap_or(u16::MAX).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(10 + header_len - 1, b' ');
    out.push(b'\n');
    out
}

/// The NumPy `.npy` bytes of (N, 3) float32 colours: [`npy_header`], then the values.
pub fn npy_bytes(rows: &[[f32; 3]]) -> Vec<u8> {
    let mut out = npy_header(rows.len());
    out.reserve(rows.len() * 12);
    for c in rows.iter().flatten() {
        out.extend_from_slice(&c.to_le_bytes());
    }
    out
}

fn write_colours(path: &Path, rows: &[[f32; 3]]) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let write = |w: &mut dyn Write| -> std::result::Result<(), IoError> {
        let io = |e| IoError::io(path, e);
        if ext == "npy" {
            w.write_all(&npy_bytes(rows)).map_err(io)
        } else {
            let mut s = String::with_capacity(rows.len() * 30 + 6);
            s.push_str("r,g,b\n");
            for [r, g, b] in rows {
                s.push_str(&format!("{r:?},{g:?},{b:?}\n"));
            }
            w.write_all(s.as_bytes()).map_err(io)
        }
    };
    match ext {
        "npy" | "csv" => Ok(write_atomically(path, write)?),
        _ => Err(Error::usage(format!(
            "{}: the output must end in .npy or .csv",
            path.display()
        ))),
    }
}

/// Run it.
///
/// # Errors
/// The eye's, the field's or the output's error.
pub fn run(a: Args) -> Result<()> {
    let eye = parse_eye(&a.eye)?;
    check_output_file(&a.output, &[&a.field])?;
    let f = plf_io::read_field(&a.field, &registry())?;
    let mut out = vec![[0.0f32; 3]; f.points.len()];
    f.representation
        .par_reconstruct_all(&f.points, eye, &mut out)
        .input_at(a.field.display())?;
    write_colours(&a.output, &out)?;
    eprintln!(
        "wrote the {} colours of {} ({} values) for the eye {eye} to {}",
        out.len(),
        a.field.display(),
        f.encoding,
        a.output.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_npy_header_is_padded_to_64_bytes_and_names_the_shape() {
        for n in [0, 1, 7, 1000, 123_456_789, usize::MAX] {
            let b = npy_header(n);
            let len = 10 + usize::from(u16::from_le_bytes([b[8], b[9]]));
            assert_eq!(b.len(), len);
            assert_eq!(len % 64, 0);
            let header = std::str::from_utf8(&b[10..]).unwrap();
            assert!(header.ends_with('\n'));
            assert!(header.contains(&format!("'shape': ({n}, 3)")), "{header}");
        }
        let b = npy_bytes(&[[1.0, 2.0, 3.0]]);
        let h = npy_header(1).len();
        assert_eq!(b.len(), h + 12);
        assert_eq!(&b[h..h + 4], &1.0f32.to_le_bytes());
        assert_eq!(&b[h + 8..], &3.0f32.to_le_bytes());
    }

    #[test]
    fn an_eye_is_three_finite_numbers() {
        assert_eq!(parse_eye("1,-2.5, 3").unwrap(), Vec3::new(1.0, -2.5, 3.0));
        for bad in ["1,2", "1,2,3,4", "a,b,c", "1,NaN,3", "1,inf,2", ""] {
            assert!(parse_eye(bad).is_err(), "{bad}");
        }
    }
}
