//! The conformance suite, mounted for the SH backend.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_sh::REGISTRATION;
    use plf_sh::{ShFitter, ShParams};

    /// The paper's order 4 on 642 directions, projection fit.
    pub fn fitter(space: ColorSpace) -> ShFitter {
        ShFitter::new(ShParams::paper(4, 642, space).check().unwrap()).unwrap()
    }

    /// Order 4 cannot follow the kink that the mirror rule puts at the horizon (the z term of
    /// the suite's affine field becomes |z| over the sphere, whose order-4 truncation misses by
    /// a few per cent of that term's 0.1 amplitude), and equal-weight projection aliases on the
    /// subdivided icosahedron. Measured worst at the suite's views: 0.023.
    pub const SMOOTH_TOLERANCE: f32 = 0.03;
}

#[path = "conformance/suite.rs"]
mod suite;
