//! The fitted SH field: struct of arrays over all points, and its reconstruction.

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::lanes::{
    F16_SCALE, LANES, Lane, STREAM_AHEAD, ViewLanes, block_count, for_each_view_block_ahead_on,
    mat3_lanes, prefetch_run, prefetch_short_run,
};
use plf_core::wide::f32x8;
use plf_core::{Error, PointCloud, Reconstructor, Representation, Result};
use serde::{Deserialize, Serialize};

use crate::basis::{Arith, CLOSED_FORM_MAX_ORDER, ShBasis, closed_form_scaled, sh_count};
use crate::params::{BandWindow, MAX_FIELD_ORDER, ShFit};
use crate::quant::{
    Ac, Lanes, PAIR_WEIGHT_SCALE, PAIRED_MAX_ORDER, ShLane, ShQuantize, Store, StoredCoeffs,
};
use crate::sphere::{MAX_LEVEL, SphereLayout, SphereSampling};
use plf_core::Budget;

/// Figure names of the per-point order histogram, by order (orders above the last are summed
/// into [`ORDER_HISTOGRAM_REST`]).
const ORDER_HISTOGRAM: [&str; 9] = [
    "points_at_order_0",
    "points_at_order_1",
    "points_at_order_2",
    "points_at_order_3",
    "points_at_order_4",
    "points_at_order_5",
    "points_at_order_6",
    "points_at_order_7",
    "points_at_order_8",
];
const ORDER_HISTOGRAM_REST: &str = "points_above_order_8";

/// The stable kind tag of this backend.
pub const KIND: &str = "sh";

/// Basis values (and one channel's codes) kept on the stack in a single-point call; higher
/// orders use one heap buffer per call.
const STACK_BASIS: usize = 2048;

/// Lane basis values kept on the stack in a batch call (order 16); higher orders use one heap
/// buffer per call.
const STACK_LANE_BASIS: usize = 289;

/// A whole field of SH coefficients: per point, channel after channel (in the plan's colour
/// space), (L_c + 1)^2 coefficients in index order l^2 + l + m, as `f32` or in one of the
/// compact forms of [`ShQuantize`].
///
/// In memory the points are grouped in blocks of [`LANES`] and the coefficients interleaved
/// within a block (coefficient j of the block's eight points side by side), so that a batch
/// reads one contiguous run per block and evaluates eight points per vector instruction; a
/// compact field keeps its codes there and decodes them in the lanes. The stored form (and
/// [`ShField::coefficients`]) is point after point. Reconstruction evaluates the basis once per
/// point up to the largest channel order and shares it between the channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ShFieldData", into = "ShFieldData")]
pub struct ShField {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    budget: Budget,
    /// The coefficients in lane blocks; the last block is padded with zeros, and so are the
    /// bands above a point's order.
    store: Store,
    points: usize,
    /// Each point's order under an adaptive budget (empty: every point has the plan's).
    orders: Vec<u8>,
    // Derived.
    counts: [usize; 3],
    max_order: usize,
    /// The largest order of each block's points: the kernel evaluates no band above it.
    block_orders: Vec<u8>,
    /// The basis of every order up to the largest.
    bases: Vec<ShBasis<f32>>,
    lane_bases: Vec<ShBasis<f32x8>>,
    /// The conversion from the plan's space to RGB (none for an RGB plan).
    rgb: Option<[[f32; 3]; 3]>,
}

/// What a field is besides its coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Meta {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    budget: Budget,
}

/// The lane blocks of a field's stored form, borrowed for one batch.
#[derive(Clone, Copy)]
enum Form<'a> {
    F32(&'a [f32x8]),
    F16(&'a [[u16; LANES]]),
    /// Band-0 codes, codebook indices, the codebook.
    Codebook(
        &'a [[u16; LANES]],
        &'a [[u16; LANES]],
        &'a crate::quant::Codebook,
    ),
    /// 8-bit (or narrower, in a byte) codes above band 0, as z - q ([`Ac::Bytes`]).
    Bytes(Coded<'a, [i8; LANES]>),
    /// 4-bit codes above band 0, two of a channel a byte, as 16 h + l ([`Ac::Nibbles`]).
    Nibbles(Coded<'a, [i8; LANES]>),
    /// Byte codes above band 0 held in pairs, multiplied in integers ([`Ac::Pairs`]).
    Pairs(Paired<'a>),
    /// A codebook form without its codebook (never built: the constructors refuse it).
    Empty,
}

impl Form<'_> {
    const F32_ID: u8 = 0;
    const F16_ID: u8 = 1;
    const CODEBOOK_ID: u8 = 2;
    const BYTES_ID: u8 = 3;
    const NIBBLES_ID: u8 = 4;
    const EMPTY_ID: u8 = 5;
    const PAIRS_ID: u8 = 6;

    /// Which form this is, as the batch's dispatch names it (one batch task per form).
    fn id(&self) -> u8 {
        match self {
            Form::F32(_) => Self::F32_ID,
            Form::F16(_) => Self::F16_ID,
            Form::Codebook(..) => Self::CODEBOOK_ID,
            Form::Bytes(_) => Self::BYTES_ID,
            Form::Nibbles(_) => Self::NIBBLES_ID,
            Form::Empty => Self::EMPTY_ID,
            Form::Pairs(_) => Self::PAIRS_ID,
        }
    }
}

/// `basis` times `scale` ([`Form::basis_scale`]), if there is one.
#[inline(always)]
fn scaled<L: ShLane>(basis: &mut [L], scale: Option<f32>) {
    if let Some(s) = scale {
        let s = L::splat(basis[0].isa(), s);
        for y in basis {
            *y = *y * s;
        }
    }
}

impl Form<'_> {
    /// The factor a block's basis takes before [`ShField::block_colour`] reads this form's
    /// coefficients against it, where it is not 1: [`F16_SCALE`] for the half floats.
    #[inline(always)]
    fn basis_scale(&self) -> Option<f32> {
        matches!(self, Self::F16(_)).then_some(F16_SCALE)
    }

    /// The factor, a power of two, the basis's closed forms fold into their leading constants
    /// for this form, where it is not 1 ([`closed_form_scaled`]: no multiply of its own): the
    /// weights' 2^15 for byte codes in pairs, whose kernel rounds the basis values so scaled
    /// to integers (a product the folding leaves otherwise, a subnormal one, rounds to 0
    /// either way).
    #[inline(always)]
    fn leading_scale(&self) -> Option<f32> {
        matches!(self, Self::Pairs(_)).then_some(PAIR_WEIGHT_SCALE)
    }
}

/// The codes of a code form: band 0's (three per block) and the entries `U` of those above it
/// (`CodePlan::per_block` a block: one code an entry, or a pair of 4-bit codes), with their
/// [`CodePlan`].
#[derive(Clone, Copy)]
struct Coded<'a, U> {
    dc: &'a [[u16; LANES]],
    ac: &'a [U],
    plan: CodePlan,
}

/// The codes of a byte form held in pairs ([`Ac::Pairs`]): band 0's (three per block) and the
/// pairs above it (`per_channel` entries per block and channel), with the steps the paired
/// kernel multiplies by.
#[derive(Clone, Copy)]
struct Paired<'a> {
    dc: &'a [[u16; LANES]],
    pairs: &'a [[i8; 2 * LANES]],
    per_channel: usize,
    /// Per channel, the step of each band times 2^-15, against the basis times 2^15 (the
    /// weights' scale, [`PAIR_WEIGHT_SCALE`]), those above band 0 negated as the codes are
    /// held (z - q).
    steps: [[f32; PAIRED_MAX_ORDER + 1]; 3],
    /// Band 0's zero code.
    dc_zero: f32,
}

/// Per channel of a code form: its full order, the index of its band-0 step, and where its
/// entries above band 0 start within a block's; the zero codes.
#[derive(Clone, Copy)]
struct CodePlan {
    zero: [f32; 2],
    full: [usize; 3],
    slot: [usize; 3],
    from: [usize; 3],
    /// Entries above band 0 a block (codes, or pairs of 4-bit codes, per point).
    per_block: usize,
    /// The order of every channel when all three hold the same (their codes and steps then
    /// lie at multiples of one channel's), else `usize::MAX`.
    uniform: usize,
}

