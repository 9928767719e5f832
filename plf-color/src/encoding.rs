//! Which values a field's colour channels hold: display values (the encoding of image pixels)
//! or linear light, and the sRGB transfer function between them (`docs/CONVENTIONS.md` section 5).

use std::fmt;
use std::str::FromStr;

use plf_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// The encoding of colour values: what a sample, a coefficient and a reconstruction mean.
///
/// Photographs are [`ColorEncoding::Display`]: 8-bit sRGB maps to [0, 1] with no linearisation,
/// and fields are fitted, stored, scored and exported in those values by default, as every
/// image-based method does. [`ColorEncoding::Linear`] (linear light) is asked for by name, for
/// HDR sources. The `.plf` header records which one a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorEncoding {
    /// sRGB-encoded display values in [0, 1], as image pixels store them (the default).
    #[default]
    Display,
    /// Linear light (radiance), unbounded above.
    Linear,
}

impl ColorEncoding {
    /// The name used on the command line and in file headers (`display`, `linear`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Display => "display",
            Self::Linear => "linear",
        }
    }

    /// Convert one RGB triple from this encoding to `to`. Linear to display clamps to [0, 1]
    /// first (display values live there, as an image writer clamps); display to linear clamps
    /// its input to [0, 1]. The same encoding returns the triple unchanged.
    #[inline]
    pub fn convert(self, to: Self, rgb: [f32; 3]) -> [f32; 3] {
        match (self, to) {
            (Self::Display, Self::Linear) => rgb.map(srgb_to_linear),
            (Self::Linear, Self::Display) => rgb.map(linear_to_srgb),
            _ => rgb,
        }
    }

    /// This triple as display values: [`ColorEncoding::convert`] to display.
    #[inline]
    pub fn to_display(self, rgb: [f32; 3]) -> [f32; 3] {
        self.convert(Self::Display, rgb)
    }

    /// This triple as linear light: [`ColorEncoding::convert`] to linear.
    #[inline]
    pub fn to_linear(self, rgb: [f32; 3]) -> [f32; 3] {
        self.convert(Self::Linear, rgb)
    }
}

impl fmt::Display for ColorEncoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ColorEncoding {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "display" | "srgb" => Ok(Self::Display),
            "linear" => Ok(Self::Linear),
            _ => Err(Error::InvalidParameter {
                name: "color-space",
                reason: format!("`{s}` is not a colour encoding (allowed: display, linear)"),
            }),
        }
    }
}

/// The sRGB decoding (IEC 61966-2-1): a display value in [0, 1] (clamped) to linear light.
#[inline]
pub fn srgb_to_linear(s: f32) -> f32 {
    let s = s.clamp(0.0, 1.0);
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// The sRGB encoding (IEC 61966-2-1): linear light, clamped to [0, 1], to a display value.
#[inline]
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// An 8-bit image value as the display value it stands for (`v / 255`).
#[inline]
pub fn display_from_u8(v: u8) -> f32 {
    f32::from(v) / 255.0
}

/// A display value, clamped to [0, 1], as the nearest 8-bit image value.
#[inline]
pub fn display_to_u8(s: f32) -> u8 {
    // NaN clamps to 0 through the cast; the clamp keeps every other value in range.
    (s.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_standard_points_of_the_srgb_curve() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        // Mid grey: display 0.5 is about 21.4 % linear light (IEC 61966-2-1).
        assert!((srgb_to_linear(0.5) - 0.214_041).abs() < 1e-5);
        assert!((linear_to_srgb(0.18) - 0.461_356).abs() < 1e-5);
        // The two pieces meet at the breakpoint.
        assert!((linear_to_srgb(0.003_130_8) - 0.040_45).abs() < 1e-5);
    }

    #[test]
    fn every_8_bit_value_survives_the_round_trip_through_linear() {
        for v in 0..=255u8 {
            let lin = srgb_to_linear(display_from_u8(v));
            assert_eq!(display_to_u8(linear_to_srgb(lin)), v);
        }
    }

    #[test]
    fn encodings_parse_and_print() {
        assert_eq!(
            "Linear".parse::<ColorEncoding>().unwrap(),
            ColorEncoding::Linear
        );
        assert_eq!(
            "display".parse::<ColorEncoding>().unwrap(),
            ColorEncoding::Display
        );
        assert_eq!(ColorEncoding::default().to_string(), "display");
        let e = "gamma".parse::<ColorEncoding>().unwrap_err().to_string();
        assert!(e.contains("color-space") && e.contains("gamma"), "{e}");
    }

    proptest! {
        #[test]
        fn display_and_linear_round_trip(s in 0.0f32..=1.0) {
            let back = linear_to_srgb(srgb_to_linear(s));
            prop_assert!((back - s).abs() <= 16.0 * f32::EPSILON, "{s} -> {back}");
        }

        #[test]
        fn the_transfer_is_monotone(a in 0.0f32..=1.0, b in 0.0f32..=1.0) {
            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
            prop_assert!(srgb_to_linear(lo) <= srgb_to_linear(hi));
            prop_assert!(linear_to_srgb(lo) <= linear_to_srgb(hi));
        }

        #[test]
        fn converting_to_the_same_encoding_is_the_identity(r in -1.0f32..2.0, g in -1.0f32..2.0) {
            for e in [ColorEncoding::Display, ColorEncoding::Linear] {
                prop_assert_eq!(e.convert(e, [r, g, 0.5]), [r, g, 0.5]);
            }
        }
    }
}
