//! Colour models of the point light field workspace: RGB <-> YIQ with the exact FCC NTSC
//! matrices of `docs/CONVENTIONS.md` section 5, and [`ChannelPlan`], the per-channel budget of a fit.
//!
//! ```
//! use plf_color::{rgb_to_yiq, yiq_to_rgb, ChannelPlan, ColorSpace};
//! let yiq = rgb_to_yiq([1.0, 0.5, 0.25]);
//! let back = yiq_to_rgb(yiq);
//! assert!((back[0] - 1.0).abs() < 1e-6);
//! let plan = ChannelPlan::paper_yiq(40);
//! assert_eq!(plan.budgets(), [40, 0, 0]);
//! assert_eq!(plan.space(), ColorSpace::Yiq);
//! ```
#![warn(missing_docs)]

mod encoding;

pub use encoding::{ColorEncoding, display_from_u8, display_to_u8, linear_to_srgb, srgb_to_linear};

use std::fmt;
use std::str::FromStr;

use plf_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// RGB -> YIQ, FCC NTSC (rows Y, I, Q).
pub const RGB_TO_YIQ: [[f64; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [0.5959, -0.2746, -0.3213],
    [0.2115, -0.5227, 0.3112],
];

/// YIQ -> RGB: the exact inverse of [`RGB_TO_YIQ`], computed in `f64` at compile time.
pub const YIQ_TO_RGB: [[f64; 3]; 3] = inverse3(RGB_TO_YIQ);

const fn inverse3(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    let r = 1.0 / det;
    [
        [
            c00 * r,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * r,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * r,
        ],
        [
            c01 * r,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * r,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * r,
        ],
        [
            c02 * r,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * r,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * r,
        ],
    ]
}

#[inline]
fn mul(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// RGB -> YIQ in `f32` (computed in `f64`).
#[inline]
pub fn rgb_to_yiq(rgb: [f32; 3]) -> [f32; 3] {
    mul(&RGB_TO_YIQ, rgb.map(f64::from)).map(|c| c as f32)
}

/// YIQ -> RGB in `f32` (computed in `f64`).
#[inline]
pub fn yiq_to_rgb(yiq: [f32; 3]) -> [f32; 3] {
    mul(&YIQ_TO_RGB, yiq.map(f64::from)).map(|c| c as f32)
}

/// Apply a 3 x 3 colour matrix (as [`ColorSpace::to_rgb_matrix`] returns) to a triple, in `f32`:
/// the per-point conversion of the reconstruction kernels.
#[inline]
pub fn apply3(m: &[[f32; 3]; 3], c: [f32; 3]) -> [f32; 3] {
    [
        m[0][0] * c[0] + m[0][1] * c[1] + m[0][2] * c[2],
        m[1][0] * c[0] + m[1][1] * c[1] + m[1][2] * c[2],
        m[2][0] * c[0] + m[2][1] * c[1] + m[2][2] * c[2],
    ]
}

/// The colour model in which a field's channels are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorSpace {
    /// Red, green, blue, as the samples are given.
    Rgb,
    /// FCC NTSC luminance Y and chrominance I, Q.
    Yiq,
}

impl ColorSpace {
    /// Channel names, for reports (`["R", "G", "B"]` or `["Y", "I", "Q"]`).
    pub fn channel_names(self) -> [&'static str; 3] {
        match self {
            Self::Rgb => ["R", "G", "B"],
            Self::Yiq => ["Y", "I", "Q"],
        }
    }

    /// Convert an RGB triple (f64) into this space.
    #[inline]
    pub fn from_rgb(self, rgb: [f64; 3]) -> [f64; 3] {
        match self {
            Self::Rgb => rgb,
            Self::Yiq => mul(&RGB_TO_YIQ, rgb),
        }
    }

    /// Channel `c` of RGB `values` in this space, appended to `out`: the per-channel split
    /// every fit makes of its values.
    ///
    /// # Panics
    /// When `c > 2`.
    pub fn push_channel(self, values: &[[f64; 3]], c: usize, out: &mut Vec<f64>) {
        out.extend(values.iter().map(|v| self.from_rgb(*v)[c]));
    }

    /// The 3 x 3 matrix taking this space back to RGB (`f32`, for reconstruction kernels).
    pub fn to_rgb_matrix(self) -> [[f32; 3]; 3] {
        match self {
            Self::Rgb => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Self::Yiq => YIQ_TO_RGB.map(|r| r.map(|c| c as f32)),
        }
    }

    /// Convert a triple in this space back to RGB (`f32`).
    #[inline]
    pub fn to_rgb(self, c: [f32; 3]) -> [f32; 3] {
        match self {
            Self::Rgb => c,
            Self::Yiq => yiq_to_rgb(c),
        }
    }
}

impl fmt::Display for ColorSpace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Rgb => "rgb",
            Self::Yiq => "yiq",
        })
    }
}

