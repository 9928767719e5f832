//! The SH backend's resampler and [`Fitter`].

use std::collections::HashMap;

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use plf_core::{Budget, Error, Fitter, PointInput, Resampler, Result};

use crate::basis::{ShBasis, sh_count};
use crate::field::ShField;
use crate::params::{ShFit, ValidShParams};
use crate::quant::ShQuantize;
use crate::sphere::SphereSampling;

/// Sphere directions (local frame) and their tangent-plane targets.
///
/// Each direction takes the interpolated value at its projection (u, v) = (x, y), so the lower
/// hemisphere mirrors the upper one (CONVENTIONS 4). Mirrored pairs project to the same (u, v) bit for
/// bit, so the targets are the distinct projections (about half the directions) and each
/// direction maps to one target. Targets are in serpentine row order over the disk (each next
/// to the one before), which keeps the interpolant's point location to a short walk.
#[derive(Debug, Clone)]
pub struct SphereResampler {
    sampling: SphereSampling,
    targets: Vec<[f64; 2]>,
    target_of: Vec<u32>,
}

impl SphereResampler {
    /// The resampler of a sphere sampling.
    pub fn new(sampling: SphereSampling) -> Self {
        let mut index: HashMap<(u64, u64), u32> = HashMap::new();
        let mut targets = Vec::new();
        let target_of = sampling
            .directions()
            .iter()
            .map(|d| {
                // +0.0 folds -0.0 into +0.0 so that the two share a target.
                let key = ((d[0] + 0.0).to_bits(), (d[1] + 0.0).to_bits());
                *index.entry(key).or_insert_with(|| {
                    targets.push([d[0], d[1]]);
                    (targets.len() - 1) as u32
                })
            })
            .collect::<Vec<u32>>();
        // Spatially ordered targets: serpentine rows of the disk, so that each target lies
        // next to the one before and the interpolant's point location (which starts from the
        // last site found) walks a step instead of across the triangulation.
        let bands = (targets.len() as f64).sqrt().ceil().max(1.0);
        let band = |t: &[f64; 2]| (((t[1] + 1.0) * 0.5 * bands) as i64).clamp(0, bands as i64);
        let mut order: Vec<u32> = (0..targets.len() as u32).collect();
        order.sort_by(|&a, &b| {
            let (ta, tb) = (&targets[a as usize], &targets[b as usize]);
            let (ba, bb) = (band(ta), band(tb));
            let serpentine = |b: i64, u: f64| if b % 2 == 0 { u } else { -u };
            ba.cmp(&bb)
                .then(serpentine(ba, ta[0]).total_cmp(&serpentine(bb, tb[0])))
                .then(ta[1].total_cmp(&tb[1]))
        });
        let mut rank = vec![0u32; targets.len()];
        for (new, &old) in order.iter().enumerate() {
            rank[old as usize] = new as u32;
        }
        let targets = order.iter().map(|&o| targets[o as usize]).collect();
        let target_of = target_of.iter().map(|&t| rank[t as usize]).collect();
        Self {
            sampling,
            targets,
            target_of,
        }
    }

    /// The sphere sampling.
    pub fn sampling(&self) -> &SphereSampling {
        &self.sampling
    }

    /// For each direction, the index of its target.
    pub fn target_of(&self) -> &[u32] {
        &self.target_of
    }
}

impl Resampler for SphereResampler {
    fn targets(&self) -> &[[f64; 2]] {
        &self.targets
    }
}

/// A fit as a linear map from target values to coefficients: C = P f, P row-major
/// (coefficients x targets). Every fit of this crate is linear in the data, so it is computed
/// once per encode and applied to every point as one matrix-vector product.
#[derive(Debug, Clone)]
struct FitMatrix {
    order: usize,
    rows: usize,
    cols: usize,
    p: Vec<f64>,
}

