//! The fit: per point, to the raw samples in the field's values, a mean colour and up to K
//! lobes. A robust global start (each lobe the best of a fine hemisphere of axes times a
//! sharpness ladder, the mean and amplitudes by linear least squares on the residual), lobes
//! added greedily, then a joint Levenberg-Marquardt refinement of every lobe's axis, sharpness
//! and amplitudes and the mean, on fixed-size, stack-allocated nalgebra systems. A lobe is kept
//! only if it lowers the error on the point's own samples by the rule's margin and at least
//! [`MIN_SUPPORT`] samples see it at half its peak or more, so flat points get none and sparse
//! or clustered samples cannot produce razor-thin or runaway lobes.

use nalgebra::{SMatrix, SVector};
use plf_core::glam::Vec3;
use plf_core::{Budget, Fitter, PointInput, Resampler, Result};

use crate::field::{Lobe, PointSg, SgField, active};
use crate::params::{MAX_LOBES, MIN_SHARPNESS, Quantize, SgFit, ValidSgParams};

/// Candidate axes of the global start: a Fibonacci set over the upper hemisphere.
pub const CANDIDATE_AXES: usize = 256;

/// The sharpness ladder of the global start (each four times the last, so each level's values
/// are the previous level's squared twice), capped at the field's `max_sharpness`.
const LADDER: [f64; 7] = [0.25, 1.0, 4.0, 16.0, 64.0, 256.0, 1024.0];

/// Amplitude ridge per sample: keeps cancelling or tail-fitted lobes from growing huge.
pub const RIDGE: f64 = 1e-3;

/// A lobe must lower the sum of squared errors by more than this per residual (an RMS of
/// 1e-4, below any 8-bit step) besides the rule's margin.
const ABS_FLOOR: f64 = 1e-8;

/// Samples that must see a lobe at half its peak or more for it to be kept.
pub const MIN_SUPPORT: usize = 1;

/// Levenberg-Marquardt iterations per refinement, at most.
const MAX_ITERATIONS: usize = 40;

/// Parameters of the largest refinement: the mean, and per lobe two axis offsets, the log
/// sharpness and three amplitudes.
const P_MAX: usize = 3 + MAX_LOBES * 6;

type Mat = SMatrix<f64, P_MAX, P_MAX>;
type Vect = SVector<f64, P_MAX>;

/// A lobe during the fit (f64): unit axis, log sharpness, amplitude per channel.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lf {
    axis: [f64; 3],
    t: f64,
    a: [f64; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        a.map(|x| x / l)
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// Two unit tangents of a unit axis (Duff et al. 2017 in f64), for the axis updates.
fn tangents(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let sign = 1.0f64.copysign(n[2]);
    let a = -1.0 / (sign + n[2]);
    let b = n[0] * n[1] * a;
    (
        [1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]],
        [b, sign + n[1] * n[1] * a, -n[1]],
    )
}

/// No resampling: the fit reads the samples themselves.
#[derive(Debug)]
struct NoTargets;

impl Resampler for NoTargets {
    fn targets(&self) -> &[[f64; 2]] {
        &[]
    }
}

/// The SG fitter ([`Fitter`]) for [`plf_core::encode`].
#[derive(Debug)]
pub struct SgFitter {
    params: ValidSgParams,
    axes: Vec<[f64; 3]>,
    ladder: Vec<f64>,
    resampler: NoTargets,
}

/// Per-worker scratch space of [`SgFitter`].
#[derive(Debug, Default)]
pub struct SgScratch {
    dirs: Vec<[f64; 3]>,
    values: Vec<[f64; 3]>,
    residual: Vec<[f64; 3]>,
    g: Vec<f64>,
}

impl SgFitter {
    /// A fitter for checked parameters.
    ///
    /// # Errors
    /// None today; the signature matches the other backends' fitters.
    pub fn new(params: ValidSgParams) -> Result<Self> {
        let axes = (0..CANDIDATE_AXES)
            .map(|i| {
                let z = 1.0 - (i as f64 + 0.5) / CANDIDATE_AXES as f64;
                let a = i as f64 * std::f64::consts::PI * (3.0 - 5.0f64.sqrt());
                let r = (1.0 - z * z).max(0.0).sqrt();
                [r * a.cos(), r * a.sin(), z]
            })
            .collect();
        let ladder = LADDER
            .iter()
            .copied()
            .filter(|&s| s <= params.max_sharpness())
            .collect();
        Ok(Self {
            params,
            axes,
            ladder,
            resampler: NoTargets,
        })
    }

    /// The parameters.
    pub fn params(&self) -> ValidSgParams {
        self.params
    }

    fn bounds(&self) -> (f64, f64) {
        (MIN_SHARPNESS.ln(), self.params.max_sharpness().ln())
    }

