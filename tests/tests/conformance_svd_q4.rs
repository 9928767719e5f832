//! The conformance suite, mounted for the SVD backend's compact form: the paper's 30 x 30 grid
//! at 10 % with its factors in 4-bit codes (`quantize=q4`), read by the lane kernel from the
//! codes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_svd::REGISTRATION;
    use plf_svd::{SvdFitter, SvdParams, SvdQuantize};

    /// As `conformance_svd`, stored in 4-bit codes.
    pub fn fitter(space: ColorSpace) -> SvdFitter {
        let mut p = SvdParams::paper(30, 30, 10.0, space);
        p.quantize = SvdQuantize::Q4;
        SvdFitter::new(p.check().unwrap()).unwrap()
    }

    /// The f32 form's 0.04 plus the codes' rounding. Per kept triplet that is at most
    /// (max|u| max|v|) / 7 (1 + 1/14), 0.077 for a triplet of magnitude 0.5, but a cell's terms
    /// are far from their bounds together: the suite's smooth fields measured 0.038 at worst
    /// (0.030 in 8-bit codes), so 0.08 leaves the codes up to 0.04.
    pub const SMOOTH_TOLERANCE: f32 = 0.08;
}

#[path = "conformance/suite.rs"]
mod suite;
