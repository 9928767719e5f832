//! Parameters of the SH backend: unchecked [`ShParams`], checked once into [`ValidShParams`].

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::{Budget, Error, Result};
use serde::{Deserialize, Serialize};

use crate::basis::sh_count;
use crate::quant::ShQuantize;
use crate::sphere::{MAX_LEVEL, SphereLayout, SphereSampling};

/// Highest SH order a field may store (u16 in the file; 65,536 coefficients per channel).
pub const MAX_FIELD_ORDER: u32 = 255;

/// Largest damping term damping (L (L + 1))^2 that [`ShParams::check`] accepts: far beyond any
/// useful damping (1e12 already leaves only band 0), far below overflow.
pub const MAX_DAMPING_TERM: f64 = 1e200;

/// How the coefficients are computed from the resampled sphere values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShFit {
    /// The paper: C_i = sum_s W f_s Y_i(d_s) with W = 4 pi / n.
    Projection,
    /// Projection with W_s = the area of each direction's cell (spherical Voronoi cell of a
    /// vertex, or the face of a face centre): exact weights for the non-uniform subdivision.
    Quadrature,
    /// Weighted least squares with Laplacian damping: minimise
    /// sum_s W_s (f_s - C . Y(d_s))^2 + damping sum_i (l_i (l_i + 1))^2 C_i^2, with W_s the cell
    /// areas. Damping 0 is plain least squares (exact for band-limited input); about 1e-4 to
    /// 1e-3 cures the ringing the paper reports at higher orders.
    LeastSquares {
        /// The Laplacian damping weight, >= 0.
        damping: f64,
    },
    /// A fit to the samples themselves, not to their resampling: per point, minimise
    /// [sum_s (f_s - C . Y(d_s))^2 + prior (1/4pi) sum_t A_t (g_t - C . Y(d_t))^2] / (n + prior),
    /// plus damping sum_i (l_i (l_i + 1))^2 C_i^2, with d_s the n sample directions in the local
    /// frame, and g_t the paper's resampled values at the sphere directions d_t of the upper
    /// hemisphere (cell areas A_t, halved on the horizon). The data term follows what the
    /// cameras saw, not the interpolant's facets. The prior counts as `prior` samples' worth of
    /// the Delaunay interpolant: it decides what few samples leave open (between sparse samples,
    /// toward the horizon) and fades where samples are many, so the fit cannot run off where
    /// the cameras saw little; it leaves out the lower hemisphere, whose mirrored values would
    /// bias the fit above, and there the damping and the upper prior keep the fit bounded
    /// (tested); the damping smooths. `prior` 0 is ridge least squares on the samples
    /// alone (the baseline of the matrix); a point without samples (and no prior) is zero.
    Samples {
        /// The Laplacian damping weight, >= 0.
        damping: f64,
        /// The weight of the resampled sphere, in samples' worth, >= 0 (not both 0).
        prior: f64,
    },
}

impl ShFit {
    /// The default damping of [`ShFit::LeastSquares`] when none is given.
    pub const DEFAULT_DAMPING: f64 = 1e-4;
    /// The default damping of [`ShFit::Samples`].
    pub const DEFAULT_SAMPLE_DAMPING: f64 = 1e-4;
    /// The default prior weight of [`ShFit::Samples`].
    pub const DEFAULT_PRIOR: f64 = 4.0;

    /// The sample fit with its default damping and prior.
    pub const fn samples() -> Self {
        Self::Samples {
            damping: Self::DEFAULT_SAMPLE_DAMPING,
            prior: Self::DEFAULT_PRIOR,
        }
    }

    /// A short name for reports (`projection`, `quadrature`, `least-squares`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Projection => "projection",
            Self::Quadrature => "quadrature",
            Self::LeastSquares { .. } => "least-squares",
            Self::Samples { .. } => "samples",
        }
    }
}

/// Optional per-band attenuation sigma_l applied after any fit (band l of order L).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BandWindow {
    /// sigma_l = 1.
    None,
    /// sigma_l = (1 + cos(pi l / (L + 1))) / 2.
    Hann,
    /// sigma_l = sinc(l / (L + 1)) = sin(pi l / (L + 1)) / (pi l / (L + 1)).
    Lanczos,
}

