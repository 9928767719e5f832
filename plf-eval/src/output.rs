//! Writing a command's result files: images and text, atomically.

use std::path::Path;

use image::RgbaImage;
use plf_color::ColorEncoding;

use crate::error::Result;

/// Write an RGBA image as PNG, atomically (an existing FIFO or device at `path` is refused).
///
/// # Errors
/// An error naming the file.
pub fn save_image(path: &Path, img: &RgbaImage) -> Result<()> {
    Ok(crate::dataset::write_png(path, img)?)
}

/// Write text atomically (an existing FIFO or device at `path` is refused).
///
/// # Errors
/// An error naming the file.
pub fn save_text(path: &Path, text: &str) -> Result<()> {
    plf_io::write_atomically(path, |w| {
        w.write_all(text.as_bytes())
            .map_err(|e| plf_io::IoError::io(path, e))
    })?;
    Ok(())
}

/// Reconstructed colours in `encoding` as display values, in place (for images).
pub fn into_display(encoding: ColorEncoding, colours: &mut [[f32; 3]]) {
    if encoding != ColorEncoding::Display {
        for c in colours {
            *c = encoding.to_display(*c);
        }
    }
}
