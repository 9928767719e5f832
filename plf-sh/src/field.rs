//! The fitted SH field: struct of arrays over all points, and its reconstruction.

use std::any::Any;

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::{Error, PointCloud, Reconstructor, Representation, Result, for_each_view};
use serde::{Deserialize, Serialize};

use crate::basis::{ShBasis, sh_count};
use crate::params::{BandWindow, MAX_FIELD_ORDER, ShFit};
use crate::sphere::{MAX_LEVEL, SphereLayout, SphereSampling};

/// The stable kind tag of this backend.
pub const KIND: &str = "sh";

/// Basis values kept on the stack in a batch call; higher orders use one heap buffer per call.
const STACK_BASIS: usize = 1024;

/// A whole field of SH coefficients, struct of arrays: per point, channel after channel (in the
/// plan's colour space), (L_c + 1)^2 `f32` coefficients in index order l^2 + l + m.
///
/// Reconstruction evaluates the basis once per point up to the largest channel order and shares
/// it between the channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ShFieldData", into = "ShFieldData")]
pub struct ShField {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    coeffs: Vec<f32>,
    // Derived.
    counts: [usize; 3],
    stride: usize,
    max_order: usize,
    basis: ShBasis<f32>,
    rgb: [[f32; 3]; 3],
}

#[derive(Serialize, Deserialize)]
struct ShFieldData {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    coeffs: Vec<f32>,
}

impl From<ShField> for ShFieldData {
    fn from(f: ShField) -> Self {
        Self {
            plan: f.plan,
            fit: f.fit,
            window: f.window,
            layout: f.layout,
            level: f.level,
            coeffs: f.coeffs,
        }
    }
}

impl TryFrom<ShFieldData> for ShField {
    type Error = Error;
    fn try_from(d: ShFieldData) -> Result<Self> {
        ShField::from_parts(d.plan, d.fit, d.window, d.layout, d.level, d.coeffs)
    }
}

impl ShField {
    /// Assemble and validate a field from its stored data.
    ///
    /// # Errors
    /// [`Error::Layout`] when an order exceeds [`MAX_FIELD_ORDER`], the level exceeds the
    /// deepest, the coefficient count is not a whole number of points, or a coefficient is not
    /// finite.
    pub fn from_parts(
        plan: ChannelPlan,
        fit: ShFit,
        window: BandWindow,
        layout: SphereLayout,
        level: u32,
        coeffs: Vec<f32>,
    ) -> Result<Self> {
        let orders = plan.budgets();
        if let Some(&o) = orders.iter().find(|&&o| o > MAX_FIELD_ORDER) {
            return Err(Error::Layout(format!(
                "sh: order {o} exceeds {MAX_FIELD_ORDER}"
            )));
        }
        if level > MAX_LEVEL {
            return Err(Error::Layout(format!(
                "sh: sphere level {level} exceeds {MAX_LEVEL}"
            )));
        }
        let counts = orders.map(|o| sh_count(o as usize));
        let stride: usize = counts.iter().sum();
        if !coeffs.len().is_multiple_of(stride) {
            return Err(Error::Layout(format!(
                "sh: {} coefficients is not a whole number of points of {stride}",
                coeffs.len()
            )));
        }
        if let Some(i) = coeffs.iter().position(|c| !c.is_finite()) {
            return Err(Error::Layout(format!(
                "sh: coefficient {i} (point {}) is not finite",
                i / stride
            )));
        }
        let max_order = orders.into_iter().max().unwrap_or(0) as usize;
        Ok(Self {
            plan,
            fit,
            window,
            layout,
            level,
            coeffs,
            counts,
            stride,
            max_order,
            basis: ShBasis::new(max_order),
            rgb: plan.space().to_rgb_matrix(),
        })
    }

    /// The channel plan (colour space and order per channel).
    pub fn plan(&self) -> ChannelPlan {
        self.plan
    }
    /// The fit used.
    pub fn fit(&self) -> ShFit {
        self.fit
    }
    /// The band window used.
    pub fn window(&self) -> BandWindow {
        self.window
    }
    /// The largest channel order.
    pub fn max_order(&self) -> usize {
        self.max_order
    }
    /// The sphere layout resampled at.
    pub fn layout(&self) -> SphereLayout {
        self.layout
    }
    /// The sphere subdivision level resampled at.
    pub fn level(&self) -> u32 {
        self.level
    }
    /// The actual number of sphere directions resampled at.
    pub fn directions(&self) -> usize {
        SphereSampling::count(self.layout, self.level)
    }
    /// All coefficients, point after point (`stride()` each).
    pub fn coefficients(&self) -> &[f32] {
        &self.coeffs
    }
    /// Coefficients per point over all channels.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// The coefficients of point `p`, channel `c` (plan space).
    ///
    /// # Panics
    /// When `p` or `c` is out of range.
    pub fn point_channel(&self, p: usize, c: usize) -> &[f32] {
        let start = p * self.stride + self.counts[..c].iter().sum::<usize>();
        &self.coeffs[start..start + self.counts[c]]
    }

