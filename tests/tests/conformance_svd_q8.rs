//! The conformance suite, mounted for the SVD backend's compact form: the paper's 30 x 30 grid
//! at 10 % with its factors in 8-bit codes (`quantize=q8`), read by the lane kernel from the
//! codes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_svd::REGISTRATION;
    use plf_svd::{SvdFitter, SvdParams, SvdQuantize};

    /// As `conformance_svd`, stored in 8-bit codes.
    pub fn fitter(space: ColorSpace) -> SvdFitter {
        let mut p = SvdParams::paper(30, 30, 10.0, space);
        p.quantize = SvdQuantize::Q8;
        SvdFitter::new(p.check().unwrap()).unwrap()
    }

    /// The f32 form's 0.04 plus the codes' rounding: per kept triplet at most (max|u| max|v|)
    /// / 127 (1 + 1/254), which the suite's smooth fields (one or two triplets of magnitude
    /// below 0.5 per channel) keep below 0.004.
    pub const SMOOTH_TOLERANCE: f32 = 0.044;
}

#[path = "conformance/suite.rs"]
mod suite;