/// The stored form (format version 3 on).
#[derive(Serialize, Deserialize)]
pub(crate) struct ShFieldData {
    plan: ChannelPlan,
    fit: ShFit,
    window: BandWindow,
    layout: SphereLayout,
    level: u32,
    budget: Budget,
    orders: Vec<u8>,
    coeffs: StoredCoeffs,
}

/// The stored form of format versions 1 and 2: f32 coefficients only.
#[derive(Serialize, Deserialize)]
pub(crate) struct ShFieldDataV2 {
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
            budget: f.budget,
            coeffs: f.store.stored(f.points, &f.orders),
            orders: f.orders,
        }
    }
}

impl TryFrom<ShFieldData> for ShField {
    type Error = Error;
    fn try_from(d: ShFieldData) -> Result<Self> {
        let meta = Meta {
            plan: d.plan,
            fit: d.fit,
            window: d.window,
            layout: d.layout,
            level: d.level,
            budget: d.budget,
        };
        ShField::from_stored(meta, d.coeffs, d.orders)
    }
}

impl TryFrom<ShFieldDataV2> for ShField {
    type Error = Error;
    fn try_from(d: ShFieldDataV2) -> Result<Self> {
        ShField::from_parts(d.plan, d.fit, d.window, d.layout, d.level, d.coeffs)
    }
}