impl FromStr for ColorSpace {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "rgb" => Ok(Self::Rgb),
            "yiq" => Ok(Self::Yiq),
            _ => Err(Error::InvalidParameter {
                name: "color",
                reason: format!("`{s}` is not a colour space (allowed: rgb, yiq)"),
            }),
        }
    }
}

/// A budget per channel: the rank cap k for SVD, the order L for SH; the backend says which.
///
/// RGB plans give R, G and B the same budget. The paper's YIQ plan gives Y the full budget and I,
/// Q a budget of 0 (mean only for SVD, order 0 for SH). Any other per-channel budget is allowed
/// through [`ChannelPlan::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ChannelPlan {
    space: ColorSpace,
    budgets: [u32; 3],
}

impl ChannelPlan {
    /// A budget that imposes no cap (for SVD under a threshold: keep whatever passes it).
    pub const UNLIMITED: u32 = u32::MAX;

    /// Any colour space with any budget per channel.
    pub const fn new(space: ColorSpace, budgets: [u32; 3]) -> Self {
        Self { space, budgets }
    }

    /// RGB with the same budget for R, G and B.
    pub const fn rgb(budget: u32) -> Self {
        Self::new(ColorSpace::Rgb, [budget; 3])
    }

    /// The paper's YIQ plan: `budget` for Y, 0 (mean only) for I and Q.
    pub const fn paper_yiq(budget: u32) -> Self {
        Self::new(ColorSpace::Yiq, [budget, 0, 0])
    }

    /// The plan for a colour space with the paper's rule: RGB equal budgets, YIQ luminance only.
    pub const fn paper(space: ColorSpace, budget: u32) -> Self {
        match space {
            ColorSpace::Rgb => Self::rgb(budget),
            ColorSpace::Yiq => Self::paper_yiq(budget),
        }
    }

    /// The colour space the channels are fitted in.
    pub const fn space(&self) -> ColorSpace {
        self.space
    }

    /// The budget of each channel.
    pub const fn budgets(&self) -> [u32; 3] {
        self.budgets
    }
}

impl fmt::Display for ChannelPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names = self.space.channel_names();
        write!(f, "{}", self.space)?;
        for (n, b) in names.iter().zip(self.budgets) {
            if b == Self::UNLIMITED {
                write!(f, " {n}:*")?;
            } else {
                write!(f, " {n}:{b}")?;
            }
        }
        Ok(())
    }
}

