//! The conformance suite, mounted for the spherical-Gaussian backend.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_sg::REGISTRATION;
    use plf_sg::{SgFitter, SgParams};

    /// Two lobes, the refined fit.
    pub fn fitter(space: ColorSpace) -> SgFitter {
        SgFitter::new(SgParams::new(2, space).check().unwrap()).unwrap()
    }

    /// A lobe's axis and sharpness are shared by the channels, and the suite's affine field
    /// turns each channel toward a different axis (R along x, G along -y, B along z): two broad
    /// shared lobes approximate the three planes to within this (measured worst at the suite's
    /// views: 0.077; one lobe: 0.15, three: 0.03).
    pub const SMOOTH_TOLERANCE: f32 = 0.085;
}

#[path = "conformance/suite.rs"]
mod suite;
