//! The Gaussian-splatting PLY writer for the splats of [`crate::backends::gaussian_splatting`].

use std::io::Write;
use std::path::Path;

use plf_io::{IoError, write_atomically};

use crate::backends::gaussian_splatting::Splat;

/// Write splats as a binary little-endian Gaussian-splatting PLY, atomically.
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_splats(path: &Path, splats: &[Splat]) -> Result<(), IoError> {
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n",
        splats.len()
    );
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    names.extend((0..3).map(|i| format!("f_dc_{i}")));
    names.extend((0..45).map(|i| format!("f_rest_{i}")));
    names.push("opacity".into());
    names.extend((0..3).map(|i| format!("scale_{i}")));
    names.extend((0..4).map(|i| format!("rot_{i}")));
    for n in &names {
        header.push_str(&format!("property float {n}\n"));
    }
    header.push_str("end_header\n");
    let mut bytes = header.into_bytes();
    for s in splats {
        let vals = s
            .position
            .to_array()
            .into_iter()
            .chain(s.normal.to_array())
            .chain(s.f_dc)
            .chain(s.f_rest)
            .chain([s.opacity])
            .chain(s.scale)
            .chain(s.rot);
        for v in vals {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomically(path, |w: &mut dyn Write| {
        w.write_all(&bytes).map_err(|e| IoError::io(path, e))
    })
}