impl BandWindow {
    /// The factor of band `l` in a fit of order `order`.
    pub fn factor(self, l: usize, order: usize) -> f64 {
        let t = std::f64::consts::PI * l as f64 / (order as f64 + 1.0);
        match self {
            Self::None => 1.0,
            Self::Hann => 0.5 * (1.0 + t.cos()),
            Self::Lanczos => {
                if l == 0 {
                    1.0
                } else {
                    t.sin() / t
                }
            }
        }
    }
}

/// Unchecked parameters of the SH backend. Call [`ShParams::check`] to use them.
///
/// ```
/// use plf_sh::{ShParams, SphereLayout};
/// use plf_color::ColorSpace;
/// let p = ShParams::paper(4, 2560, ColorSpace::Rgb).check().unwrap();
/// assert_eq!(p.directions(), 2562); // the nearest subdivision level
/// assert_eq!(p.layout(), SphereLayout::Vertices);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShParams {
    /// Colour space and SH order per channel.
    pub plan: ChannelPlan,
    /// About how many sphere directions to resample at; the nearest subdivision level is used.
    pub directions: usize,
    /// The fit.
    pub fit: ShFit,
    /// The band window.
    pub window: BandWindow,
    /// The form the coefficients are stored and read in (rounded after the fit).
    pub quantize: ShQuantize,
    /// Every point at the plan's orders, or each at the lowest order its own samples allow
    /// ([`Budget`]: a point keeps the lowest order within the loss of the plan's on its own
    /// samples, with the bands above it dropped from the fit).
    pub budget: Budget,
    /// The bands above the mean as the index of one of at most this many codebook entries
    /// (k-means over the points' coefficients; 2 to 65536), band 0 in 16-bit codes; `None`
    /// stores every coefficient. Needs the `f32` form and the full budget.
    pub codebook: Option<usize>,
}

impl ShParams {
    /// The paper's configuration: order `order` (RGB: every channel; YIQ: Y, with I and Q at
    /// order 0), about `directions` sphere directions, projection fit, no window.
    pub fn paper(order: u32, directions: usize, space: ColorSpace) -> Self {
        Self {
            plan: ChannelPlan::paper(space, order),
            directions,
            fit: ShFit::Projection,
            window: BandWindow::None,
            quantize: ShQuantize::F32,
            budget: Budget::Full,
            codebook: None,
        }
    }