impl ShField {
    /// Assemble and validate a field of `f32` coefficients (point after point) from its stored
    /// data.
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
        let meta = Meta {
            plan,
            fit,
            window,
            layout,
            level,
            budget: Budget::Full,
        };
        Self::from_stored(meta, StoredCoeffs::F32(coeffs), Vec::new())
    }

    fn from_stored(meta: Meta, coeffs: StoredCoeffs, point_orders: Vec<u8>) -> Result<Self> {
        let Meta {
            plan, fit, level, ..
        } = meta;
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
        meta.budget
            .check()
            .map_err(|e| Error::Layout(format!("sh: stored {e}")))?;
        let max_order = orders.into_iter().max().unwrap_or(0);
        if let Some(p) = point_orders.iter().position(|&o| u32::from(o) > max_order) {
            return Err(Error::Layout(format!(
                "sh: point {p} has order {}, above the plan's largest, {max_order}",
                point_orders[p]
            )));
        }
        if !point_orders.is_empty() && meta.budget == Budget::Full {
            return Err(Error::Layout(
                "sh: per-point orders are stored, but the budget is `full`".to_owned(),
            ));
        }
        let counts = orders.map(|o| sh_count(o as usize));
        let (store, points) = Store::from_stored(counts, coeffs, &point_orders)?;
        Ok(Self::with_store(meta, store, points, point_orders))
    }

    fn with_store(meta: Meta, store: Store, points: usize, orders: Vec<u8>) -> Self {
        let budgets = meta.plan.budgets();
        let max_order = budgets.into_iter().max().unwrap_or(0) as usize;
        let block_orders = if orders.is_empty() {
            vec![max_order as u8; block_count(points)]
        } else {
            orders
                .chunks(LANES)
                .map(|b| b.iter().copied().max().unwrap_or(0))
                .collect()
        };
        Self {
            plan: meta.plan,
            fit: meta.fit,
            window: meta.window,
            layout: meta.layout,
            level: meta.level,
            budget: meta.budget,
            store,
            points,
            orders,
            counts: budgets.map(|o| sh_count(o as usize)),
            max_order,
            block_orders,
            bases: (0..=max_order).map(ShBasis::new).collect(),
            lane_bases: (0..=max_order).map(ShBasis::new).collect(),
            rgb: (meta.plan.space() != plf_color::ColorSpace::Rgb)
                .then(|| meta.plan.space().to_rgb_matrix()),
        }
    }

    fn meta(&self) -> Meta {
        Meta {
            plan: self.plan,
            fit: self.fit,
            window: self.window,
            layout: self.layout,
            level: self.level,
            budget: self.budget,
        }
    }

    /// This field with point `p` truncated to order `orders[p]` (every band above it zero,
    /// and not stored), under the adaptive budget `budget`.
    ///
    /// # Errors
    /// [`Error::Layout`] when `orders` does not have one order per point, each at most the
    /// plan's largest.
    pub fn with_orders(&self, budget: Budget, orders: Vec<u8>) -> Result<Self> {
        if orders.len() != self.points {
            return Err(Error::Layout(format!(
                "sh: {} orders for {} points",
                orders.len(),
                self.points
            )));
        }
        let mut meta = self.meta();
        meta.budget = budget;
        let stored = self.store.stored(self.points, &orders);
        Self::from_stored(meta, stored, orders)
    }

    /// This field with its coefficients in the compact form `form` (rounded as
    /// [`ShQuantize`] says; `F32` keeps them as they are).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when f16 cannot hold a coefficient (naming the point).
    pub fn quantized(&self, form: ShQuantize) -> Result<Self> {
        let store = Store::quantize(form, self.counts, &self.coefficients())?;
        Ok(Self::with_store(
            self.meta(),
            store,
            self.points,
            self.orders.clone(),
        ))
    }

    /// This field with the bands above the mean replaced by the nearest of at most `entries`
    /// codebook entries (k-means over its points' coefficients) and band 0 in 16-bit codes.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `codebook` for fewer than 2 or more than 65536
    /// entries or a field of order 0; [`Error::Layout`] for a field with per-point orders.
    pub fn with_codebook(&self, entries: usize) -> Result<Self> {
        if !self.orders.is_empty() {
            return Err(Error::Layout(
                "sh: a codebook field keeps every point at the plan's orders".to_owned(),
            ));
        }
        let store = Store::with_codebook(self.counts, &self.coefficients(), entries)?;
        Ok(Self::with_store(
            self.meta(),
            store,
            self.points,
            Vec::new(),
        ))
    }

    /// The number of codebook entries, when the bands above the mean are stored as indices.
    pub fn codebook_entries(&self) -> Option<usize> {
        self.store
            .codebook
            .as_ref()
            .map(|c| c.entries.len() / c.dim)
    }

    /// The adaptive budget the field was fitted under.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// The order of point `p` (the plan's largest unless the budget is adaptive).
    ///
    /// # Panics
    /// When `p` is out of range.
    pub fn point_order(&self, p: usize) -> usize {
        assert!(p < self.points, "sh: point {p} is out of range");
        self.orders
            .get(p)
            .map_or(self.max_order, |&o| usize::from(o))
    }

    /// The form the coefficients are held and stored in.
    pub fn quantize(&self) -> ShQuantize {
        self.store.form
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
    /// All coefficients as the field reads them (decoded from a compact form), point after
    /// point (`stride()` each), copied out of the lane blocks.
    pub fn coefficients(&self) -> Vec<f32> {
        self.store.values(self.points)
    }

    /// Coefficient `j` (over all channels, `0 .. stride()`) of point `p`, as the field reads
    /// it.
    ///
    /// # Panics
    /// When `p` or `j` is out of range.
    #[inline]
    pub fn coefficient(&self, p: usize, j: usize) -> f32 {
        assert!(
            p < self.points && j < self.stride(),
            "sh: coefficient {j} of point {p} is out of range"
        );
        self.store.value(p, j)
    }
    /// Coefficients per point over all channels.
    pub fn stride(&self) -> usize {
        self.store.stride()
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

    /// The scalar reference path: one point, one direction, by the operations of the lanes.
    #[inline]
    fn eval_with(&self, p: usize, local: Vec3, buf: &mut [f32]) -> [f32; 3] {
        // The order of the point's block, as the batch kernel evaluates it.
        let top = usize::from(self.block_orders[p / LANES]);
        let n = sh_count(top);
        let (basis, codes) = buf[..2 * n].split_at_mut(n);
        self.bases[top].eval(local.to_array(), basis);
        let mut colour = [0.0f32; 3];
        let mut at = 0;
        let form = self.store.form;
        if matches!(form, ShQuantize::F32 | ShQuantize::F16) {
            for (c, &count) in self.counts.iter().enumerate() {
                colour[c] = channel_dot(count.min(n), basis, |k| self.store.value(p, at + k));
                at += count;
            }
        } else if self.store.pair_layout().is_some() {
            // The paired kernel's operations ([`paired_block`]) on one lane: every channel
            // holds the block's order (one order for the three, `top` at most).
            let steps = self.pair_steps();
            let (z, dc_zero) = (form.zero(1) as i32, form.zero(0) as f32);
            let weight = |j: usize| (basis[j] * PAIR_WEIGHT_SCALE).round_ties_even() as i32;
            // (The lanes' basis comes times 2^15: band 0's value so, exactly.)
            let y0 = basis[0] * PAIR_WEIGHT_SCALE;
            for (c, &count) in self.counts.iter().enumerate() {
                let dc = self.store.code(p, at) as f32;
                let mut acc = steps[c][0] * (dc * y0 - dc_zero * y0);
                for (l, &step) in steps[c].iter().enumerate().take(top + 1).skip(1) {
                    let sum: i32 = (l * l..(l + 1) * (l + 1))
                        .map(|j| (z - self.store.code(p, at + j) as i32) * weight(j))
                        .sum();
                    acc += step * sum as f32;
                }
                colour[c] = acc;
                at += count;
            }
        } else {
            // The codes as the kernel holds them: z - q.
            let z = form.zero(1) as f32;
            let dc_zero = form.zero(0) as f32;
            let mut slot = 0;
            for (c, &count) in self.counts.iter().enumerate() {
                let full = self.plan.budgets()[c] as usize;
                let order = full.min(top);
                let steps = &self.store.kernel_steps()[slot..];
                let dc = self.store.code(p, at) as f32;
                let ac = &mut codes[..sh_count(order) - 1];
                for (i, v) in ac.iter_mut().enumerate() {
                    *v = z - self.store.code(p, at + 1 + i) as f32;
                }
                colour[c] = coded_dot(order, basis, |l| steps[l], dc_zero, dc, |i| ac[i]);
                at += count;
                slot += full + 1;
            }
        }
        match &self.rgb {
            Some(m) => plf_color::apply3(m, colour),
            None => colour,
        }
    }

    /// The batch kernel: the eight points of block `b` toward their local view directions.
    #[cfg(test)]
    fn eval_block(&self, b: usize, x: f32x8, y: f32x8, z: f32x8, buf: &mut [f32x8]) -> [f32x8; 3] {
        let top = usize::from(self.block_orders[b]);
        let n = sh_count(top);
        let basis = &mut buf[..n];
        self.lane_bases[top].eval([x, y, z], basis);
        let form = self.form();
        scaled(basis, form.basis_scale());
        scaled(basis, form.leading_scale());
        let mut values = vec![f32x8::ZERO; self.store.codebook.as_ref().map_or(0, |cb| cb.dim)];
        self.to_rgb_lanes(self.block_colour::<f32x8>(form, b, top, basis, &mut values))
    }

    /// The lane blocks of the stored form.
    fn form(&self) -> Form<'_> {
        match (&self.store.lanes, &self.store.codebook) {
            (Lanes::F32(v), _) => Form::F32(v),
            (Lanes::F16(v), _) => Form::F16(v),
            (Lanes::Codebook { dc, index }, Some(cb)) => Form::Codebook(dc, index, cb),
            (Lanes::Codebook { .. }, None) => Form::Empty,
            (
                Lanes::Q {
                    dc,
                    ac: Ac::Bytes(ac),
                },
                _,
            ) => Form::Bytes(Coded {
                dc,
                ac,
                plan: self.code_plan(),
            }),
            (
                Lanes::Q {
                    dc,
                    ac: Ac::Nibbles { pairs: ac, .. },
                },
                _,
            ) => Form::Nibbles(Coded {
                dc,
                ac,
                plan: self.code_plan(),
            }),
            (
                Lanes::Q {
                    dc,
                    ac: Ac::Pairs { pairs, per_channel },
                },
                _,
            ) => Form::Pairs(Paired {
                dc,
                pairs,
                per_channel: *per_channel,
                steps: self.pair_steps(),
                dc_zero: self.store.form.zero(0) as f32,
            }),
        }
    }

    /// [`Paired::steps`]: per channel of a field whose codes are held in pairs, the kernel
    /// steps of its bands times 2^-15 (exact: a power of two), against the basis times 2^15.
    fn pair_steps(&self) -> [[f32; PAIRED_MAX_ORDER + 1]; 3] {
        let steps = self.store.kernel_steps();
        let mut out = [[0.0; PAIRED_MAX_ORDER + 1]; 3];
        let mut slot = 0;
        for (c, row) in out.iter_mut().enumerate() {
            let full = self.plan.budgets()[c] as usize;
            for (l, s) in row.iter_mut().enumerate().take(full + 1) {
                *s = steps[slot + l] / PAIR_WEIGHT_SCALE;
            }
            slot += full + 1;
        }
        out
    }

    /// The batch over `out` with the kernel of one stored form: per block (its view directions
    /// worked out [`plf_core::lanes::AHEAD`] blocks earlier, so that their chain of square
    /// roots and divisions overlaps an earlier block's sums), the basis up to the
    /// block's largest order (no band above it: its points hold zeros there), then its colour
    /// in the plan's space, `colour(b, top, basis, values)` (the basis times `basis_scale`
    /// where the form asks for one: [`Form::basis_scale`]; `values` the room for a codebook's
    /// entries that [`ShField::with_lane_buffer`] makes once a batch), then the conversion to
    /// RGB. `colour` is [`ShField::block_colour`] with the form fixed, a closure type of its
    /// own per form, so
    /// that every form gets its own instance of this loop and of the driver with nothing of the
    /// others in it (a form passed as a value made one instance that tested it in every block).
    /// Blocks of order 4 or less take a copy of the kernel made for their order (the basis in
    /// closed form, every loop over bands and coefficients of known length).
    ///
    /// Forced inline, as the functions per order and per form below it, except in unoptimised
    /// builds (`cfg(plf_unoptimized)`, `build.rs`), where inlining them all into one function
    /// made its stack frame 11 MB.
    #[cfg_attr(not(plf_unoptimized), inline(always))]
    #[allow(clippy::too_many_arguments)] // the driver's inputs, and the form's kernel and scale
    fn batch<L: ShLane, C>(
        &self,
        isa: L::Isa,
        colour: C,
        basis_scale: Option<f32>,
        leading_scale: Option<f32>,
        cloud: &PointCloud,
        eye: Vec3,
        start: usize,
        out: &mut [[f32; 3]],
    ) -> Result<()>
    where
        C: Fn(usize, usize, &[L], &mut [L]) -> [L; 3],
    {
        /// The block kernel of order `top`, with (top + 1)^2 = `N` basis values.
        #[cfg_attr(not(plf_unoptimized), inline(always))]
        fn fixed<L: ShLane, const N: usize>(
            colour: &impl Fn(usize, usize, &[L], &mut [L]) -> [L; 3],
            [scale, leading]: [Option<f32>; 2],
            top: usize,
            b: usize,
            dir: [L; 3],
            values: &mut [L],
        ) -> [L; 3] {
            let zero = L::zero(dir[0].isa());
            let mut basis = [zero; N];
            closed_form_scaled(top, dir, &mut basis, leading.map_or(1.0, f64::from));
            scaled(&mut basis, scale);
            colour(b, top, &basis, values)
        }
        let scales = [basis_scale, leading_scale];
        let n = self.point_count();
        self.with_lane_buffer(
            isa,
            #[inline(always)]
            |buf: &mut [L], wide: &mut [f32x8], values: &mut [L]| {
                for_each_view_block_ahead_on(
                    isa,
                    cloud,
                    n,
                    eye,
                    start,
                    out,
                    ViewLanes::zero(isa),
                    #[inline(always)]
                    |_, v, state: &mut ViewLanes<L>| *state = v,
                    #[inline(always)]
                    |b, v: &ViewLanes<L>| {
                        let top = usize::from(self.block_orders[b]);
                        let dir = [v.x, v.y, v.z];
                        let c = match top {
                            0 => fixed::<L, 1>(&colour, scales, 0, b, dir, values),
                            1 => fixed::<L, 4>(&colour, scales, 1, b, dir, values),
                            2 => fixed::<L, 9>(&colour, scales, 2, b, dir, values),
                            3 => fixed::<L, 16>(&colour, scales, 3, b, dir, values),
                            4 => fixed::<L, 25>(&colour, scales, 4, b, dir, values),
                            _ => {
                                // Above the closed forms, the recurrence on the portable lanes
                                // (the same operations, so the same bits), its values moved over.
                                let n = sh_count(top);
                                let basis = &mut buf[..n];
                                let wide = &mut wide[..n];
                                self.lane_bases[top].eval(dir.map(L::to_wide), wide);
                                for (y, w) in basis.iter_mut().zip(wide.iter()) {
                                    *y = L::from_wide(isa, *w);
                                }
                                scaled(basis, basis_scale);
                                scaled(basis, leading_scale);
                                colour(b, top, basis, values)
                            }
                        };
                        self.to_rgb_lanes(c)
                    },
                )
            },
        )
    }

    /// The colour (plan space) of block `b`, whose basis up to its order `top` is `basis`,
    /// from the coefficients in `form`; `values` is room for a codebook form's entries as
    /// lanes (its `dim` of them, [`ShField::with_lane_buffer`]).
    ///
    /// # Panics
    /// When `values` is shorter than a codebook form's `dim`.
    #[cfg_attr(not(plf_unoptimized), inline(always))]
    fn block_colour<L: ShLane>(
        &self,
        form: Form<'_>,
        b: usize,
        top: usize,
        basis: &[L],
        values: &mut [L],
    ) -> [L; 3] {
        let st = self.stride();
        let isa = basis[0].isa();
        // The block this batch will read STREAM_AHEAD blocks on, on its way.
        let ahead = b + STREAM_AHEAD;
        match form {
            // f32 fields stream at the memory's pace without help (their prefetches then only
            // cost), as do the compact forms' blocks of long runs; the short ones are ahead
            // of the hardware's prefetcher.
            Form::F32(_) => {}
            Form::F16(v) => prefetch_short_run(v, ahead * st, st),
            Form::Codebook(dc, index, _) => {
                prefetch_run(dc, ahead * 3, 3);
                prefetch_run(index, ahead, 1);
            }
            // (In their kernel, by the length of a block's codes.)
            Form::Bytes(_) | Form::Nibbles(_) | Form::Pairs(_) => {}
            Form::Empty => {}
        }
        let mut colour = [L::zero(isa); 3];
        match form {
            Form::Empty => {}
            Form::F32(v) => {
                colour = self.dense_block(
                    v,
                    b,
                    basis,
                    #[inline(always)]
                    |x| L::from_wide(isa, x),
                );
            }
            // The basis comes scaled by F16_SCALE (`Form::basis_scale`), once for the three
            // channels, so the half floats are read without their multiply by it: the same
            // products, bit for bit (`Lane::from_f16s_scaled_down`), a multiply less each.
            Form::F16(v) => {
                colour = self.dense_block(
                    v,
                    b,
                    basis,
                    #[inline(always)]
                    |x| L::from_f16s_scaled_down(isa, x),
                );
            }
            Form::Codebook(dc, index, cb) => {
                // Each lane's entry, `dim` values each (a plain loop: `map` may be left as a
                // call), so that a value's eight reads share one check of its index.
                let mut entries: [&[f32]; LANES] = [&[]; LANES];
                for (entry, &i) in entries.iter_mut().zip(&index[b]) {
                    let at = usize::from(i) * cb.dim;
                    *entry = &cb.entries[at..at + cb.dim];
                }
                let values = &mut values[..cb.dim];
                if cb.dim >= LANES {
                    // Eight values at a time: eight loads and a transpose, not 64 loads and
                    // inserts.
                    transposed_entries(isa, &entries, values);
                } else {
                    for (at, v) in values.iter_mut().enumerate() {
                        *v = entry_lanes::<L>(isa, &entries, at);
                    }
                }
                colour = self.codebook_block(b, basis, dc, values);
            }
            Form::Bytes(codes) => {
                colour = self.coded_block::<L, _, 1>(
                    b,
                    top,
                    basis,
                    codes,
                    #[inline(always)]
                    |run, i| L::from_i8s(isa, run[i]),
                );
            }
            Form::Nibbles(codes) => {
                colour = self.coded_block::<L, _, 2>(
                    b,
                    top,
                    basis,
                    codes,
                    // Coefficients 2k and 2k + 1 from entry k.
                    #[inline(always)]
                    |run, i| {
                        if i.is_multiple_of(2) {
                            L::from_low_i4s(isa, run[i / 2])
                        } else {
                            L::from_high_i4s(isa, run[i / 2])
                        }
                    },
                );
            }
            Form::Pairs(codes) => colour = paired_block(b, top, basis, codes),
        }
        colour
    }

    /// [`ShField::block_colour`] of a codebook form: band 0 of block `b` from its codes `dc`,
    /// the bands above it from its points' entries as lanes (`values`, value `at` of the
    /// eight entries in `values[at]`).
    #[cfg_attr(not(plf_unoptimized), inline(always))]
    fn codebook_block<L: ShLane>(
        &self,
        b: usize,
        basis: &[L],
        dc: &[[u16; LANES]],
        values: &[L],
    ) -> [L; 3] {
        let (n, isa) = (basis.len(), basis[0].isa());
        let mut colour = [L::zero(isa); 3];
        let mut from = 0;
        for (c, &count) in self.counts.iter().enumerate() {
            // Band 0 as (q - z) step, the bands above it from the points' entries.
            let step = L::from_wide(isa, self.store.dc_step_lanes(c));
            let dc = (L::from_u16s(isa, dc[b * 3 + c]) - L::splat(isa, 32767.0)) * step;
            let above = &values[from..from + count - 1];
            // A channel holding the block's whole order reads `n` - 1 values above band 0
            // (known to the compiler in an order's own kernel), as `dense_block`.
            colour[c] = if count >= n {
                let above = &above[..n - 1];
                channel_dot(
                    n,
                    basis,
                    #[inline(always)]
                    |k| if k == 0 { dc } else { above[k - 1] },
                )
            } else {
                channel_dot(
                    count,
                    basis,
                    #[inline(always)]
                    |k| if k == 0 { dc } else { above[k - 1] },
                )
            };
            from += count - 1;
        }
        colour
    }

    /// [`ShField::block_colour`] of a form of one lane block a coefficient (`v`, `stride` a
    /// block, the channels' coefficients one after the other), each read by `load`.
    #[cfg_attr(not(plf_unoptimized), inline(always))]
    fn dense_block<L: ShLane, T: Copy>(
        &self,
        v: &[T],
        b: usize,
        basis: &[L],
        load: impl Fn(T) -> L,
    ) -> [L; 3] {
        let n = basis.len();
        let mut colour = [L::zero(basis[0].isa()); 3];
        let st = self.stride();
        let mut at = 0;
        for (c, &count) in self.counts.iter().enumerate() {
            let v = &v[b * st + at..];
            // A channel holding the block's whole order reads `n` (known to the compiler in
            // an order's own kernel) coefficients.
            colour[c] = if count >= n {
                let v = &v[..n];
                channel_dot(
                    n,
                    basis,
                    #[inline(always)]
                    |k| load(v[k]),
                )
            } else {
                channel_dot(
                    count,
                    basis,
                    #[inline(always)]
                    |k| load(v[k]),
                )
            };
            at += count;
        }
        colour
    }

    /// [`ShField::block_colour`] of the code forms: band 0 from `dc`, the bands above it from
    /// `ac` (`plan.per_block` entries a block, `PER` codes an entry) by `decode(entries, i)`,
    /// which reads a channel's i-th code above band 0 from its entries as z - q ([`Ac`]), with
    /// the steps of their bands negated ([`Store::kernel_steps`]).
    #[cfg_attr(not(plf_unoptimized), inline(always))]
    fn coded_block<L: ShLane, U, const PER: usize>(
        &self,
        b: usize,
        top: usize,
        basis: &[L],
        codes: Coded<'_, U>,
        decode: impl Fn(&[U], usize) -> L,
    ) -> [L; 3] {
        let isa = basis[0].isa();
        let Coded { dc, ac, plan } = codes;
        let block = b * plan.per_block;
        let dc_zero = L::splat(isa, plan.zero[0]);
        let mut colour = [L::zero(isa); 3];
        // The block this batch will read STREAM_AHEAD blocks on, on its way.
        prefetch_run(dc, (b + STREAM_AHEAD) * 3, 3);
        let dc = &dc[b * 3..b * 3 + 3];
        if top == plan.uniform {
            // Every channel of the block's order (`top`, known to the compiler in an order's
            // own kernel): the block's codes and the steps sliced once, each channel's at a
            // known place in them, so no bounds check per channel.
            let m = (sh_count(top) - 1).div_ceil(PER);
            prefetch_short_run(ac, (b + STREAM_AHEAD) * 3 * m, 3 * m);
            let run = &ac[block..block + 3 * m];
            let steps = &self.store.step_lanes[..3 * (top + 1)];
            for (c, colour) in colour.iter_mut().enumerate() {
                let steps = &steps[c * (top + 1)..(c + 1) * (top + 1)];
                let run = &run[c * m..(c + 1) * m];
                *colour = coded_dot(
                    top,
                    basis,
                    #[inline(always)]
                    |l| L::from_wide(isa, steps[l]),
                    dc_zero,
                    L::from_u16s(isa, dc[c]),
                    #[inline(always)]
                    |i| decode(run, i),
                );
            }
            return colour;
        }
        prefetch_short_run(ac, block + STREAM_AHEAD * plan.per_block, plan.per_block);
        for (c, colour) in colour.iter_mut().enumerate() {
            let full = plan.full[c];
            let steps = &self.store.step_lanes[plan.slot[c]..];
            let dc = L::from_u16s(isa, dc[c]);
            let from = block + plan.from[c];
            // A channel holding the block's whole order runs `top` (known to the compiler in an
            // order's own kernel) bands.
            let order = if full >= top { top } else { full };
            let ac = &ac[from..from + (sh_count(order) - 1).div_ceil(PER)];
            *colour = coded_dot(
                order,
                basis,
                #[inline(always)]
                |l| L::from_wide(isa, steps[l]),
                dc_zero,
                dc,
                #[inline(always)]
                |i| decode(ac, i),
            );
        }
        colour
    }

    /// What the code forms' kernel needs besides the codes, worked out once per batch.
    fn code_plan(&self) -> CodePlan {
        let form = self.store.form;
        let (mut full, mut slot, mut from) = ([0; 3], [0; 3], [0; 3]);
        let (mut at, mut next) = (0, 0);
        for (c, &count) in self.counts.iter().enumerate() {
            full[c] = self.plan.budgets()[c] as usize;
            slot[c] = next;
            from[c] = at - c;
            at += count;
            next += full[c] + 1;
        }
        let uniform = if full.iter().all(|&k| k == full[0]) {
            full[0]
        } else {
            usize::MAX
        };
        // The 4-bit codes lie in pairs ([`Ac::Nibbles`]), the others one an entry.
        let (from, per_block) = self
            .store
            .nibble_layout()
            .unwrap_or((from, self.stride() - 3));
        CodePlan {
            zero: [form.zero(0) as f32, form.zero(1) as f32],
            full,
            slot,
            from,
            per_block,
            uniform,
        }
    }

    /// The conversion of a block's colour from the plan's space to RGB (none for an RGB plan).
    #[inline(always)]
    fn to_rgb_lanes<L: Lane>(&self, c: [L; 3]) -> [L; 3] {
        match &self.rgb {
            Some(m) => mat3_lanes(m, c),
            None => c,
        }
    }

    fn with_buffer<R>(&self, f: impl FnOnce(&mut [f32]) -> R) -> R {
        // The basis values and one channel's codes.
        let n = 2 * sh_count(self.max_order);
        if n <= STACK_BASIS {
            let mut stack = [0.0f32; STACK_BASIS];
            f(&mut stack)
        } else {
            let mut heap = vec![0.0f32; n];
            f(&mut heap)
        }
    }

    /// Room for the basis values of the largest order as lanes `L`, for them on the portable
    /// lanes (the recurrence's, above the closed forms), and for a block's codebook entries
    /// as lanes (a codebook form's `dim` values; none for the other forms): made once a batch,
    /// so that no block's kernel fills its own.
    #[inline(always)]
    fn with_lane_buffer<L: Lane, R>(
        &self,
        isa: L::Isa,
        f: impl FnOnce(&mut [L], &mut [f32x8], &mut [L]) -> R,
    ) -> R {
        let n = sh_count(self.max_order);
        // (No allocation for the forms without a codebook: an empty `Vec` holds none.)
        let mut values = vec![L::zero(isa); self.store.codebook.as_ref().map_or(0, |cb| cb.dim)];
        if self.max_order <= CLOSED_FORM_MAX_ORDER {
            // Every block's basis is in closed form, on the kernel's own stack.
            f(&mut [], &mut [], &mut values)
        } else if n <= STACK_LANE_BASIS {
            let mut stack = [L::zero(isa); STACK_LANE_BASIS];
            let mut wide = [f32x8::ZERO; STACK_LANE_BASIS];
            f(&mut stack, &mut wide, &mut values)
        } else {
            let mut heap = vec![L::zero(isa); n];
            let mut wide = vec![f32x8::ZERO; n];
            f(&mut heap, &mut wide, &mut values)
        }
    }
}

