//! The conformance suite, mounted for the SVD backend with the least-squares grid fill (the
//! fill `encode` uses by default).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_svd::REGISTRATION;
    use plf_svd::{GridFill, SvdFitter, SvdParams};

    /// A 30 x 30 grid at 10 %, filled by least squares with the default smoothing.
    pub fn fitter(space: ColorSpace) -> SvdFitter {
        let mut p = SvdParams::paper(30, 30, 10.0, space);
        p.fill = GridFill::LeastSquares {
            smoothing: GridFill::DEFAULT_SMOOTHING,
        };
        SvdFitter::new(p.check().unwrap()).unwrap()
    }

    /// As the Delaunay fill: nearest-cell lookup on a 30 x 30 grid moves the affine field by up
    /// to 0.038; the membrane's pull on the gradient is small beside the data term at the
    /// default smoothing. Measured worst: 0.025 (the Delaunay fill: 0.030).
    pub const SMOOTH_TOLERANCE: f32 = 0.038;
}

#[path = "conformance/suite.rs"]
mod suite;