    /// Validate.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `order` (each channel's, at most [`MAX_FIELD_ORDER`]),
    /// `directions` (1 to the largest level; for least squares at least (L + 1)^2), or
    /// `damping` (finite, >= 0, and damping (L (L + 1))^2 at most [`MAX_DAMPING_TERM`]).
    pub fn check(self) -> Result<ValidShParams> {
        for (c, &b) in self.plan.budgets().iter().enumerate() {
            if b > MAX_FIELD_ORDER {
                return Err(Error::InvalidParameter {
                    name: "order",
                    reason: format!(
                        "channel {} order {} exceeds {MAX_FIELD_ORDER}",
                        self.plan.space().channel_names()[c],
                        if b == ChannelPlan::UNLIMITED {
                            "unlimited".to_owned()
                        } else {
                            b.to_string()
                        }
                    ),
                });
            }
        }
        let largest = SphereSampling::count(SphereLayout::FaceCentres, MAX_LEVEL);
        if self.directions == 0 || self.directions > largest {
            return Err(Error::InvalidParameter {
                name: "directions",
                reason: format!("{} is outside 1..={largest}", self.directions),
            });
        }
        let (layout, level) = SphereSampling::nearest(self.directions);
        let n = SphereSampling::count(layout, level);
        let max_order = self.plan.budgets().into_iter().max().unwrap_or(0) as usize;
        if let ShFit::Samples { damping, prior } = self.fit {
            check_damping(damping, max_order)?;
            if !(prior.is_finite() && prior >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: "prior",
                    reason: format!("{prior} is not a finite value >= 0"),
                });
            }
            if damping == 0.0 && prior == 0.0 {
                return Err(Error::InvalidParameter {
                    name: "damping",
                    reason: "the sample fit needs damping > 0 or prior > 0: with neither, a point seen by fewer cameras than (L + 1)^2 has no unique fit".into(),
                });
            }
            if damping == 0.0 && n < sh_count(max_order) {
                return Err(Error::InvalidParameter {
                    name: "directions",
                    reason: format!(
                        "an undamped sample fit of order {max_order} leans on the prior, which needs at least {} directions, got {n}",
                        sh_count(max_order)
                    ),
                });
            }
        }
        if let ShFit::LeastSquares { damping } = self.fit {
            check_damping(damping, max_order)?;
            if damping == 0.0 && n < sh_count(max_order) {
                return Err(Error::InvalidParameter {
                    name: "directions",
                    reason: format!(
                        "undamped least squares of order {max_order} needs at least {} directions, got {n}",
                        sh_count(max_order)
                    ),
                });
            }
        }
        self.budget.check()?;
        if let Some(n) = self.codebook {
            let reason = if !(2..=crate::codebook::MAX_ENTRIES).contains(&n) {
                Some(format!(
                    "{n} entries is outside 2..={}",
                    crate::codebook::MAX_ENTRIES
                ))
            } else if max_order == 0 {
                Some("order 0 has no band above the mean to put in a codebook".to_owned())
            } else if self.quantize != ShQuantize::F32 || self.budget != Budget::Full {
                Some("a codebook takes the f32 form and the full budget (its entries are f32, every point indexes one)".to_owned())
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(Error::InvalidParameter {
                    name: "codebook",
                    reason,
                });
            }
        }
        Ok(ValidShParams {
            params: self,
            layout,
            level,
        })
    }
}

/// A damping weight that is finite, >= 0 and small enough that damping (L (L + 1))^2 stays
/// below [`MAX_DAMPING_TERM`] (past 1e12 it already zeroes every band above 0, and near
/// f64::MAX it overflows to infinity).
fn check_damping(damping: f64, max_order: usize) -> Result<()> {
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "damping",
            reason: format!("{damping} is not a finite value >= 0"),
        });
    }
    let lap = (max_order * (max_order + 1)) as f64;
    if damping * lap * lap > MAX_DAMPING_TERM {
        return Err(Error::InvalidParameter {
            name: "damping",
            reason: format!(
                "{damping} is too large: damping (L (L + 1))^2 = {:e} exceeds {MAX_DAMPING_TERM:e} at order {max_order}; the default is {}",
                damping * lap * lap,
                ShFit::DEFAULT_DAMPING
            ),
        });
    }
    Ok(())
}

/// Parameters that passed [`ShParams::check`], with the sphere level resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidShParams {
    params: ShParams,
    layout: SphereLayout,
    level: u32,
}

impl ValidShParams {
    /// The channel plan (orders per channel).
    pub fn plan(&self) -> ChannelPlan {
        self.params.plan
    }
    /// Orders per channel.
    pub fn orders(&self) -> [usize; 3] {
        self.params.plan.budgets().map(|b| b as usize)
    }
    /// The fit.
    pub fn fit(&self) -> ShFit {
        self.params.fit
    }
    /// The band window.
    pub fn window(&self) -> BandWindow {
        self.params.window
    }
    /// The form the coefficients are stored in.
    pub fn quantize(&self) -> ShQuantize {
        self.params.quantize
    }
    /// The per-point budget.
    pub fn budget(&self) -> Budget {
        self.params.budget
    }
    /// The codebook's largest entry count, if the bands above the mean go into one.
    pub fn codebook(&self) -> Option<usize> {
        self.params.codebook
    }
    /// The sphere layout chosen.
    pub fn layout(&self) -> SphereLayout {
        self.layout
    }
    /// The subdivision level chosen.
    pub fn level(&self) -> u32 {
        self.level
    }
    /// The actual number of sphere directions.
    pub fn directions(&self) -> usize {
        SphereSampling::count(self.layout, self.level)
    }
    /// The number asked for.
    pub fn requested_directions(&self) -> usize {
        self.params.directions
    }
}