    #[inline]
    fn eval_with(&self, p: usize, local: Vec3, buf: &mut [f32]) -> [f32; 3] {
        let n = sh_count(self.max_order);
        let basis = &mut buf[..n];
        self.basis.eval(local.to_array(), basis);
        let coeffs = &self.coeffs[p * self.stride..(p + 1) * self.stride];
        let (c0, rest) = coeffs.split_at(self.counts[0]);
        let (c1, c2) = rest.split_at(self.counts[1]);
        plf_color::apply3(&self.rgb, [dot(c0, basis), dot(c1, basis), dot(c2, basis)])
    }

    fn with_buffer<R>(&self, f: impl FnOnce(&mut [f32]) -> R) -> R {
        let n = sh_count(self.max_order);
        if n <= STACK_BASIS {
            let mut stack = [0.0f32; STACK_BASIS];
            f(&mut stack)
        } else {
            let mut heap = vec![0.0f32; n];
            f(&mut heap)
        }
    }
}

/// Dot product over eight independent lanes: the compiler vectorises the lanes, and the sum is
/// not one dependent chain of additions (which bounded the scalar version by add latency).
#[inline]
fn dot(c: &[f32], basis: &[f32]) -> f32 {
    let n = c.len().min(basis.len());
    let (c, basis) = (&c[..n], &basis[..n]);
    let mut lanes = [0.0f32; 8];
    let (ch, ct) = (c.chunks_exact(8), c.chunks_exact(8).remainder());
    let bt = basis.chunks_exact(8).remainder();
    for (a, b) in ch.zip(basis.chunks_exact(8)) {
        for k in 0..8 {
            lanes[k] += a[k] * b[k];
        }
    }
    let mut tail = 0.0f32;
    for (a, b) in ct.iter().zip(bt) {
        tail += a * b;
    }
    ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5]))
        + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]))
        + tail
}

impl Reconstructor for ShField {
    fn point_count(&self) -> usize {
        self.coeffs.len() / self.stride
    }

    fn reconstruct_local(&self, point: usize, local: Vec3) -> [f32; 3] {
        self.with_buffer(|buf| self.eval_with(point, local, buf))
    }

    fn reconstruct_range(
        &self,
        cloud: &PointCloud,
        eye: Vec3,
        start: usize,
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        let n = self.point_count();
        self.with_buffer(|buf| {
            for_each_view(cloud, n, eye, start, out, |p, l| self.eval_with(p, l, buf))
        })
    }
}

impl Representation for ShField {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn stored_bytes(&self) -> u64 {
        plf_core::payload_bytes(self)
    }

    fn describe(&self) -> String {
        let fit = match self.fit {
            ShFit::LeastSquares { damping } => format!("least-squares damping={damping}"),
            other => other.name().to_owned(),
        };
        let window = match self.window {
            BandWindow::None => String::new(),
            w => format!(" window={w:?}").to_lowercase(),
        };
        format!(
            "sh L={} {fit}{window}, {} directions ({:?} level {}), plan {}",
            self.max_order,
            self.directions(),
            self.layout,
            self.level,
            self.plan
        )
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::dot;

    #[test]
    fn lane_dot_equals_the_plain_sum_to_rounding() {
        for n in [0usize, 1, 7, 8, 9, 16, 25, 81, 289, 1000] {
            let a: Vec<f32> = (0..n)
                .map(|i| ((i * 37) % 11) as f32 / 11.0 - 0.4)
                .collect();
            let b: Vec<f32> = (0..n).map(|i| ((i * 13) % 7) as f32 / 7.0 - 0.5).collect();
            let plain: f64 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| f64::from(*x) * f64::from(*y))
                .sum();
            let scale: f64 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| f64::from((x * y).abs()))
                .sum::<f64>()
                .max(1e-30);
            let err = (f64::from(dot(&a, &b)) - plain).abs();
            assert!(
                err <= 4.0 * f64::from(f32::EPSILON) * scale * (n as f64).sqrt().max(1.0),
                "n = {n}: {err}"
            );
        }
    }
}