/// Fits an [`ShField`] from resampled sphere values.
///
/// ```
/// use plf_core::{encode, glam::Vec3, SampleSetBuilder};
/// use plf_sh::{ShFitter, ShParams};
/// use plf_color::ColorSpace;
///
/// let mut b = SampleSetBuilder::new();
/// b.push_point(Vec3::ZERO, Vec3::Z);
/// for (x, y) in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (-0.4, -0.4)] {
///     b.push_sample(Vec3::new(x, y, 1.0), [x + 0.5, 0.5, y + 0.5]);
/// }
/// let fitter = ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap();
/// let (field, _) = encode(&b.build().unwrap(), &fitter, &|_| {}).unwrap();
/// assert_eq!(field.directions(), 320);
/// ```
#[derive(Debug, Clone)]
pub struct ShFitter {
    params: ValidShParams,
    resampler: SphereResampler,
    /// One matrix per distinct channel order (fits of the resampled sphere).
    matrices: Vec<FitMatrix>,
    /// Index into `matrices` per channel.
    channel_matrix: [usize; 3],
    /// The fixed part of [`ShFit::Samples`] (prior and damping), when that is the fit.
    sample_fit: Option<SampleFit>,
}

/// The per-encode part of [`ShFit::Samples`] at the largest channel order M: the Gram matrix
/// and projection of the sphere's upper hemisphere (for the prior) and the damping. Lower orders use the leading blocks
/// (the basis of order L is the first (L + 1)^2 functions of order M, and neither the
/// quadrature nor the damping depends on the order).
#[derive(Debug, Clone)]
struct SampleFit {
    order: usize,
    nc: usize,
    /// (1/4pi) sum_t A_t Y(d_t) Y(d_t)^T, nc x nc row-major.
    gram: Vec<f64>,
    /// damping (l (l + 1))^2 per coefficient.
    damp: Vec<f64>,
    /// (1/4pi) sum_t A_t Y(d_t), folded onto the targets: nc x targets row-major.
    proj: Vec<f64>,
    targets: usize,
    prior: f64,
}

impl SampleFit {
    fn new(params: &ValidShParams, rs: &SphereResampler, damping: f64, prior: f64) -> Self {
        let order = params.orders().into_iter().max().unwrap_or(0);
        let nc = sh_count(order);
        let dirs = rs.sampling().directions();
        let areas = rs.sampling().areas();
        let basis = ShBasis::<f64>::new(order);
        let targets = rs.targets().len();
        let mut gram = vec![0.0; nc * nc];
        let mut proj = vec![0.0; nc * targets];
        let mut y = vec![0.0; nc];
        for (s, d) in dirs.iter().enumerate() {
            // The prior covers what cameras can see: the upper hemisphere (and half of each
            // direction on the horizon). Below it the mirror rule's values are not the field's,
            // and pulling toward them would bias the fit above; the damping and the upper
            // prior keep the lower hemisphere bounded (tested).
            let side = if d[2] > 0.0 {
                1.0
            } else if d[2] == 0.0 {
                0.5
            } else {
                continue;
            };
            basis.eval(*d, &mut y);
            let w = side * areas[s] / (4.0 * std::f64::consts::PI);
            let t = rs.target_of()[s] as usize;
            for i in 0..nc {
                proj[i * targets + t] += w * y[i];
                for j in 0..nc {
                    gram[i * nc + j] += w * y[i] * y[j];
                }
            }
        }
        let mut damp = vec![0.0; nc];
        for l in 0..=order {
            let lap = (l * (l + 1)) as f64;
            for d in &mut damp[l * l..(l + 1) * (l + 1)] {
                *d = damping * lap * lap;
            }
        }
        Self {
            order,
            nc,
            gram,
            damp,
            proj,
            targets,
            prior,
        }
    }
}

