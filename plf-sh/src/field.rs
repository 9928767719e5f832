//! The fitted SH field: struct of arrays over all points, and its reconstruction.

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::lanes::{LANES, block_count, mat3_lanes};
use plf_core::wide::f32x8;
use plf_core::{Error, PointCloud, Reconstructor, Representation, Result, for_each_view_block};
use serde::{Deserialize, Serialize};

use crate::basis::{Real, ShBasis, sh_count};
use crate::params::{BandWindow, MAX_FIELD_ORDER, ShFit};
use crate::sphere::{MAX_LEVEL, SphereLayout, SphereSampling};

/// The stable kind tag of this backend.
pub const KIND: &str = "sh";

/// Basis values kept on the stack in a single-point call; higher orders use one heap buffer per
/// call.
const STACK_BASIS: usize = 1024;

/// Lane basis values kept on the stack in a batch call (order 16); higher orders use one heap
/// buffer per call.
const STACK_LANE_BASIS: usize = 289;

/// A whole field of SH coefficients: per point, channel after channel (in the plan's colour
/// space), (L_c + 1)^2 `f32` coefficients in index order l^2 + l + m.
///
/// In memory the points are grouped in blocks of [`LANES`] and the coefficients interleaved
/// within a block (coefficient j of the block's eight points side by side), so that a batch
/// reads one contiguous run per block and evaluates eight points per vector instruction; the
/// stored form (and [`ShField::coefficients`]) is point after point. Reconstruction evaluates
/// the basis once per point up to the largest channel order and shares it between the channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ShFieldData", into = "ShFieldData")]
pub struct ShField {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    /// Coefficient j of block b at `blocks[b * stride + j]`, one lane per point; the last block
    /// is padded with zeros.
    blocks: Vec<f32x8>,
    points: usize,
    // Derived.
    counts: [usize; 3],
    stride: usize,
    max_order: usize,
    basis: ShBasis<f32>,
    lane_basis: ShBasis<f32x8>,
    rgb: [[f32; 3]; 3],
}