    /// The sum of squared errors of a model over the samples, and the model's residuals.
    fn residuals(&self, s: &mut SgScratch, mu: [f64; 3], lobes: &[Lf]) -> f64 {
        let budgets = self.params.budgets();
        s.residual.clear();
        let mut sse = 0.0;
        for (d, v) in s.dirs.iter().zip(&s.values) {
            let mut m = mu;
            for (j, l) in lobes.iter().enumerate() {
                let g = (l.t.exp() * (dot(*d, l.axis) - 1.0)).exp();
                for c in active(budgets, j) {
                    m[c] += l.a[c] * g;
                }
            }
            let r = [v[0] - m[0], v[1] - m[1], v[2] - m[2]];
            sse += dot(r, r);
            s.residual.push(r);
        }
        sse
    }

    fn penalty(lobes: &[Lf], ridge: f64) -> f64 {
        ridge * lobes.iter().map(|l| dot(l.a, l.a)).sum::<f64>()
    }

    /// The samples that see `l` at half its peak or more.
    fn support(dirs: &[[f64; 3]], l: &Lf) -> usize {
        let s = l.t.exp();
        dirs.iter()
            .filter(|d| s * (dot(**d, l.axis) - 1.0) >= -std::f64::consts::LN_2)
            .count()
    }

    /// The global start of lobe `j`: the candidate axis and ladder sharpness whose lobe, fitted
    /// with a shift of the mean to the current residual by linear least squares, lowers the
    /// error most. Returns the lobe and the shift of the mean.
    fn start(&self, s: &mut SgScratch, j: usize, ridge: f64) -> Option<(Lf, [f64; 3])> {
        let act: Vec<usize> = active(self.params.budgets(), j).collect();
        let n = s.dirs.len() as f64;
        let mut best: Option<(f64, Lf, [f64; 3])> = None;
        for &axis in &self.axes {
            s.g.clear();
            s.g.extend(
                s.dirs
                    .iter()
                    .map(|d| (LADDER[0] * (dot(*d, axis) - 1.0)).exp()),
            );
            for (level, &sharp) in self.ladder.iter().enumerate() {
                if level > 0 {
                    for g in &mut s.g {
                        *g = (*g * *g) * (*g * *g);
                    }
                }
                let mean = s.g.iter().sum::<f64>() / n;
                let mut gg = ridge;
                let mut num = [0.0f64; 3];
                for (g, r) in s.g.iter().zip(&s.residual) {
                    let gc = g - mean;
                    gg += gc * gc;
                    for &c in &act {
                        num[c] += gc * r[c];
                    }
                }
                let gain: f64 = act.iter().map(|&c| num[c] * num[c]).sum::<f64>() / gg;
                if best.as_ref().is_none_or(|b| gain > b.0)
                    && s.g.iter().filter(|&&g| g >= 0.5).count() >= MIN_SUPPORT
                {
                    let a = num.map(|x| x / gg);
                    let shift = a.map(|x| -x * mean);
                    let lobe = Lf {
                        axis,
                        t: sharp.ln(),
                        a,
                    };
                    best = Some((gain, lobe, shift));
                }
            }
        }
        best.filter(|b| b.0 > 0.0).map(|(_, l, shift)| (l, shift))
    }