/// Every value of the lanes' codebook entries (`entries`, each `out.len()` values, at least
/// [`LANES`]) as lanes into `out` (value `at` into `out[at]`, as [`entry_lanes`] gives it): for
/// each eight values of the entries, eight whole-vector loads (one an entry) and a
/// [`Lane::transpose8`]; the last eight overlap the eight before where the length is not a
/// multiple of eight, and write the same values again.
///
/// # Panics
/// When an entry is shorter than `out` or `out` shorter than eight, which the codebook batch
/// never asks for.
#[inline(always)]
fn transposed_entries<L: ShLane>(isa: L::Isa, entries: &[&[f32]; LANES], out: &mut [L]) {
    let dim = out.len();
    let mut at = 0;
    while at < dim {
        let from = at.min(dim - LANES);
        let mut rows = [L::zero(isa); LANES];
        for (row, entry) in rows.iter_mut().zip(entries) {
            let values = entry[from..from + LANES]
                .first_chunk::<LANES>()
                .expect("a slice of eight values");
            *row = L::new(isa, *values);
        }
        out[from..from + LANES].copy_from_slice(&L::transpose8(rows));
        at = from + LANES;
    }
}

/// Value `at` of each lane's codebook entry (`entries`, of one length) as lanes. A plain loop:
/// the `std::array::from_fn` it replaces was left as a call per lane, compiled without the
/// kernel's instructions, and indexed the whole table (a check per lane; `BENCHMARKS.md`,
/// "SH codebooks").
///
/// # Panics
/// When `at` is past an entry's end, which a field's counts never ask for.
#[inline(always)]
fn entry_lanes<L: ShLane>(isa: L::Isa, entries: &[&[f32]; LANES], at: usize) -> L {
    let mut v = [0.0f32; LANES];
    for (v, entry) in v.iter_mut().zip(entries) {
        *v = entry[at];
    }
    L::new(isa, v)
}

