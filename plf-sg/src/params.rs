//! Parameters of the SG backend: unchecked [`SgParams`], checked once into [`ValidSgParams`].

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::{Budget, Error, Result};
use serde::{Deserialize, Serialize};

/// The most lobes a point may have (the fit's fixed-size systems are sized for it).
pub const MAX_LOBES: usize = 4;

/// The largest sharpness a lobe may have by default: a half-width of about 0.07 rad (4 degrees),
/// about the spacing of 144 cameras around an object.
pub const DEFAULT_MAX_SHARPNESS: f64 = 256.0;

/// The smallest sharpness a lobe may have: a lobe broader than the hemisphere.
pub const MIN_SHARPNESS: f64 = 0.25;

/// The largest `max_sharpness` accepted: beyond it exp(s (d.x - 1)) is zero for every `f32`
/// direction but the axis itself.
pub const SHARPNESS_LIMIT: f64 = 1e5;

/// How each point's lobes are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SgFit {
    /// The robust global start alone: each lobe the best of a fine hemisphere of axes times a
    /// sharpness ladder, with the mean and amplitudes by linear least squares, lobes added
    /// greedily to the residual.
    Greedy,
    /// The greedy start, then a joint Levenberg-Marquardt refinement of every lobe's axis,
    /// sharpness and amplitudes and the mean together (the default).
    Refined,
}

impl SgFit {
    /// The name in specifications (`greedy`, `refined`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Greedy => "greedy",
            Self::Refined => "refined",
        }
    }
}

/// When a lobe is kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LobeRule {
    /// Up to the plan's count, each kept if it lowers the error on the point's samples at all
    /// (beyond rounding), so flat points get none.
    Fixed,
    /// Up to the plan's count, each kept only if it lowers the error on the point's own samples
    /// by at least `margin` of what remains (`lobes=auto:0.05`): points get as many lobes as
    /// their samples call for.
    Auto {
        /// Relative error reduction a lobe must earn, in (0, 1).
        margin: f64,
    },
}

impl LobeRule {
    /// The relative margin (0 for [`LobeRule::Fixed`]).
    pub fn margin(self) -> f64 {
        match self {
            Self::Fixed => 0.0,
            Self::Auto { margin } => margin,
        }
    }
}

/// How the field's numbers are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quantize {
    /// Every number as f32 (the default).
    F32,
    /// Means and amplitudes as IEEE half floats (binary16: three significant decimals at any
    /// magnitude up to 65504, so a bright highlight costs no other point its precision), axes
    /// octahedral on two 16-bit integers, sharpness as 16-bit steps of its logarithm (within
    /// 1e-4 relative): 6 bytes per mean, 6 + two per amplitude per lobe.
    F16,
    /// Means and amplitudes as 8-bit steps of their per-channel ranges over the field, axes
    /// octahedral on two 16-bit integers (below 1e-4 rad), sharpness as 8-bit steps of its
    /// logarithm (within 1.4 %): 3 bytes per mean, 3 + one per amplitude per lobe.
    Q8,
    /// As [`Quantize::Q8`], with the amplitudes in 6-bit steps, packed (the means stay 8-bit).
    Q6,
    /// As [`Quantize::Q8`], with the amplitudes in 5-bit steps, packed.
    Q5,
    /// As [`Quantize::Q8`], with the amplitudes in 4-bit steps, packed.
    Q4,
}

