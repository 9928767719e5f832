//! Parameters of the SVD backend: unchecked [`SvdParams`], checked once into [`ValidSvdParams`].

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::{Budget, Error, Result};
use serde::{Deserialize, Serialize};

use crate::fill::GridFill;
use crate::grid::MAX_GRID_SIDE;

/// How many singular triplets each channel keeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Truncation {
    /// The paper's rule: keep sigma_r >= tau * sigma_1 (tau = 0.10 for "10 %"), ties within
    /// rounding included; tau = 0 keeps every numerically non-zero singular value.
    Threshold {
        /// Relative threshold in [0, 1].
        tau: f64,
    },
    /// Keep the `k` leading non-zero singular triplets.
    Fixed {
        /// Number kept (at most min(m, n)).
        k: u32,
    },
}

/// How a view direction picks grid values at reconstruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lookup {
    /// The paper: snap (u, v) to the nearest cell centre. The default.
    Nearest,
    /// Bilinear between the four nearest cell centres (an option, never the silent default).
    Bilinear,
}

impl std::fmt::Display for Lookup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Nearest => "nearest",
            Self::Bilinear => "bilinear",
        })
    }
}

/// How a field stores its rows of U and columns of Sigma V^T (`quantize=`).
///
/// The coded forms store each value as a signed code of `b` bits (b = 8, 6, 5 or 4), with one
/// f32 weight per point, channel and kept triplet: the triplet's column of U and row of
/// Sigma V^T each coded against its largest magnitude (`docs/FORMAT.md`). In memory every
/// coded form holds its codes as bytes, so the batch kernel is the 8-bit one and reads the same
/// bytes a point for every width; the narrower widths make the file smaller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SvdQuantize {
    /// 4 bytes a value (the paper).
    #[default]
    F32,
    /// 8-bit codes (-127 to 127).
    Q8,
    /// 6-bit codes (-31 to 31), packed.
    Q6,
    /// 5-bit codes (-15 to 15), packed.
    Q5,
    /// 4-bit codes (-7 to 7), packed.
    Q4,
}

impl SvdQuantize {
    /// The names `quantize=` takes.
    pub const NAMES: [&'static str; 5] = ["f32", "q8", "q6", "q5", "q4"];
    /// Every form, in the order of [`SvdQuantize::NAMES`].
    pub const ALL: [SvdQuantize; 5] = [Self::F32, Self::Q8, Self::Q6, Self::Q5, Self::Q4];

    /// The form's name (`f32`, `q8`, `q6`, `q5`, `q4`).
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Bits per stored code; `None` for f32.
    pub fn bits(self) -> Option<u32> {
        match self {
            Self::F32 => None,
            Self::Q8 => Some(8),
            Self::Q6 => Some(6),
            Self::Q5 => Some(5),
            Self::Q4 => Some(4),
        }
    }

    /// The coded form of `bits` bits per code.
    pub fn of_bits(bits: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.bits() == Some(bits))
    }

    /// The largest code magnitude Z = 2^(b - 1) - 1 (127, 31, 15, 7); `None` for f32.
    pub fn peak_code(self) -> Option<u32> {
        self.bits().map(|b| (1 << (b - 1)) - 1)
    }
}

/// Unchecked parameters of the SVD backend. Call [`SvdParams::check`] to use them.
///
/// ```
/// use plf_svd::{SvdParams, Truncation};
/// use plf_color::ColorSpace;
/// let p = SvdParams::paper(40, 40, 20.0, ColorSpace::Yiq).check().unwrap();
/// assert_eq!(p.truncation(), Truncation::Threshold { tau: 0.2 });
/// assert!(SvdParams::paper(40, 40, 120.0, ColorSpace::Rgb).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvdParams {
    /// Grid rows m (v axis), 1..=1024.
    pub rows: usize,
    /// Grid columns n (u axis), 1..=1024.
    pub cols: usize,
    /// The truncation rule.
    pub truncation: Truncation,
    /// Optional cap on k applied to every channel, on top of the plan's budgets.
    pub k_max: Option<u32>,
    /// Reconstruction lookup.
    pub lookup: Lookup,
    /// Colour space and per-channel rank caps ([`ChannelPlan::UNLIMITED`] for none).
    pub plan: ChannelPlan,
    /// How the grid is filled from the samples (the paper: [`GridFill::Delaunay`]).
    pub fill: GridFill,
    /// Every channel of every point at the rank its truncation keeps, or each at the smallest
    /// rank within a loss of it on the point's own samples ([`Budget`]; the samples read the
    /// grid at their nearest cells).
    pub budget: Budget,
    /// How the fitted rows of U and columns of Sigma V^T are stored.
    pub quantize: SvdQuantize,
}