/// One channel's dot product of its `count` coefficients (`coef(k)`, `T` is `f32` for the
/// scalar path, one lane of each coefficient, or `f32x8` for a whole block) with basis values,
/// summed over two independent accumulators (even and odd k) so the additions are not one
/// dependent chain, each started by its first product (not a zero it is added to, which cost
/// two additions a channel). The scalar and the lane path add in the same order, so they agree
/// bit for bit.
#[cfg_attr(not(plf_unoptimized), inline(always))]
fn channel_dot<T: Arith>(count: usize, basis: &[T], coef: impl Fn(usize) -> T) -> T {
    let n = count.min(basis.len());
    match n {
        0 => basis[0].konst(0.0),
        1 => coef(0) * basis[0],
        _ => {
            let (mut even, mut odd) = (coef(0) * basis[0], coef(1) * basis[1]);
            for k in (2..n - n % 2).step_by(2) {
                even = even + coef(k) * basis[k];
                odd = odd + coef(k + 1) * basis[k + 1];
            }
            if n % 2 == 1 {
                even = even + coef(n - 1) * basis[n - 1];
            }
            even + odd
        }
    }
}

/// One channel of order `order` stored as codes (`dc` for band 0 as a float with zero code
/// `dc_zero`, `ac(i)` the i-th coefficient above it decoded, z - q) with per-band steps
/// `steps[l]`, those above band 0 negated: the sum over bands of step_l sum_m (z - q) Y,
/// which is sum (q - z) step Y with one multiply by the step per band instead of per
/// coefficient. The scalar and the lane path run the same operations, so they agree bit for
/// bit.
///
/// The basis values of a band are read as slices of the channel's, and `ac` by indices the
/// compiler knows once `order` is, so the loops carry no bounds check then.
#[cfg_attr(not(plf_unoptimized), inline(always))]
fn coded_dot<T: Arith>(
    order: usize,
    basis: &[T],
    steps: impl Fn(usize) -> T,
    dc_zero: T,
    dc: T,
    ac: impl Fn(usize) -> T,
) -> T {
    let basis = &basis[..sh_count(order)];
    // (Band 0's basis sum is its one value.)
    let mut acc = steps(0) * (dc * basis[0] - dc_zero * basis[0]);
    // (Not `1..=order`: an inclusive range's loop may be left rolled.)
    #[allow(clippy::range_plus_one)]
    for l in 1..order + 1 {
        let (lo, hi) = (l * l, (l + 1) * (l + 1));
        let ys = &basis[lo..hi];
        // The band's first product starts its sum (not a zero it is added to).
        let mut band = ac(lo - 1) * ys[0];
        for (k, &y) in ys.iter().enumerate().skip(1) {
            band = band + ac(lo - 1 + k) * y;
        }
        acc = acc + steps(l) * band;
    }
    acc
}