/// A plan as users write it: one `CHANNEL:BUDGET` per channel, comma-separated, every channel
/// of one colour space named once in any order: `Y:4,I:1,Q:1` or `R:3,G:3,B:3` (case-insensitive).
///
/// ```
/// use plf_color::{ChannelPlan, ColorSpace};
/// let p: ChannelPlan = "Y:4,I:1,Q:1".parse().unwrap();
/// assert_eq!((p.space(), p.budgets()), (ColorSpace::Yiq, [4, 1, 1]));
/// assert!("Y:4,G:1,Q:1".parse::<ChannelPlan>().is_err());
/// ```
impl FromStr for ChannelPlan {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: String| Error::InvalidParameter {
            name: "plan",
            reason: format!("`{s}`: {why} (forms: Y:4,I:1,Q:1 or R:3,G:3,B:3)"),
        };
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(bad(format!("{} channels given, 3 needed", parts.len())));
        }
        let mut space = None;
        let mut budgets = [None; 3];
        for part in parts {
            let (name, budget) = part
                .split_once(':')
                .ok_or_else(|| bad(format!("`{part}` is not CHANNEL:BUDGET")))?;
            let name = name.trim().to_ascii_uppercase();
            let (this, index) = [ColorSpace::Rgb, ColorSpace::Yiq]
                .iter()
                .find_map(|&sp| {
                    sp.channel_names()
                        .iter()
                        .position(|n| *n == name)
                        .map(|i| (sp, i))
                })
                .ok_or_else(|| bad(format!("`{name}` is not a channel of rgb or yiq")))?;
            if space.is_some_and(|sp| sp != this) {
                return Err(bad("channels of rgb and yiq are mixed".into()));
            }
            space = Some(this);
            let b: u32 = budget
                .trim()
                .parse()
                .map_err(|_| bad(format!("budget `{budget}` of {name} is not a whole number")))?;
            if budgets[index].replace(b).is_some() {
                return Err(bad(format!("{name} is given twice")));
            }
        }
        let space = space.ok_or_else(|| bad("no channel".into()))?;
        let mut out = [0; 3];
        for (o, b) in out.iter_mut().zip(budgets) {
            *o = b.ok_or_else(|| bad("a channel is missing".into()))?;
        }
        Ok(Self::new(space, out))
    }
}