#[derive(Serialize, Deserialize)]
pub(crate) struct ShFieldData {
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
            coeffs: f.coefficients(),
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
    /// deepest, the coefficient count is not a whole number of points, a coefficient is not
    /// finite, or a stored fit parameter (the damping) is not finite and >= 0.
    pub fn from_parts(
        plan: ChannelPlan,
        fit: ShFit,
        window: BandWindow,
        layout: SphereLayout,
        level: u32,
        coeffs: Vec<f32>,
    ) -> Result<Self> {
        let orders = plan.budgets();
        let weights = match fit {
            ShFit::LeastSquares { damping } => vec![("least-squares damping", damping)],
            ShFit::Samples { damping, prior } => {
                vec![("sample-fit damping", damping), ("sample-fit prior", prior)]
            }
            ShFit::Projection | ShFit::Quadrature => vec![],
        };
        if let Some((what, w)) = weights
            .into_iter()
            .find(|(_, w)| !(w.is_finite() && *w >= 0.0))
        {
            return Err(Error::Layout(format!(
                "sh: stored {what} {w} is not a finite value >= 0"
            )));
        }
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
        let points = coeffs.len() / stride;
        let mut blocks = vec![f32x8::ZERO; block_count(points) * stride];
        for (p, point) in coeffs.chunks_exact(stride).enumerate() {
            let (b, lane) = (p / LANES, p % LANES);
            for (slot, &c) in blocks[b * stride..(b + 1) * stride].iter_mut().zip(point) {
                slot.as_mut_array()[lane] = c;
            }
        }
        Ok(Self {
            plan,
            fit,
            window,
            layout,
            level,
            blocks,
            points,
            counts,
            stride,
            max_order,
            basis: ShBasis::new(max_order),
            lane_basis: ShBasis::new(max_order),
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
    /// All coefficients, point after point (`stride()` each), copied out of the lane blocks.
    pub fn coefficients(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.points * self.stride);
        for p in 0..self.points {
            out.extend((0..self.stride).map(|j| self.coefficient(p, j)));
        }
        out
    }

    /// Coefficient `j` (over all channels, `0 .. stride()`) of point `p`.
    ///
    /// # Panics
    /// When `p` or `j` is out of range.
    #[inline]
    pub fn coefficient(&self, p: usize, j: usize) -> f32 {
        assert!(
            p < self.points && j < self.stride,
            "sh: coefficient {j} of point {p} is out of range"
        );
        self.blocks[(p / LANES) * self.stride + j].as_array()[p % LANES]
    }
    /// Coefficients per point over all channels.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// The coefficients of point `p`, channel `c` (plan space), copied out of the lane blocks.
    ///
    /// # Panics
    /// When `p` or `c` is out of range.
    pub fn point_channel(&self, p: usize, c: usize) -> Vec<f32> {
        let start = self.counts[..c].iter().sum::<usize>();
        (start..start + self.counts[c])
            .map(|j| self.coefficient(p, j))
            .collect()
    }

    /// The scalar reference path: one point, one direction.
    #[inline]
    fn eval_with(&self, p: usize, local: Vec3, buf: &mut [f32]) -> [f32; 3] {
        let n = sh_count(self.max_order);
        let basis = &mut buf[..n];
        self.basis.eval(local.to_array(), basis);
        let (b, lane) = (p / LANES, p % LANES);
        let block = &self.blocks[b * self.stride..(b + 1) * self.stride];
        let mut colour = [0.0f32; 3];
        let mut at = 0;
        for (c, &count) in self.counts.iter().enumerate() {
            colour[c] = channel_dot(&block[at..at + count], basis, |v| v.as_array()[lane]);
            at += count;
        }
        plf_color::apply3(&self.rgb, colour)
    }

    /// The batch kernel: the eight points of block `b` toward their local view directions.
    #[inline]
    fn eval_block(&self, b: usize, x: f32x8, y: f32x8, z: f32x8, buf: &mut [f32x8]) -> [f32x8; 3] {
        let n = sh_count(self.max_order);
        let basis = &mut buf[..n];
        self.lane_basis.eval([x, y, z], basis);
        let block = &self.blocks[b * self.stride..(b + 1) * self.stride];
        let mut colour = [f32x8::ZERO; 3];
        let mut at = 0;
        for (c, &count) in self.counts.iter().enumerate() {
            colour[c] = channel_dot(&block[at..at + count], basis, |v| v);
            at += count;
        }
        mat3_lanes(&self.rgb, colour)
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

    fn with_lane_buffer<R>(&self, f: impl FnOnce(&mut [f32x8]) -> R) -> R {
        let n = sh_count(self.max_order);
        if n <= STACK_LANE_BASIS {
            let mut stack = [f32x8::ZERO; STACK_LANE_BASIS];
            f(&mut stack)
        } else {
            let mut heap = vec![f32x8::ZERO; n];
            f(&mut heap)
        }
    }
}

/// One channel's dot product of lane-block coefficients with basis values (`T` is `f32` for the
/// scalar path, taking one lane of each coefficient, or `f32x8` for a whole block), summed
/// over two independent accumulators (even and odd j) so the additions are not one dependent
/// chain. The scalar and the lane path add in the same order, so they agree bit for bit.
#[inline]
fn channel_dot<T: Real>(coeffs: &[f32x8], basis: &[T], pick: impl Fn(f32x8) -> T) -> T {
    let n = coeffs.len().min(basis.len());
    let (coeffs, basis) = (&coeffs[..n], &basis[..n]);
    let (mut even, mut odd) = (T::ZERO, T::ZERO);
    for (c, y) in coeffs.chunks_exact(2).zip(basis.chunks_exact(2)) {
        even = even + pick(c[0]) * y[0];
        odd = odd + pick(c[1]) * y[1];
    }
    if n % 2 == 1 {
        even = even + pick(coeffs[n - 1]) * basis[n - 1];
    }
    even + odd
}

impl Reconstructor for ShField {
    fn point_count(&self) -> usize {
        self.points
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
        self.with_lane_buffer(|buf| {
            for_each_view_block(cloud, n, eye, start, out, |b, v| {
                self.eval_block(b, v.x, v.y, v.z, buf)
            })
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
            ShFit::Samples { damping, prior } => {
                format!("samples damping={damping} prior={prior}")
            }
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

    fn channel_summary(&self) -> Vec<plf_core::ChannelSummary> {
        let names = self.plan().space().channel_names();
        names
            .iter()
            .zip(self.plan().budgets())
            .map(|(&channel, order)| plf_core::ChannelSummary {
                channel,
                figures: vec![
                    ("order", f64::from(order)),
                    ("coefficients", f64::from((order + 1).pow(2))),
                ],
            })
            .collect()
    }

    fn resampling_count(&self) -> Option<usize> {
        Some(self.directions())
    }

    fn tiled(&self, n: usize) -> Option<Box<dyn Representation>> {
        let base = self.point_count();
        if base == 0 {
            return None;
        }
        let st = self.stride();
        let all = self.coefficients();
        let mut coeffs = Vec::with_capacity(n * st);
        for i in 0..n {
            let p = i % base;
            coeffs.extend_from_slice(&all[p * st..(p + 1) * st]);
        }
        let field = ShField::from_parts(
            self.plan(),
            self.fit(),
            self.window(),
            self.layout(),
            self.level(),
            coeffs,
        )
        .ok()?;
        Some(Box::new(field))
    }

    fn bytes_read_per_point(&self) -> Option<f64> {
        // Every coefficient of the point, f32.
        Some(4.0 * self.stride() as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(orders: [u32; 3], points: usize) -> ShField {
        let plan = ChannelPlan::new(plf_color::ColorSpace::Yiq, orders);
        let stride: usize = orders.map(|o| sh_count(o as usize)).iter().sum();
        let coeffs = (0..points * stride)
            .map(|i| ((i * 37) % 101) as f32 / 101.0 - 0.5)
            .collect();
        ShField::from_parts(
            plan,
            ShFit::Projection,
            BandWindow::None,
            SphereLayout::Vertices,
            2,
            coeffs,
        )
        .unwrap()
    }

    #[test]
    fn lane_blocks_round_trip_to_point_major_coefficients() {
        let f = field([2, 1, 0], 19);
        let again = ShField::from_parts(
            f.plan(),
            f.fit(),
            f.window(),
            f.layout(),
            f.level(),
            f.coefficients(),
        )
        .unwrap();
        assert_eq!(f, again);
        assert_eq!(f.point_channel(18, 1).len(), 4);
        assert_eq!(f.point_channel(18, 0)[8], f.coefficient(18, 8));
    }

    #[test]
    fn lane_kernel_equals_the_scalar_path_bit_for_bit() {
        // Mixed orders (recurrence and closed forms), a partial last block, every lane.
        for orders in [[0, 0, 0], [2, 2, 2], [4, 2, 1], [5, 3, 0], [17, 8, 2]] {
            let f = field(orders, 21);
            let basis = ShBasis::<f32>::new(f.max_order());
            let mut buf = vec![0.0f32; basis.len()];
            let mut lane_buf = vec![f32x8::ZERO; basis.len()];
            for b in 0..block_count(21) {
                let dir = |k: usize| {
                    let t = (b * LANES + k) as f32 * 0.37;
                    Vec3::new(t.cos() * 0.6, t.sin() * 0.6, 0.8).normalize()
                };
                let lanes = |c: fn(Vec3) -> f32| f32x8::new(std::array::from_fn(|k| c(dir(k))));
                let got = f.eval_block(
                    b,
                    lanes(|v| v.x),
                    lanes(|v| v.y),
                    lanes(|v| v.z),
                    &mut lane_buf,
                );
                for k in 0..LANES.min(21 - b * LANES) {
                    let want = f.eval_with(b * LANES + k, dir(k), &mut buf);
                    let got = got.map(|c| c.as_array()[k]);
                    assert_eq!(
                        got.map(f32::to_bits),
                        want.map(f32::to_bits),
                        "orders {orders:?}, point {}",
                        b * LANES + k
                    );
                }
            }
        }
    }

    #[test]
    fn batch_ranges_equal_the_single_direction_call_bit_for_bit() {
        let f = field([4, 2, 1], 29);
        let positions = (0..29)
            .map(|p| Vec3::new((p as f32 * 0.7).cos(), (p as f32 * 0.7).sin(), 0.0))
            .collect();
        let normals = (0..29)
            .map(|p| Vec3::new((p as f32 * 1.3).sin(), 0.5, (p as f32 * 1.3).cos()))
            .collect();
        let cloud = PointCloud::new(positions, normals).unwrap();
        for eye in [Vec3::new(3.0, 2.0, 1.0), Vec3::new(0.1, -0.3, -5.0)] {
            for (start, len) in [(0, 29), (5, 11), (8, 8), (28, 1)] {
                let mut out = vec![[0.0f32; 3]; len];
                f.reconstruct_range(&cloud, eye, start, &mut out).unwrap();
                for (k, c) in out.iter().enumerate() {
                    let p = start + k;
                    let d = eye - cloud.positions()[p];
                    let want = f.reconstruct_direction(&cloud, p, d).unwrap();
                    assert_eq!(c.map(f32::to_bits), want.map(f32::to_bits), "point {p}");
                }
            }
        }
    }
}