/// The band of basis index `j` (its l, with l^2 <= j < (l + 1)^2).
const fn band_of(j: usize) -> usize {
    let mut l = 0;
    while (l + 1) * (l + 1) <= j {
        l += 1;
    }
    l
}

/// [`ShField::block_colour`] of byte codes held in pairs ([`Ac::Pairs`]), from the block's
/// basis times 2^15 ([`Form::leading_scale`]): per channel, band 0 as step_0 2^-15 (q Y_0
/// 2^15 - z Y_0 2^15), as [`coded_dot`] reads it, and per band l above it the exact integer
/// sum of its codes z - q times the basis values' 16-bit weights round(Y 2^15), converted
/// once and multiplied by step_l 2^-15 (negated: [`Paired::steps`]), added band after band
/// up to `top`. [`ShField::eval_with`] runs the same operations on one lane.
///
/// Two codes of the eight points a `vpmaddwd` ([`Lane::madd_i8_pairs`]), each pair's weights
/// made once for the three channels: against a conversion, a multiply and an add per code and
/// point block decoded to floats, a sign extension, a multiply-add and an integer add per two.
/// The pairs are written out one by one ([`paired_step`]), so that every band and index is
/// known to the compiler and the sums stay in registers.
#[cfg_attr(not(plf_unoptimized), inline(always))]
fn paired_block<L: ShLane>(b: usize, top: usize, basis: &[L], codes: Paired<'_>) -> [L; 3] {
    let isa = basis[0].isa();
    let zero = L::zero(isa);
    let Paired {
        dc,
        pairs,
        per_channel: m,
        steps,
        dc_zero,
    } = codes;
    // The block this batch will read STREAM_AHEAD blocks on, on its way.
    prefetch_run(dc, (b + STREAM_AHEAD) * 3, 3);
    // The codes above band 0 the block's order reads, and the pairs that hold them: never
    // more than a channel holds, `m` (the block's order is at most the channels', which all
    // have the plan's largest: `ShField::from_stored` checks every point's against it).
    let n = sh_count(top) - 1;
    let used = n.div_ceil(2);
    // (The length a block of the field's order has, known to the compiler in an order's own
    // kernel: a block of a lower order prefetches the start of the run only.)
    prefetch_short_run(pairs, (b + STREAM_AHEAD) * 3 * m, 3 * n.div_ceil(2));
    let run = &pairs[b * 3 * m..(b + 1) * 3 * m];
    let (r0, rest) = run.split_at(m);
    let (r1, r2) = rest.split_at(m);
    // Each channel's pairs the block reads, of a length known to the compiler in an order's
    // own kernel (`used`), so that no pair is checked against it: one check a channel, not
    // two a pair (69.7 instructions a point at l = 4 where the channels' full runs took
    // 75.5, 42.7 at l = 2 where they took 44.4).
    let runs = [&r0[..used], &r1[..used], &r2[..used]];
    let mut sums = [[zero; PAIRED_MAX_ORDER + 1]; 3];
    macro_rules! pairs {
        ($($k:literal)*) => {
            $(paired_step::<L, $k>(used, n, &runs, basis, &mut sums);)*
        };
    }
    // (12 pairs hold order 4's 24 codes.)
    pairs!(0 1 2 3 4 5 6 7 8 9 10 11);
    let dc = &dc[b * 3..b * 3 + 3];
    let dc_zero = L::splat(isa, dc_zero);
    let mut colour = [zero; 3];
    for (c, colour) in colour.iter_mut().enumerate() {
        let steps = &steps[c];
        let mut acc =
            L::splat(isa, steps[0]) * (L::from_u16s(isa, dc[c]) * basis[0] - dc_zero * basis[0]);
        // (A plain loop: the iterator adapters over the same values made this kernel twice
        // as long, its sums no longer in registers.)
        #[allow(clippy::needless_range_loop)]
        for l in 1..=top.min(PAIRED_MAX_ORDER) {
            acc = acc + L::splat(isa, steps[l]) * sums[c][l].i32_bits_to_f32();
        }
        *colour = acc;
    }
    colour
}

/// The weight of code `i` above band 0 (basis index i + 1) of [`paired_block`], round(Y
/// 2^15) as `i32` bits (the basis comes times 2^15: [`Form::leading_scale`]), of the block's
/// `n` codes; 0 past them.
#[cfg_attr(not(plf_unoptimized), inline(always))]
fn pair_weight<L: ShLane>(basis: &[L], n: usize, i: usize) -> L {
    if i < n {
        basis[i + 1].round_to_i32_bits()
    } else {
        L::zero(basis[0].isa())
    }
}

/// Pair `K` of [`paired_block`], if the block reads it (`K < used`): codes 2K and 2K + 1
/// above band 0 of each channel times their weights, added to their bands' integer sums
/// (with one multiply-add where both codes are of one band or the second is past the
/// block's order, two where the pair spans two bands).
#[cfg_attr(not(plf_unoptimized), inline(always))]
fn paired_step<L: ShLane, const K: usize>(
    used: usize,
    n: usize,
    runs: &[&[[i8; 2 * LANES]]; 3],
    basis: &[L],
    sums: &mut [[L; PAIRED_MAX_ORDER + 1]; 3],
) {
    if K >= used {
        return;
    }
    let (lo, hi) = const { (band_of(2 * K + 1), band_of(2 * K + 2)) };
    let (wa, wb) = (
        pair_weight(basis, n, 2 * K),
        pair_weight(basis, n, 2 * K + 1),
    );
    if lo == hi || 2 * K + 1 >= n {
        let w = L::i16_pairs(wa, wb);
        for (sum, run) in sums.iter_mut().zip(runs) {
            sum[lo] = sum[lo].add_i32(w.madd_i8_pairs(run[K]));
        }
    } else {
        let zero = L::zero(wa.isa());
        let (w_lo, w_hi) = (L::i16_pairs(wa, zero), L::i16_pairs(zero, wb));
        for (sum, run) in sums.iter_mut().zip(runs) {
            let q = run[K];
            sum[lo] = sum[lo].add_i32(w_lo.madd_i8_pairs(q));
            sum[hi] = sum[hi].add_i32(w_hi.madd_i8_pairs(q));
        }
    }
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
        self.dispatch_batch(plf_core::lanes::lane_isa(), cloud, eye, start, out)
    }
}