impl ChannelPlan {
    /// The plan in the form [`ChannelPlan::from_str`] reads (`Y:4,I:1,Q:1`).
    pub fn to_plan_string(&self) -> String {
        let names = self.space.channel_names();
        names
            .iter()
            .zip(self.budgets)
            .map(|(n, b)| format!("{n}:{b}"))
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// The options every backend's specification accepts besides its own: `color` (the colour
/// space, the paper's plan for it) and `plan` (a budget per channel instead).
pub const COLOR_OPTIONS: [plf_core::OptionDoc; 2] = [
    plf_core::OptionDoc {
        name: "color",
        values: "rgb|yiq",
        default: "rgb",
        help: "colour model: rgb gives R, G, B the same budget; yiq (the paper's plan) the budget for Y, the mean for I and Q",
    },
    plf_core::OptionDoc {
        name: "plan",
        values: "Y:4,I:1,Q:1 or R:3,G:3,B:3",
        default: "the colour model's paper plan",
        help: "a budget per channel instead (SVD rank caps under the threshold, SH orders)",
    },
];

/// The colour space and the optional per-channel plan of a specification's options
/// ([`COLOR_OPTIONS`]): the plan's space when a plan is given (`color`, if given too, must
/// agree), else `color`, else RGB.
///
/// # Errors
/// [`Error::InvalidSpec`] naming `spec` and the option.
pub fn color_options(
    options: &plf_core::SpecOptions,
    spec: &str,
) -> Result<(ColorSpace, Option<ChannelPlan>)> {
    let bad = |e: Error| Error::InvalidSpec {
        spec: spec.to_owned(),
        reason: e.to_string(),
    };
    let space: Option<ColorSpace> = options
        .get("color")
        .map(str::parse)
        .transpose()
        .map_err(bad)?;
    let plan: Option<ChannelPlan> = options
        .get("plan")
        .map(str::parse)
        .transpose()
        .map_err(bad)?;
    if let (Some(sp), Some(p)) = (space, plan)
        && sp != p.space()
    {
        return Err(Error::InvalidSpec {
            spec: spec.to_owned(),
            reason: format!(
                "the plan {} is in {}, not color={sp}",
                p.to_plan_string(),
                p.space()
            ),
        });
    }
    Ok((
        plan.map_or(space.unwrap_or(ColorSpace::Rgb), |p| p.space()),
        plan,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn matrices_are_the_fcc_ones_and_exact_inverses() {
        assert_eq!(RGB_TO_YIQ[0], [0.299, 0.587, 0.114]);
        for (i, row) in YIQ_TO_RGB.iter().enumerate() {
            for (j, want_one) in [0usize, 1, 2].map(|j| i == j).iter().enumerate() {
                let p: f64 = (0..3).map(|k| row[k] * RGB_TO_YIQ[k][j]).sum();
                let want = if *want_one { 1.0 } else { 0.0 };
                assert!((p - want).abs() < 8.0 * f64::EPSILON, "({i},{j}) = {p}");
            }
        }
    }

    #[test]
    fn white_has_luminance_one_and_no_chrominance() {
        let w = rgb_to_yiq([1.0; 3]);
        assert!((w[0] - 1.0).abs() < 1e-6);
        assert!(w[1].abs() < 1e-6 && w[2].abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn rgb_yiq_round_trip_within_1e6(r in 0.0f32..=1.0, g in 0.0f32..=1.0, b in 0.0f32..=1.0) {
            let back = yiq_to_rgb(rgb_to_yiq([r, g, b]));
            for (x, y) in back.iter().zip([r, g, b]) {
                prop_assert!((x - y).abs() <= 1e-6, "{back:?} vs {:?}", [r, g, b]);
            }
        }

        #[test]
        fn space_conversion_matches_the_f32_functions(r in -2.0f64..2.0, g in -2.0f64..2.0, b in -2.0f64..2.0) {
            let a = ColorSpace::Yiq.from_rgb([r, g, b]);
            let f = rgb_to_yiq([r as f32, g as f32, b as f32]);
            for (x, y) in a.iter().zip(f) {
                prop_assert!((*x as f32 - y).abs() <= 1e-5);
            }
            let m = ColorSpace::Yiq.to_rgb_matrix();
            let back: Vec<f64> = (0..3).map(|i| (0..3).map(|k| f64::from(m[i][k]) * a[k]).sum()).collect();
            for (x, y) in back.iter().zip([r, g, b]) {
                prop_assert!((x - y).abs() <= 1e-5);
            }
        }
    }

    #[test]
    fn plans() {
        assert_eq!(ChannelPlan::rgb(3).budgets(), [3; 3]);
        assert_eq!(ChannelPlan::paper(ColorSpace::Yiq, 4).budgets(), [4, 0, 0]);
        assert_eq!(ChannelPlan::paper_yiq(2).to_string(), "yiq Y:2 I:0 Q:0");
        assert_eq!(
            ChannelPlan::rgb(ChannelPlan::UNLIMITED).to_string(),
            "rgb R:* G:* B:*"
        );
        assert_eq!("YIQ".parse::<ColorSpace>().unwrap(), ColorSpace::Yiq);
        let err = "hsv".parse::<ColorSpace>().unwrap_err();
        assert!(err.to_string().contains("color"));
    }

    #[test]
    fn plans_parse_in_any_order_and_refuse_what_is_not_a_plan() {
        let p: ChannelPlan = "q:1, y:4, i:2".parse().unwrap();
        assert_eq!((p.space(), p.budgets()), (ColorSpace::Yiq, [4, 2, 1]));
        assert_eq!(p.to_plan_string(), "Y:4,I:2,Q:1");
        let p: ChannelPlan = "R:3,G:3,B:3".parse().unwrap();
        assert_eq!(p, ChannelPlan::rgb(3));
        for bad in [
            "Y:4,I:1",
            "Y:4,I:1,I:1",
            "Y:4,G:1,B:1",
            "Y:x,I:1,Q:1",
            "Y4,I:1,Q:1",
            "",
        ] {
            let e = bad.parse::<ChannelPlan>().unwrap_err().to_string();
            assert!(e.contains("plan") && e.contains(bad), "{bad}: {e}");
        }
    }

    proptest! {
        #[test]
        fn a_plan_string_reads_back_as_the_plan(yiq in any::<bool>(), a in 0u32..300, b in 0u32..300, c in 0u32..300) {
            let space = if yiq { ColorSpace::Yiq } else { ColorSpace::Rgb };
            let p = ChannelPlan::new(space, [a, b, c]);
            prop_assert_eq!(p.to_plan_string().parse::<ChannelPlan>().unwrap(), p);
        }
    }
}