    /// Joint Levenberg-Marquardt refinement of the mean and every lobe (axis by two tangent
    /// offsets, log sharpness, amplitudes), on the sum of squared errors plus the amplitude
    /// ridge. Never a singular solve: the damping grows until the Cholesky factorisation holds.
    fn refine(&self, s: &mut SgScratch, mu: &mut [f64; 3], lobes: &mut [Lf], ridge: f64) {
        let budgets = self.params.budgets();
        let (t_lo, t_hi) = self.bounds();
        // Parameter layout: mean 0..3, then per lobe [alpha, beta, t, active amplitudes].
        let mut base = [0usize; MAX_LOBES];
        let mut p = 3;
        for (j, b) in base.iter_mut().enumerate().take(lobes.len()) {
            *b = p;
            p += 3 + active(budgets, j).count();
        }
        let amp_index =
            |j: usize, c: usize| base[j] + 3 + active(budgets, j).take_while(|&x| x != c).count();
        let mut cost = self.residuals(s, *mu, lobes) + Self::penalty(lobes, ridge);
        let mut lambda = 1e-3;
        for _ in 0..MAX_ITERATIONS {
            let mut m = Mat::zeros();
            let mut q = Vect::zeros();
            let mut frames = [([0.0f64; 3], [0.0f64; 3]); MAX_LOBES];
            for (f, l) in frames.iter_mut().zip(lobes.iter()) {
                *f = tangents(l.axis);
            }
            for (d, r) in s.dirs.iter().zip(&s.residual) {
                // This sample's lobe values and their derivatives by alpha, beta, t.
                let mut parts = [[0.0f64; 4]; MAX_LOBES];
                for (j, l) in lobes.iter().enumerate() {
                    let sh = l.t.exp();
                    let g = (sh * (dot(*d, l.axis) - 1.0)).exp();
                    let (u, w) = frames[j];
                    parts[j] = [
                        g,
                        g * sh * dot(*d, u),
                        g * sh * dot(*d, w),
                        g * sh * (dot(*d, l.axis) - 1.0),
                    ];
                }
                for c in 0..3 {
                    let mut idx = [0usize; 1 + 4 * MAX_LOBES];
                    let mut val = [0.0f64; 1 + 4 * MAX_LOBES];
                    idx[0] = c;
                    val[0] = 1.0;
                    let mut k = 1;
                    for (j, l) in lobes.iter().enumerate() {
                        if c >= 3 || j >= budgets[c] {
                            continue;
                        }
                        let [g, ga, gb, gt] = parts[j];
                        let a = l.a[c];
                        for (i, v) in [
                            (base[j], a * ga),
                            (base[j] + 1, a * gb),
                            (base[j] + 2, a * gt),
                            (amp_index(j, c), g),
                        ] {
                            idx[k] = i;
                            val[k] = v;
                            k += 1;
                        }
                    }
                    for x in 0..k {
                        q[idx[x]] += val[x] * r[c];
                        for y in 0..k {
                            m[(idx[x], idx[y])] += val[x] * val[y];
                        }
                    }
                }
            }
            for (j, l) in lobes.iter().enumerate() {
                for c in active(budgets, j) {
                    let i = amp_index(j, c);
                    m[(i, i)] += ridge;
                    q[i] -= ridge * l.a[c];
                }
            }
            // Damped steps until one lowers the cost.
            let mut improved = None;
            while lambda < 1e10 {
                let mut a = m;
                for k in 0..P_MAX {
                    if k < p {
                        a[(k, k)] += lambda * (m[(k, k)] + 1e-12);
                    } else {
                        a[(k, k)] = 1.0;
                    }
                }
                let Some(ch) = a.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let delta = ch.solve(&q);
                let mut new_mu = *mu;
                for c in 0..3 {
                    new_mu[c] += delta[c];
                }
                let mut trial: [Lf; MAX_LOBES] = [Lf {
                    axis: [0.0, 0.0, 1.0],
                    t: 0.0,
                    a: [0.0; 3],
                }; MAX_LOBES];
                for (j, l) in lobes.iter().enumerate() {
                    let (u, w) = frames[j];
                    let (da, db) = (
                        delta[base[j]].clamp(-0.3, 0.3),
                        delta[base[j] + 1].clamp(-0.3, 0.3),
                    );
                    let axis = normalize([
                        l.axis[0] + da * u[0] + db * w[0],
                        l.axis[1] + da * u[1] + db * w[1],
                        l.axis[2] + da * u[2] + db * w[2],
                    ]);
                    let t = (l.t + delta[base[j] + 2].clamp(-1.0, 1.0)).clamp(t_lo, t_hi);
                    let mut amp = l.a;
                    for c in active(budgets, j) {
                        amp[c] += delta[amp_index(j, c)];
                    }
                    trial[j] = Lf { axis, t, a: amp };
                }
                let trial = &trial[..lobes.len()];
                let new_cost = self.residuals(s, new_mu, trial) + Self::penalty(trial, ridge);
                if new_cost.is_finite() && new_cost < cost {
                    improved = Some((cost - new_cost) / cost.max(f64::MIN_POSITIVE));
                    cost = new_cost;
                    *mu = new_mu;
                    lobes.copy_from_slice(trial);
                    lambda = (lambda / 3.0).max(1e-9);
                    break;
                }
                lambda *= 4.0;
            }
            // Keep the residuals those of the accepted parameters.
            self.residuals(s, *mu, lobes);
            match improved {
                Some(rel) if rel > 1e-7 => {}
                _ => break,
            }
        }
    }

