//! The size rules of the paper's Figure 3, as properties over random view-dependent fields:
//! SH size does not depend on the resampling count and grows as (l + 1)^2; SVD YIQ is smaller
//! than RGB at equal grid and threshold; SVD size grows with the grid and falls with the
//! threshold.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Representation, SampleSet, encode};
use plf_sh::{ShFitter, ShParams};
use plf_svd::{SvdFitter, SvdParams};
use plf_tests::sphere_samples;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// A coloured diffuse term and a white highlight around a random lobe: every channel varies.
fn field(lobe: Vec3, exponent: f32, tint: [f32; 3]) -> SampleSet {
    sphere_samples(12, 144, move |i, d| {
        let h = (d.dot(lobe).max(0.0)).powf(exponent);
        let diffuse = 0.3 + 0.2 * d.z + 0.02 * i as f32;
        [
            tint[0] * diffuse + h,
            tint[1] * diffuse + h,
            tint[2] * diffuse + h,
        ]
    })
}

fn svd_bytes(set: &SampleSet, grid: usize, pct: f64, space: ColorSpace) -> u64 {
    let f = SvdFitter::new(SvdParams::paper(grid, grid, pct, space).check().unwrap()).unwrap();
    encode(set, &f, &|_| {}).unwrap().0.stored_bytes()
}

fn sh_bytes(set: &SampleSet, l: u32, n: usize) -> u64 {
    let f = ShFitter::new(ShParams::paper(l, n, ColorSpace::Rgb).check().unwrap()).unwrap();
    encode(set, &f, &|_| {}).unwrap().0.stored_bytes()
}

fn lobe() -> impl Strategy<Value = Vec3> {
    (-1.0f32..1.0, 0.0f32..std::f32::consts::TAU).prop_map(|(z, a)| {
        let r = (1.0 - z * z).sqrt();
        Vec3::new(r * a.cos(), r * a.sin(), z)
    })
}

proptest! {
    // Integration tests have no lib.rs for proptest to place its regression file beside, so it
    // is named here, relative to the package root (where cargo runs tests); commit it.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/figure3_sizes.txt"))),
        ..ProptestConfig::with_cases(8)
    })]

    #[test]
    fn svd_yiq_is_smaller_than_rgb(l in lobe(), e in 4.0f32..60.0, t in prop::array::uniform3(0.2f32..0.9)) {
        let set = field(l, e, t);
        for (g, p) in [(20, 10.0), (30, 20.0)] {
            prop_assert!(svd_bytes(&set, g, p, ColorSpace::Yiq) < svd_bytes(&set, g, p, ColorSpace::Rgb));
        }
    }

    #[test]
    fn svd_size_grows_with_the_grid_and_falls_with_the_threshold(l in lobe(), e in 4.0f32..60.0, t in prop::array::uniform3(0.2f32..0.9)) {
        let set = field(l, e, t);
        prop_assert!(svd_bytes(&set, 20, 20.0, ColorSpace::Rgb) < svd_bytes(&set, 40, 20.0, ColorSpace::Rgb));
        let (a, b, c) = (svd_bytes(&set, 30, 10.0, ColorSpace::Rgb), svd_bytes(&set, 30, 20.0, ColorSpace::Rgb), svd_bytes(&set, 30, 30.0, ColorSpace::Rgb));
        prop_assert!(a >= b && b >= c, "{} {} {}", a, b, c);
    }

    #[test]
    fn sh_size_ignores_the_resampling_and_grows_as_l_plus_1_squared(l in lobe(), e in 4.0f32..60.0) {
        let set = field(l, e, [0.5, 0.4, 0.3]);
        prop_assert_eq!(sh_bytes(&set, 2, 320), sh_bytes(&set, 2, 2560));
        // 12 points x 3 channels x 4 bytes per coefficient; the coefficient array's varint
        // length prefix may grow by a byte or two.
        let base = sh_bytes(&set, 0, 320);
        for order in 1..=4u32 {
            let grown = sh_bytes(&set, order, 320) - base;
            let want = 144 * u64::from((order + 1) * (order + 1) - 1);
            prop_assert!(grown.abs_diff(want) <= 2, "order {}: {} vs {}", order, grown, want);
        }
    }
}