impl ShFitter {
    /// A fitter for checked parameters: builds the sphere and the fit matrices.
    ///
    /// # Errors
    /// [`Error::Numerical`] when an undamped least-squares system is singular (too few
    /// directions for the order).
    pub fn new(params: ValidShParams) -> Result<Self> {
        let sampling = SphereSampling::new(params.layout(), params.level())?;
        let resampler = SphereResampler::new(sampling);
        if let ShFit::Samples { damping, prior } = params.fit() {
            let sample_fit = SampleFit::new(&params, &resampler, damping, prior);
            return Ok(Self {
                params,
                resampler,
                matrices: Vec::new(),
                channel_matrix: [0; 3],
                sample_fit: Some(sample_fit),
            });
        }
        let mut matrices: Vec<FitMatrix> = Vec::new();
        let mut channel_matrix = [0; 3];
        for (c, &order) in params.orders().iter().enumerate() {
            channel_matrix[c] = match matrices.iter().position(|m| m.order == order) {
                Some(i) => i,
                None => {
                    matrices.push(fit_matrix(&params, &resampler, order)?);
                    matrices.len() - 1
                }
            };
        }
        Ok(Self {
            params,
            resampler,
            matrices,
            channel_matrix,
            sample_fit: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ValidShParams {
        &self.params
    }

    /// The resampler (sphere directions and targets).
    pub fn sphere(&self) -> &SphereResampler {
        &self.resampler
    }
}

fn fit_matrix(params: &ValidShParams, rs: &SphereResampler, order: usize) -> Result<FitMatrix> {
    let dirs = rs.sampling().directions();
    let n = dirs.len();
    let nc = sh_count(order);
    let basis = ShBasis::<f64>::new(order);
    // Y: n x nc, row s = basis at direction s.
    let mut y = vec![0.0; n * nc];
    for (s, d) in dirs.iter().enumerate() {
        basis.eval(*d, &mut y[s * nc..(s + 1) * nc]);
    }
    let weights: Vec<f64> = match params.fit() {
        ShFit::Projection => vec![4.0 * std::f64::consts::PI / n as f64; n],
        ShFit::Quadrature | ShFit::LeastSquares { .. } | ShFit::Samples { .. } => {
            rs.sampling().areas().to_vec()
        }
    };
    // Direction-space map M (nc x n): projection M = Y^T W; least squares
    // M = (Y^T W Y + damping D^2)^-1 Y^T W.
    let mut m = Mat::<f64>::from_fn(nc, n, |i, s| weights[s] * y[s * nc + i]);
    if let ShFit::LeastSquares { damping } = params.fit() {
        let ymat = Mat::<f64>::from_fn(n, nc, |s, i| y[s * nc + i]);
        let mut g = &m * &ymat;
        for l in 0..=order {
            let lap = (l * (l + 1)) as f64;
            for i in l * l..(l + 1) * (l + 1) {
                g[(i, i)] += damping * lap * lap;
            }
        }
        let llt = g.llt(Side::Lower).map_err(|e| Error::InvalidParameter {
            name: "fit",
            reason: if damping == 0.0 {
                format!(
                    "the least-squares normal matrix of order {order} on {n} directions is not positive definite without damping ({e:?}); use more directions or damping > 0"
                )
            } else {
                format!(
                    "the least-squares normal matrix of order {order} on {n} directions with damping {damping} is not positive definite ({e:?}); use more directions or a damping near the default {}",
                    ShFit::DEFAULT_DAMPING
                )
            },
        })?;
        m = llt.solve(&m);
    }
    // Band window, then fold directions onto their targets (mirrored pairs share one).
    let targets = rs.targets().len();
    let mut p = vec![0.0; nc * targets];
    for l in 0..=order {
        let w = params.window().factor(l, order);
        for i in l * l..(l + 1) * (l + 1) {
            for (s, &t) in rs.target_of().iter().enumerate() {
                p[i * targets + t as usize] += w * m[(i, s)];
            }
        }
    }
    Ok(FitMatrix {
        order,
        rows: nc,
        cols: targets,
        p,
    })
}

/// Per-worker scratch of the SH fitter.
#[derive(Debug, Default)]
pub struct ShScratch {
    channel: Vec<f64>,
    /// Sample fit: the basis at every sample, n x nc row-major.
    basis: Vec<f64>,
    /// Sample fit: the channel values of every sample, n x 3.
    values: Vec<[f64; 3]>,
}

/// One point's coefficients, channel after channel, and its order under an adaptive budget.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct PointSh {
    coeffs: Vec<f32>,
    order: Option<u8>,
}

impl ShFitter {
    /// [`ShFit::Samples`] for one point: per distinct channel order, the normal equations of
    /// the samples plus the fixed prior and damping, solved by Cholesky.
    fn fit_samples(
        &self,
        point: usize,
        sf: &SampleFit,
        input: &PointInput<'_>,
        s: &mut ShScratch,
    ) -> Result<PointSh> {
        let space = self.params.plan().space();
        let orders = self.params.orders();
        let nc = sf.nc;
        let n = input.local.len();
        let basis = ShBasis::<f64>::new(sf.order);
        s.basis.clear();
        s.basis.resize(n * nc, 0.0);
        for (k, d) in input.local.iter().enumerate() {
            let d = [f64::from(d.x), f64::from(d.y), f64::from(d.z)];
            basis.eval(d, &mut s.basis[k * nc..(k + 1) * nc]);
        }
        s.values.clear();
        s.values
            .extend(input.values.iter().map(|v| space.from_rgb(*v)));
        // Resampled values in the fit's colour space, channel-major, for the prior.
        s.channel.clear();
        for c in 0..3 {
            space.push_channel(input.resampled, c, &mut s.channel);
        }
        let total: usize = orders.iter().map(|&o| sh_count(o)).sum();
        let mut coeffs = vec![0.0f32; total];
        let starts = [
            0,
            sh_count(orders[0]),
            sh_count(orders[0]) + sh_count(orders[1]),
        ];
        if n == 0 && sf.prior == 0.0 {
            // No sample and no prior: zero everywhere (as an empty interpolant).
            return Ok(PointSh {
                coeffs,
                order: None,
            });
        }
        // The samples and `prior` samples' worth of the resampled sphere, as one mean: the
        // prior decides where samples are few and fades where they are many.
        let inv = 1.0 / (n as f64 + sf.prior);
        let wp = sf.prior * inv;
        let mut done = [false; 3];
        for c0 in 0..3 {
            if done[c0] {
                continue;
            }
            let order = orders[c0];
            let m = sh_count(order);
            let g = Mat::<f64>::from_fn(m, m, |i, j| {
                let data: f64 = (0..n)
                    .map(|k| s.basis[k * nc + i] * s.basis[k * nc + j])
                    .sum();
                let damp = if i == j { sf.damp[i] } else { 0.0 };
                inv * data + wp * sf.gram[i * nc + j] + damp
            });
            let channels: Vec<usize> = (c0..3).filter(|&c| orders[c] == order).collect();
            let rhs = Mat::<f64>::from_fn(m, channels.len(), |i, col| {
                let c = channels[col];
                let data: f64 = (0..n).map(|k| s.basis[k * nc + i] * s.values[k][c]).sum();
                let g_c = &s.channel[c * sf.targets..(c + 1) * sf.targets];
                let prior: f64 = sf.proj[i * sf.targets..(i + 1) * sf.targets]
                    .iter()
                    .zip(g_c)
                    .map(|(a, b)| a * b)
                    .sum();
                inv * data + wp * prior
            });
            let llt = g.llt(Side::Lower).map_err(|e| Error::Numerical {
                point,
                reason: format!(
                    "the sample fit's normal matrix of order {order} ({n} samples) is not positive definite ({e:?})"
                ),
            })?;
            let sol = llt.solve(&rhs);
            for (col, &c) in channels.iter().enumerate() {
                for l in 0..=order {
                    let w = self.params.window().factor(l, order);
                    for i in l * l..(l + 1) * (l + 1) {
                        coeffs[starts[c] + i] = (w * sol[(i, col)]) as f32;
                    }
                }
                done[c] = true;
            }
        }
        if let Some(i) = coeffs.iter().position(|c| !c.is_finite()) {
            return Err(Error::Numerical {
                point,
                reason: format!("the sample fit gave a non-finite coefficient (index {i})"),
            });
        }
        Ok(PointSh {
            coeffs,
            order: None,
        })
    }
}

impl Fitter for ShFitter {
    type Output = ShField;
    type Scratch = ShScratch;
    type PointFit = PointSh;

    fn resampler(&self) -> &dyn Resampler {
        &self.resampler
    }

    fn new_scratch(&self) -> ShScratch {
        ShScratch::default()
    }

    fn fit_point(
        &self,
        point: usize,
        input: &PointInput<'_>,
        s: &mut ShScratch,
    ) -> Result<PointSh> {
        let mut fit = self.fit_coefficients(point, input, s)?;
        if self.params.budget() != Budget::Full {
            fit.order = Some(self.adaptive_order(&fit.coeffs, input));
        }
        Ok(fit)
    }

    fn assemble(&self, fits: Vec<PointSh>) -> Result<ShField> {
        let stride: usize = self.params.orders().iter().map(|&o| sh_count(o)).sum();
        let mut coeffs = Vec::with_capacity(stride * fits.len());
        let mut orders = Vec::new();
        for f in fits {
            coeffs.extend_from_slice(&f.coeffs);
            orders.extend(f.order);
        }
        let mut field = ShField::from_parts(
            self.params.plan(),
            self.params.fit(),
            self.params.window(),
            self.params.layout(),
            self.params.level(),
            coeffs,
        )?;
        if self.params.budget() != Budget::Full {
            field = field.with_orders(self.params.budget(), orders)?;
        }
        if let Some(n) = self.params.codebook() {
            field = field.with_codebook(n)?;
        }
        match self.params.quantize() {
            ShQuantize::F32 => Ok(field),
            form => field.quantized(form),
        }
    }
}

impl ShFitter {
    /// The point's coefficients at the plan's orders, by the configured fit.
    fn fit_coefficients(
        &self,
        point: usize,
        input: &PointInput<'_>,
        s: &mut ShScratch,
    ) -> Result<PointSh> {
        if let Some(sf) = &self.sample_fit {
            return self.fit_samples(point, sf, input, s);
        }
        let resampled = input.resampled;
        let space = self.params.plan().space();
        let total: usize = self.params.orders().iter().map(|&o| sh_count(o)).sum();
        let mut coeffs = Vec::with_capacity(total);
        for (c, &mi) in self.channel_matrix.iter().enumerate() {
            let fm = &self.matrices[mi];
            s.channel.clear();
            space.push_channel(resampled, c, &mut s.channel);
            for row in fm.p.chunks_exact(fm.cols).take(fm.rows) {
                let acc: f64 = row.iter().zip(&s.channel).map(|(a, b)| a * b).sum();
                coeffs.push(acc as f32);
            }
        }
        Ok(PointSh {
            coeffs,
            order: None,
        })
    }

    /// The lowest order o whose error on the point's own samples (every channel, bands above o
    /// dropped) the budget allows ([`Budget::choose`]).
    fn adaptive_order(&self, coeffs: &[f32], input: &PointInput<'_>) -> u8 {
        let space = self.params.plan().space();
        let orders = self.params.orders();
        let top = orders.into_iter().max().unwrap_or(0);
        let basis = ShBasis::<f64>::new(top);
        let mut y = vec![0.0; sh_count(top)];
        let starts = [
            0,
            sh_count(orders[0]),
            sh_count(orders[0]) + sh_count(orders[1]),
        ];
        let mut err = vec![0.0f64; top + 1];
        let mut partial = vec![0.0f64; top + 1];
        for (d, v) in input.local.iter().zip(input.values) {
            basis.eval([f64::from(d.x), f64::from(d.y), f64::from(d.z)], &mut y);
            let v = space.from_rgb(*v);
            for c in 0..3 {
                // The channel's value with the bands up to l, for every l up to its order.
                let mut acc = 0.0;
                for (l, slot) in partial.iter_mut().enumerate().take(orders[c] + 1) {
                    for (i, &yi) in y.iter().enumerate().take((l + 1) * (l + 1)).skip(l * l) {
                        acc += f64::from(coeffs[starts[c] + i]) * yi;
                    }
                    *slot = acc;
                }
                for (o, e) in err.iter_mut().enumerate() {
                    let r = v[c] - partial[o.min(orders[c])];
                    *e += r * r;
                }
            }
        }
        self.params.budget().choose(&err) as u8
    }
}