impl Quantize {
    /// The names `quantize=` takes.
    pub const NAMES: [&'static str; 6] = ["f32", "f16", "q8", "q6", "q5", "q4"];
    /// Every form, in the order of [`Quantize::NAMES`].
    pub const ALL: [Quantize; 6] = [Self::F32, Self::F16, Self::Q8, Self::Q6, Self::Q5, Self::Q4];

    /// The form's name.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Bits per amplitude code of the forms of range steps; `None` for f32 and f16.
    pub fn amplitude_bits(self) -> Option<u8> {
        match self {
            Self::F32 | Self::F16 => None,
            Self::Q8 => Some(8),
            Self::Q6 => Some(6),
            Self::Q5 => Some(5),
            Self::Q4 => Some(4),
        }
    }
}

/// Unchecked parameters of the SG backend. Call [`SgParams::check`] to use them.
///
/// ```
/// use plf_sg::SgParams;
/// use plf_color::ColorSpace;
/// let p = SgParams::new(2, ColorSpace::Rgb).check().unwrap();
/// assert_eq!(p.max_lobes(), 2);
/// assert!(SgParams::new(9, ColorSpace::Rgb).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SgParams {
    /// Colour space and the lobes each channel has amplitudes for (RGB: K for every channel;
    /// the paper-style YIQ plan: K for Y, the mean only for I and Q).
    pub plan: ChannelPlan,
    /// The fit.
    pub fit: SgFit,
    /// The largest sharpness of a lobe.
    pub max_sharpness: f64,
    /// When a lobe is kept.
    pub lobes: LobeRule,
    /// How the numbers are stored.
    pub quantize: Quantize,
    /// Every point with the lobes the rule keeps, or each with the fewest lobes whose error on
    /// its samples is within a loss of that ([`Budget`]; each count's model is the fit with that
    /// many lobes, not a truncation).
    pub budget: Budget,
}

impl SgParams {
    /// `lobes` lobes per point in `space` (YIQ: on the luminance only), refined fit, default
    /// sharpness cap, fixed lobe rule.
    pub fn new(lobes: u32, space: ColorSpace) -> Self {
        Self {
            plan: ChannelPlan::paper(space, lobes),
            fit: SgFit::Refined,
            max_sharpness: DEFAULT_MAX_SHARPNESS,
            lobes: LobeRule::Fixed,
            quantize: Quantize::F32,
            budget: Budget::Full,
        }
    }

    /// Validate.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `lobes` (each channel's count at most [`MAX_LOBES`]),
    /// `max_sharpness` (finite, in [[`MIN_SHARPNESS`], [`SHARPNESS_LIMIT`]]) or `margin` (in
    /// (0, 1)).
    pub fn check(self) -> Result<ValidSgParams> {
        if let Some(&b) = self
            .plan
            .budgets()
            .iter()
            .find(|&&b| b as usize > MAX_LOBES)
        {
            return Err(Error::InvalidParameter {
                name: "lobes",
                reason: format!("{b} lobes exceed the most a point may have, {MAX_LOBES}"),
            });
        }
        let s = self.max_sharpness;
        if !(s.is_finite() && (MIN_SHARPNESS..=SHARPNESS_LIMIT).contains(&s)) {
            return Err(Error::InvalidParameter {
                name: "max_sharpness",
                reason: format!("{s} is outside [{MIN_SHARPNESS}, {SHARPNESS_LIMIT}]"),
            });
        }
        if let LobeRule::Auto { margin } = self.lobes
            && !(margin > 0.0 && margin < 1.0)
        {
            return Err(Error::InvalidParameter {
                name: "margin",
                reason: format!("{margin} is outside (0, 1)"),
            });
        }
        self.budget.check()?;
        Ok(ValidSgParams(self))
    }
}

/// Parameters that passed [`SgParams::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidSgParams(SgParams);

impl ValidSgParams {
    /// The channel plan.
    pub fn plan(&self) -> ChannelPlan {
        self.0.plan
    }
    /// The lobes each channel has amplitudes for.
    pub fn budgets(&self) -> [usize; 3] {
        self.0.plan.budgets().map(|b| b as usize)
    }
    /// The most lobes a point gets (the largest channel budget).
    pub fn max_lobes(&self) -> usize {
        self.budgets().into_iter().max().unwrap_or(0)
    }
    /// The fit.
    pub fn fit(&self) -> SgFit {
        self.0.fit
    }
    /// The sharpness cap.
    pub fn max_sharpness(&self) -> f64 {
        self.0.max_sharpness
    }
    /// The lobe rule.
    pub fn lobes(&self) -> LobeRule {
        self.0.lobes
    }
    /// How the numbers are stored.
    pub fn quantize(&self) -> Quantize {
        self.0.quantize
    }
    /// The per-point budget.
    pub fn budget(&self) -> Budget {
        self.0.budget
    }
}