    /// Fit one point's samples (plan space, local frame) in `s`, scaled by their largest
    /// magnitude so that the ridge, the floor and the steps mean the same at any scale.
    fn fit(&self, s: &mut SgScratch) -> PointSg {
        let n = s.dirs.len();
        let scale = s
            .values
            .iter()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if n == 0 || scale == 0.0 {
            return PointSg::default();
        }
        for v in &mut s.values {
            *v = v.map(|x| x / scale);
        }
        let mut mu = [0.0f64; 3];
        for v in &s.values {
            for c in 0..3 {
                mu[c] += v[c];
            }
        }
        mu = mu.map(|x| x / n as f64);
        let ridge = RIDGE * n as f64;
        let floor = ABS_FLOOR * (3 * n) as f64;
        let margin = self.params.lobes().margin();
        let mut lobes: Vec<Lf> = Vec::new();
        let mut sse = self.residuals(s, mu, &lobes);
        // The accepted model of every lobe count, for the budget's choice.
        let mut models: Vec<([f64; 3], Vec<Lf>, f64)> = vec![(mu, Vec::new(), sse)];
        for j in 0..self.params.max_lobes() {
            if n < MIN_SUPPORT {
                break;
            }
            let Some((lobe, shift)) = self.start(s, j, ridge) else {
                break;
            };
            let start_mu = [mu[0] + shift[0], mu[1] + shift[1], mu[2] + shift[2]];
            let mut start_lobes = lobes.clone();
            start_lobes.push(lobe);
            let (mut new_mu, mut new_lobes) = (start_mu, start_lobes.clone());
            let supported = |dirs: &[[f64; 3]], l: &[Lf]| {
                l.iter().all(|l| Self::support(dirs, l) >= MIN_SUPPORT)
            };
            if self.params.fit() == SgFit::Refined {
                self.refine(s, &mut new_mu, &mut new_lobes, ridge);
                if !supported(&s.dirs, &new_lobes) {
                    // The refinement sharpened a lobe past what the samples see: keep the start.
                    (new_mu, new_lobes) = (start_mu, start_lobes);
                }
            }
            let merged = merge(&mut new_lobes);
            let new_sse = self.residuals(s, new_mu, &new_lobes);
            let supported = supported(&s.dirs, &new_lobes);
            if merged || !supported || sse - new_sse <= margin * sse + floor {
                // Back to the accepted model (and its residuals), and no further lobes.
                self.residuals(s, mu, &lobes);
                break;
            }
            mu = new_mu;
            lobes = new_lobes;
            sse = new_sse;
            models.push((mu, lobes.clone(), sse));
        }
        if self.params.budget() != Budget::Full {
            let errors: Vec<f64> = models.iter().map(|m| m.2).collect();
            let k = self.params.budget().choose(&errors);
            (mu, lobes) = (models[k].0, models[k].1.clone());
        }
        PointSg {
            mean: mu.map(|x| (x * scale) as f32),
            lobes: lobes
                .iter()
                .map(|l| Lobe {
                    axis: normalize(l.axis).map(|x| x as f32),
                    sharpness: l.t.exp() as f32,
                    amplitude: l.a.map(|x| (x * scale) as f32),
                })
                .collect(),
        }
    }
}

/// Merge lobes that converged to one (axes within about 1.8 degrees, sharpness within 10 %):
/// the amplitudes are summed into the first. Returns whether any merged.
fn merge(lobes: &mut Vec<Lf>) -> bool {
    let mut merged = false;
    let mut i = 0;
    while i < lobes.len() {
        let mut j = i + 1;
        while j < lobes.len() {
            if dot(lobes[i].axis, lobes[j].axis) > 0.9995 && (lobes[i].t - lobes[j].t).abs() < 0.1 {
                let gone = lobes.remove(j);
                for (x, y) in lobes[i].a.iter_mut().zip(gone.a) {
                    *x += y;
                }
                merged = true;
            } else {
                j += 1;
            }
        }
        i += 1;
    }
    merged
}

impl Fitter for SgFitter {
    type Output = SgField;
    type Scratch = SgScratch;
    type PointFit = PointSg;

    fn resampler(&self) -> &dyn Resampler {
        &self.resampler
    }

    fn new_scratch(&self) -> SgScratch {
        SgScratch::default()
    }

    fn fit_point(
        &self,
        _point: usize,
        input: &PointInput<'_>,
        s: &mut SgScratch,
    ) -> Result<PointSg> {
        let space = self.params.plan().space();
        s.dirs.clear();
        s.dirs.extend(
            input
                .local
                .iter()
                .map(|d: &Vec3| normalize([f64::from(d.x), f64::from(d.y), f64::from(d.z)])),
        );
        s.values.clear();
        s.values
            .extend(input.values.iter().map(|v| space.from_rgb(*v)));
        Ok(self.fit(s))
    }

    fn assemble(&self, fits: Vec<PointSg>) -> Result<SgField> {
        let max = self.params.max_sharpness() as f32;
        let (points, coded) = match self.params.quantize() {
            Quantize::F32 => (fits, None),
            Quantize::F16 => {
                let (h, points) = crate::quant::quantize_half(&fits, self.params.budgets(), max)?;
                (points, Some(crate::quant::Coded::Half(h)))
            }
            form => {
                let bits = form.amplitude_bits().unwrap_or(8);
                let (q, points) = crate::quant::quantize(&fits, self.params.budgets(), max, bits)?;
                (points, Some(crate::quant::Coded::Steps(q)))
            }
        };
        Ok(SgField::assemble(
            self.params.plan(),
            self.params.fit(),
            self.params.lobes(),
            max,
            points,
            coded,
        )
        .with_budget(self.params.budget()))
    }
}
