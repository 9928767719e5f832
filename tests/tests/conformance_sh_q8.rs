//! The conformance suite, mounted for the SH backend's compact form: the sample fit at order 4
//! with its coefficients in 8-bit codes above band 0 (`quantize=q8`), read by the lane kernel
//! from the codes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_sh::REGISTRATION;
    use plf_sh::{ShFit, ShFitter, ShParams, ShQuantize};

    /// As `conformance_sh_samples`, stored in 8-bit codes.
    pub fn fitter(space: ColorSpace) -> ShFitter {
        let mut p = ShParams::paper(4, 642, space);
        p.fit = ShFit::samples();
        p.quantize = ShQuantize::Q8;
        ShFitter::new(p.check().unwrap()).unwrap()
    }

    /// The sample fit's 0.008 plus the rounding of 24 codes per channel, each off by at most
    /// half its band's step (the band's largest |coefficient| / 127 / 2).
    pub const SMOOTH_TOLERANCE: f32 = 0.012;
}

#[path = "conformance/suite.rs"]
mod suite;
