//! The conformance suite, mounted for the SVD backend.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_svd::REGISTRATION;
    use plf_svd::{SvdFitter, SvdParams};

    /// The paper's 30 x 30 grid at 10 %.
    pub fn fitter(space: ColorSpace) -> SvdFitter {
        SvdFitter::new(SvdParams::paper(30, 30, 10.0, space).check().unwrap()).unwrap()
    }

    /// Nearest-cell lookup on a 30 x 30 grid: the suite's affine field (world gradient at most
    /// 0.25 per channel) moves by at most 0.25 x half a cell diagonal (0.047) x the slope of z
    /// in (u, v) at the steepest view kept (z >= 0.3, a factor up to 3.2): 0.038. Measured
    /// worst: 0.030.
    pub const SMOOTH_TOLERANCE: f32 = 0.04;
}

#[path = "conformance/suite.rs"]
mod suite;