plf_core::range_batch! {
    /// One batch of [`ShField::reconstruct_range`], run by [`plf_core::lanes::dispatch_on`] on
    /// the best lanes of the CPU, for a field whose stored form has the id `FORM`
    /// ([`Form::id`]): a task of its own per stored form, so that each form's kernels are
    /// compiled in a function of their own.
    struct Batch<const FORM: u8> for ShField;
    kind(field) = field.form().id();
    kinds [
        Form::F32_ID,
        Form::F16_ID,
        Form::CODEBOOK_ID,
        Form::BYTES_ID,
        Form::NIBBLES_ID,
        Form::PAIRS_ID,
    ] else Form::EMPTY_ID;
}

impl<const FORM: u8> Batch<'_, FORM> {
    /// The batch on lanes `L` for the stored form `FORM`, fixed inside its loop (a closure
    /// type per form); only that form's arm is compiled into it.
    #[inline(always)]
    fn run_on<L: ShLane>(self, isa: L::Isa) -> Result<()> {
        let Self {
            field,
            cloud,
            eye,
            start,
            out,
        } = self;
        macro_rules! with_form {
            ($form:expr) => {
                field.batch::<L, _>(
                    isa,
                    #[inline(always)]
                    |b, top, basis: &[L], values: &mut [L]| {
                        field.block_colour($form, b, top, basis, values)
                    },
                    $form.basis_scale(),
                    $form.leading_scale(),
                    cloud,
                    eye,
                    start,
                    out,
                )
            };
        }
        match field.form() {
            Form::F32(v) if FORM == Form::F32_ID => with_form!(Form::F32(v)),
            Form::F16(v) if FORM == Form::F16_ID => with_form!(Form::F16(v)),
            Form::Codebook(dc, index, cb) if FORM == Form::CODEBOOK_ID => {
                with_form!(Form::Codebook(dc, index, cb))
            }
            Form::Bytes(c) if FORM == Form::BYTES_ID => with_form!(Form::Bytes(c)),
            Form::Nibbles(c) if FORM == Form::NIBBLES_ID => with_form!(Form::Nibbles(c)),
            Form::Pairs(c) if FORM == Form::PAIRS_ID => with_form!(Form::Pairs(c)),
            Form::Empty if FORM == Form::EMPTY_ID => with_form!(Form::Empty),
            // (`dispatch_batch` picks FORM by the field's form.)
            form => Err(Error::Layout(format!(
                "sh: a batch for stored form {FORM} run on a field of form {}",
                form.id()
            ))),
        }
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
        let form = match self.quantize() {
            ShQuantize::F32 => String::new(),
            q => format!(" {}", q.name()),
        };
        let form = match self.budget {
            Budget::Full => form,
            b => format!("{form} budget={}", b.name()),
        };
        let form = match self.codebook_entries() {
            None => form,
            Some(n) => format!("{form} codebook={n}"),
        };
        format!(
            "sh L={} {fit}{window}{form}, {} directions ({:?} level {}), plan {}",
            self.max_order,
            self.directions(),
            self.layout,
            self.level,
            self.plan
        )
    }

    fn channel_summary(&self) -> Vec<plf_core::ChannelSummary> {
        let names = self.plan().space().channel_names();
        let n = self.points.max(1) as f64;
        names
            .iter()
            .zip(self.plan().budgets())
            .map(|(&channel, order)| {
                let mut figures = vec![
                    ("order", f64::from(order)),
                    ("coefficients", f64::from((order + 1).pow(2))),
                ];
                if !self.orders.is_empty() {
                    // The channel's order at each point, and how many points have each.
                    let top = order as usize;
                    let mut hist = vec![0usize; top + 1];
                    for &o in &self.orders {
                        hist[usize::from(o).min(top)] += 1;
                    }
                    let mean = |f: &dyn Fn(usize) -> usize| {
                        hist.iter()
                            .enumerate()
                            .map(|(o, &h)| f(o) * h)
                            .sum::<usize>() as f64
                            / n
                    };
                    figures.push(("mean_order", mean(&|o| o)));
                    figures.push(("mean_coefficients", mean(&|o| sh_count(o))));
                    for (name, &h) in ORDER_HISTOGRAM.iter().zip(&hist) {
                        figures.push((name, h as f64));
                    }
                    if hist.len() > ORDER_HISTOGRAM.len() {
                        let rest: usize = hist[ORDER_HISTOGRAM.len()..].iter().sum();
                        figures.push((ORDER_HISTOGRAM_REST, rest as f64));
                    }
                }
                plf_core::ChannelSummary { channel, figures }
            })
            .collect()
    }

    fn resampling_count(&self) -> Option<usize> {
        Some(self.directions())
    }

    fn reordered(&self, order: &[usize]) -> Option<Box<dyn Representation>> {
        // The same form: a compact field moves its codes, an adaptive one its orders.
        let orders = if self.orders.is_empty() {
            Vec::new()
        } else {
            order.iter().map(|&i| self.orders[i]).collect()
        };
        Some(Box::new(Self::with_store(
            self.meta(),
            self.store.gathered(self.points, order),
            order.len(),
            orders,
        )))
    }

    fn bytes_read_per_point(&self) -> Option<f64> {
        // Every coefficient of the point, in its form.
        Some(self.store.bytes_per_point())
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
        // Each with every point at the plan's orders and with per-point orders (an adaptive
        // budget: blocks evaluated to their largest point's order).
        let cases = [
            [0, 0, 0],
            [1, 1, 1],
            [2, 2, 2],
            [3, 3, 3],
            [4, 4, 4],
            [6, 6, 6],
            [4, 2, 1],
            [5, 3, 0],
            [17, 8, 2],
            // Fewer than eight values above band 0 a codebook entry (read lane by lane, not
            // by a transpose).
            [1, 0, 0],
        ];
        for (orders, form, adaptive) in cases.into_iter().flat_map(|o| {
            ShQuantize::ALL
                .into_iter()
                .flat_map(move |q| [(o, q, false), (o, q, true)])
        }) {
            let mut f = field(orders, 21);
            if adaptive && form == ShQuantize::F32 && orders != [0, 0, 0] {
                // The codebook form rides on this case: five entries for 21 points.
                f = f.with_codebook(5).unwrap();
                assert_eq!(f.codebook_entries(), Some(5));
            } else if adaptive {
                let top = orders.into_iter().max().unwrap_or(0) + 1;
                let per_point = (0..21).map(|p| ((p * 5 + 1) % top) as u8).collect();
                f = f.with_orders(Budget::Auto { db: 0.5 }, per_point).unwrap();
            }
            let f = if f.codebook_entries().is_some() {
                f
            } else {
                f.quantized(form).unwrap()
            };
            for b in 0..block_count(21) {
                assert_block_equals_the_scalar_path(
                    &f,
                    b,
                    0.37,
                    0.8,
                    &format!("{orders:?} {form:?}"),
                );
            }
        }
    }

    /// Block `b` of `f`, its point p toward the direction of azimuth `turn` p and height `z`,
    /// by the batch kernel and by the scalar path: the same bits.
    fn assert_block_equals_the_scalar_path(f: &ShField, b: usize, turn: f32, z: f32, what: &str) {
        let n = sh_count(f.max_order());
        let mut buf = vec![0.0f32; 3 * n];
        let mut lane_buf = vec![f32x8::ZERO; 2 * n];
        let r = (1.0 - z * z).sqrt();
        let dir = |k: usize| {
            let t = (b * LANES + k) as f32 * turn;
            Vec3::new(t.cos() * r, t.sin() * r, z).normalize()
        };
        let lanes = |c: fn(Vec3) -> f32| f32x8::new(std::array::from_fn(|k| c(dir(k))));
        let got = f.eval_block(
            b,
            lanes(|v| v.x),
            lanes(|v| v.y),
            lanes(|v| v.z),
            &mut lane_buf,
        );
        for k in 0..LANES.min(f.points - b * LANES) {
            let p = b * LANES + k;
            let want = f.eval_with(p, dir(k), &mut buf);
            let got = got.map(|c| c.as_array()[k]);
            assert_eq!(
                got.map(f32::to_bits),
                want.map(f32::to_bits),
                "{what}, point {p} (a block of order {})",
                f.block_orders[b]
            );
        }
    }

    #[test]
    fn every_stored_form_gives_the_same_bits_on_every_kind_of_lanes() {
        use plf_core::lanes::LaneIsa;
        let n = 37;
        let positions = (0..n)
            .map(|p| Vec3::new((p as f32 * 0.7).cos(), (p as f32 * 0.7).sin(), 0.1))
            .collect();
        let normals = (0..n)
            .map(|p| Vec3::new((p as f32 * 1.3).sin(), 0.5, (p as f32 * 1.3).cos()))
            .collect();
        let cloud = PointCloud::new(positions, normals).unwrap();
        // Orders in closed form and above it (the recurrence), every stored form, a codebook,
        // and points truncated to their own orders; one order for all three channels from 1
        // to 4 (byte codes held in pairs).
        for orders in [
            [4, 2, 1],
            [1, 1, 1],
            [2, 2, 2],
            [3, 3, 3],
            [4, 4, 4],
            [6, 3, 0],
        ] {
            let f32_field = field(orders, n);
            let mut fields: Vec<ShField> = ShQuantize::ALL
                .iter()
                .map(|&q| f32_field.quantized(q).unwrap())
                .collect();
            fields.push(f32_field.with_codebook(5).unwrap());
            let own = (0..n)
                .map(|p| (p % 7).min(orders[0] as usize) as u8)
                .collect();
            fields.push(
                f32_field
                    .quantized(ShQuantize::Q5)
                    .unwrap()
                    .with_orders(Budget::Auto { db: 0.5 }, own)
                    .unwrap(),
            );
            for f in &fields {
                for eye in [Vec3::new(3.0, 2.0, 1.0), Vec3::new(0.1, -0.3, -5.0)] {
                    let run = |isa| {
                        let mut out = vec![[f32::NAN; 3]; n - 3];
                        f.dispatch_batch(isa, &cloud, eye, 3, &mut out).unwrap();
                        out.iter()
                            .flatten()
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    };
                    let portable = run(LaneIsa::Portable);
                    assert_eq!(
                        portable,
                        run(LaneIsa::X86V3),
                        "orders {orders:?}, {}",
                        f.describe()
                    );
                    for (k, c) in portable.chunks(3).enumerate() {
                        let p = 3 + k;
                        let d = eye - cloud.positions()[p];
                        let want = f.reconstruct_direction(&cloud, p, d).unwrap();
                        assert_eq!(c, want.map(f32::to_bits), "point {p}, {}", f.describe());
                    }
                }
            }
        }
    }

    /// Byte codes of fields whose channels share one order up to 4 are multiplied in
    /// integers ([`Ac::Pairs`]); what that reads differs from the float decoding of the same
    /// codes, sum_j c_j Y_j, only by the weights' rounding (|Y - w 2^-15| <= 2^-16, so at most
    /// 2^-16 sum_{j > 0} |c_j|) and the float roundings of a few terms. Other fields keep the
    /// kernel of one code a coefficient.
    #[test]
    fn paired_codes_read_within_the_weights_rounding_of_the_float_decoding() {
        let points = 21;
        for orders in [[1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4]] {
            // RGB: the kernel's sums are the colours (no conversion after them).
            let plan = ChannelPlan::new(plf_color::ColorSpace::Rgb, orders);
            let stride: usize = orders.map(|o| sh_count(o as usize)).iter().sum();
            let coeffs = (0..points * stride)
                .map(|i| ((i * 53) % 97) as f32 / 97.0 - 0.5)
                .collect();
            let f = ShField::from_parts(
                plan,
                ShFit::Projection,
                BandWindow::None,
                SphereLayout::Vertices,
                2,
                coeffs,
            )
            .unwrap();
            for form in [ShQuantize::Q8, ShQuantize::Q6, ShQuantize::Q5] {
                let q = f.quantized(form).unwrap();
                assert!(
                    q.store.pair_layout().is_some(),
                    "{orders:?} {form:?} is paired"
                );
                let basis = ShBasis::<f64>::new(q.max_order());
                let mut y = vec![0.0f64; basis.len()];
                let mut buf = vec![0.0f32; 3 * basis.len()];
                for p in 0..points {
                    let t = p as f32 * 0.61;
                    let d = Vec3::new(t.cos() * 0.7, t.sin() * 0.7, 0.5).normalize();
                    basis.eval(d.as_dvec3().to_array(), &mut y);
                    let got = q.eval_with(p, d, &mut buf);
                    let mut at = 0;
                    for (c, &o) in orders.iter().enumerate() {
                        let n = sh_count(o as usize);
                        let c_j = |j: usize| f64::from(q.coefficient(p, at + j));
                        let want: f64 = (0..n).map(|j| c_j(j) * y[j]).sum();
                        let above: f64 = (1..n).map(|j| c_j(j).abs()).sum();
                        let all: f64 = (0..n).map(|j| c_j(j).abs()).sum();
                        let tol = above / 65536.0 + 64.0 * f64::from(f32::EPSILON) * (all + 1.0);
                        let err = (f64::from(got[c]) - want).abs();
                        assert!(
                            err <= tol,
                            "{orders:?} {form:?} point {p} channel {c}: {} vs {want} (off \
                             {err:e}, allowed {tol:e})",
                            got[c]
                        );
                        at += n;
                    }
                }
            }
        }
        for (orders, form) in [
            ([4, 2, 1], ShQuantize::Q8),
            ([5, 5, 5], ShQuantize::Q8),
            ([0, 0, 0], ShQuantize::Q8),
            ([2, 2, 2], ShQuantize::Q4),
        ] {
            let q = field(orders, 9).quantized(form).unwrap();
            assert!(
                q.store.pair_layout().is_none(),
                "{orders:?} {form:?} is not paired"
            );
        }
    }

    /// The paired kernel reads a block's pairs up to the block's own order, which it takes to
    /// be at most the channels' (all of them the plan's largest): blocks of every order below
    /// the field's agree with the scalar path bit for bit, and a stored field one of whose
    /// points has an order above the plan's is refused with an error naming the point.
    #[test]
    fn paired_blocks_of_lower_orders_read_their_own_pairs_and_orders_above_the_plan_are_refused() {
        for order in 1..=PAIRED_MAX_ORDER {
            // Block b's points all of order b, up to the field's; a partial last block.
            let points = LANES * (order + 1) + 3;
            let per_point = (0..points).map(|p| (p / LANES).min(order) as u8).collect();
            let f = field([order as u32; 3], points)
                .with_orders(Budget::Auto { db: 0.5 }, per_point)
                .unwrap()
                .quantized(ShQuantize::Q8)
                .unwrap();
            assert!(f.store.pair_layout().is_some(), "order {order} is paired");
            for b in 0..block_count(points) {
                assert_eq!(usize::from(f.block_orders[b]), b.min(order));
                assert_block_equals_the_scalar_path(&f, b, 0.53, -0.7, &format!("order {order}"));
            }
            let mut data = ShFieldData::from(f);
            data.orders[5] = order as u8 + 1;
            let err = ShField::try_from(data).unwrap_err().to_string();
            assert!(
                err.contains(&format!("point 5 has order {}", order + 1))
                    && err.contains("above the plan's largest"),
                "{err}"
            );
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
