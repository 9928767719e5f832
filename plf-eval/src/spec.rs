//! Backend specifications as users write them (`svd:40x40:20%`, `svd:40x40:k=3`, `sh:4:2560`)
//! and the one place that turns a specification into a fitted representation.

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::{
    EncodeReport, PointCloud, Registry, Representation, SampleSet, encode, encode_chunks,
};
use plf_sh::{BandWindow, ShFit, ShFitter, ShParams};
use plf_svd::{GridFill, Lookup, SvdFitter, SvdParams, Truncation};

/// Every backend this program links, for reading files.
pub fn registry() -> Registry {
    // Both registrations have distinct, valid kinds; this cannot fail.
    Registry::with(&[plf_svd::REGISTRATION, plf_sh::REGISTRATION]).unwrap_or_default()
}

/// Options that refine a specification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecOptions {
    /// SVD lookup.
    pub lookup: Lookup,
    /// SVD rank cap over every channel.
    pub k_max: Option<u32>,
    /// SH fit.
    pub fit: ShFit,
    /// SH band window.
    pub window: BandWindow,
    /// A budget per channel (`Y:4,I:1,Q:1`) instead of the colour space's paper plan: SVD rank
    /// caps under the threshold, or SH orders (the largest must be the specification's L).
    pub plan: Option<ChannelPlan>,
    /// SVD grid fill.
    pub fill: GridFill,
}

/// The paper's pipeline: projection fit, Delaunay fill, nearest lookup, no window, the colour
/// space's paper plan. (`encode` and matrix rows without options use the sample-faithful fits
/// instead: the SH sample fit and the SVD least-squares fill.)
impl Default for SpecOptions {
    fn default() -> Self {
        Self {
            lookup: Lookup::Nearest,
            k_max: None,
            fit: ShFit::Projection,
            window: BandWindow::None,
            plan: None,
            fill: GridFill::Delaunay,
        }
    }
}

/// A backend with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BackendSpec {
    /// Truncated SVD of a tangent-plane grid.
    Svd(SvdParams),
    /// Real spherical harmonics.
    Sh(ShParams),
}

fn err(spec: &str, why: &str) -> String {
    format!(
        "backend `{spec}`: {why} (forms: svd:MxN:T% e.g. svd:40x40:20%, svd:MxN:k=K, sh:L:N e.g. sh:4:2560)"
    )
}

impl BackendSpec {
    /// Parse a specification for a colour space.
    ///
    /// # Errors
    /// A message naming the specification, what is wrong, and the accepted forms.
    pub fn parse(spec: &str, space: ColorSpace, opts: SpecOptions) -> Result<Self, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        match parts.as_slice() {
            ["svd", grid, rule] => {
                let (m, n) = grid
                    .split_once('x')
                    .ok_or_else(|| err(spec, "grid must be MxN"))?;
                let m: usize = m
                    .parse()
                    .map_err(|_| err(spec, "grid rows are not a number"))?;
                let n: usize = n
                    .parse()
                    .map_err(|_| err(spec, "grid columns are not a number"))?;
                let truncation = if let Some(k) = rule.strip_prefix("k=") {
                    Truncation::Fixed {
                        k: k.parse().map_err(|_| err(spec, "k is not a number"))?,
                    }
                } else {
                    let t = rule
                        .strip_suffix('%')
                        .ok_or_else(|| err(spec, "threshold must end in %"))?;
                    let t: f64 = t
                        .parse()
                        .map_err(|_| err(spec, "threshold is not a number"))?;
                    Truncation::Threshold { tau: t / 100.0 }
                };
                let p = SvdParams {
                    rows: m,
                    cols: n,
                    truncation,
                    k_max: opts.k_max,
                    lookup: opts.lookup,
                    plan: opts
                        .plan
                        .unwrap_or(ChannelPlan::paper(space, ChannelPlan::UNLIMITED)),
                    fill: opts.fill,
                };
                p.check().map_err(|e| err(spec, &e.to_string()))?;
                Ok(Self::Svd(p))
            }
            ["sh", order] | ["sh", order, _] => {
                let l: u32 = order
                    .parse()
                    .map_err(|_| err(spec, "order is not a number"))?;
                let n: usize = match parts.get(2) {
                    Some(n) => n
                        .parse()
                        .map_err(|_| err(spec, "direction count is not a number"))?,
                    None => 2562,
                };
                let mut p = ShParams::paper(l, n, space);
                if let Some(plan) = opts.plan {
                    let top = plan.budgets().into_iter().max().unwrap_or(0);
                    if top != l {
                        return Err(err(
                            spec,
                            &format!(
                                "the plan {} has largest order {top}, not the specification's {l}",
                                plan.to_plan_string()
                            ),
                        ));
                    }
                    p.plan = plan;
                }
                p.fit = opts.fit;
                p.window = opts.window;
                p.check().map_err(|e| err(spec, &e.to_string()))?;
                Ok(Self::Sh(p))
            }
            _ => Err(err(spec, "unknown form")),
        }
    }

    /// Encode a sample set; `progress` is told how many points finished.
    ///
    /// # Errors
    /// The encode's error, naming the point.
    pub fn encode(
        &self,
        samples: &SampleSet,
        progress: &(dyn Fn(usize) + Sync),
    ) -> plf_core::Result<(Box<dyn Representation>, EncodeReport)> {
        match self {
            Self::Svd(p) => {
                let f = SvdFitter::new(p.check()?)?;
                let (r, rep) = encode(samples, &f, progress)?;
                Ok((Box::new(r), rep))
            }
            Self::Sh(p) => {
                let f = ShFitter::new(p.check()?)?;
                let (r, rep) = encode(samples, &f, progress)?;
                Ok((Box::new(r), rep))
            }
        }
    }

    /// Encode sample sets arriving in chunks of consecutive points
    /// ([`plf_core::encode_chunks`]: one chunk's samples in memory at a time); returns the
    /// field, the cloud of every point and the report.
    ///
    /// # Errors
    /// A chunk's error or the encode's, naming the point.
    pub fn encode_chunks(
        &self,
        chunks: impl IntoIterator<Item = plf_core::Result<SampleSet>>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> plf_core::Result<(Box<dyn Representation>, PointCloud, EncodeReport)> {
        match self {
            Self::Svd(p) => {
                let f = SvdFitter::new(p.check()?)?;
                let (r, c, rep) = encode_chunks(chunks, &f, progress)?;
                Ok((Box::new(r), c, rep))
            }
            Self::Sh(p) => {
                let f = ShFitter::new(p.check()?)?;
                let (r, c, rep) = encode_chunks(chunks, &f, progress)?;
                Ok((Box::new(r), c, rep))
            }
        }
    }
}
