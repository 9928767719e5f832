//! The conformance suite, mounted for the SH backend with the sample fit (the fit `encode` uses
//! by default): least squares on the samples with the resampled sphere as a weak prior.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod backend {
    use plf_color::ColorSpace;
    pub use plf_sh::REGISTRATION;
    use plf_sh::{ShFit, ShFitter, ShParams};

    /// Order 4 on 642 directions, the sample fit with its default damping and prior.
    pub fn fitter(space: ColorSpace) -> ShFitter {
        let mut p = ShParams::paper(4, 642, space);
        p.fit = ShFit::samples();
        ShFitter::new(p.check().unwrap()).unwrap()
    }

    /// The fit follows the samples themselves, so the horizon kink of the mirror rule (which
    /// costs the projection fit 0.023 here) enters only through the weak prior; what remains is
    /// the order-4 truncation of the prior's share and the damping's bias. Measured worst at
    /// the suite's views: 0.0052, four times better than projection.
    pub const SMOOTH_TOLERANCE: f32 = 0.008;
}

#[path = "conformance/suite.rs"]
mod suite;