impl SvdParams {
    /// The paper's configuration: `rows` x `cols` grid, threshold `percent` % of sigma_1, nearest
    /// lookup; RGB keeps whatever passes the threshold on every channel, YIQ keeps it on Y and the
    /// mean only on I and Q.
    pub fn paper(rows: usize, cols: usize, percent: f64, space: ColorSpace) -> Self {
        Self {
            rows,
            cols,
            truncation: Truncation::Threshold {
                tau: percent / 100.0,
            },
            k_max: None,
            lookup: Lookup::Nearest,
            plan: ChannelPlan::paper(space, ChannelPlan::UNLIMITED),
            fill: GridFill::Delaunay,
            budget: Budget::Full,
            quantize: SvdQuantize::F32,
        }
    }

    /// Validate.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `rows`, `cols` (1..=1024), `tau` (finite, in [0, 1]),
    /// `smoothing` (finite, > 0).
    pub fn check(self) -> Result<ValidSvdParams> {
        for (name, v) in [("rows", self.rows), ("cols", self.cols)] {
            if v == 0 || v > MAX_GRID_SIDE {
                return Err(Error::InvalidParameter {
                    name,
                    reason: format!("{v} is outside 1..={MAX_GRID_SIDE}"),
                });
            }
        }
        if let Truncation::Threshold { tau } = self.truncation
            && !(tau.is_finite() && (0.0..=1.0).contains(&tau))
        {
            return Err(Error::InvalidParameter {
                name: "tau",
                reason: format!(
                    "threshold {tau} ({}%) is outside [0, 1] (0 % to 100 %)",
                    tau * 100.0
                ),
            });
        }
        if let GridFill::LeastSquares { smoothing } = self.fill
            && !(smoothing.is_finite() && smoothing > 0.0)
        {
            return Err(Error::InvalidParameter {
                name: "smoothing",
                reason: format!("{smoothing} is not a finite value > 0"),
            });
        }
        self.budget.check()?;
        Ok(ValidSvdParams(self))
    }
}

/// Parameters that passed [`SvdParams::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidSvdParams(SvdParams);

impl ValidSvdParams {
    /// Grid rows m.
    pub fn rows(&self) -> usize {
        self.0.rows
    }
    /// Grid columns n.
    pub fn cols(&self) -> usize {
        self.0.cols
    }
    /// The truncation rule.
    pub fn truncation(&self) -> Truncation {
        self.0.truncation
    }
    /// Reconstruction lookup.
    pub fn lookup(&self) -> Lookup {
        self.0.lookup
    }
    /// The cap on every channel's rank, if any.
    pub fn k_max(&self) -> Option<u32> {
        self.0.k_max
    }
    /// The grid fill.
    pub fn fill(&self) -> GridFill {
        self.0.fill
    }
    /// The per-point budget.
    pub fn budget(&self) -> Budget {
        self.0.budget
    }
    /// The channel plan.
    pub fn plan(&self) -> ChannelPlan {
        self.0.plan
    }
    /// How the field stores its factors.
    pub fn quantize(&self) -> SvdQuantize {
        self.0.quantize
    }
    /// The effective rank cap of each channel: min(plan budget, k_max, min(m, n)).
    pub fn caps(&self) -> [usize; 3] {
        let full = self.rows().min(self.cols());
        self.0.plan.budgets().map(|b| {
            let b = (b as usize).min(full);
            self.0.k_max.map_or(b, |k| b.min(k as usize))
        })
    }
}
