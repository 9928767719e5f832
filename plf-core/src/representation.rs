//! The traits every backend implements: [`Resampler`], [`Representation`], [`Reconstructor`].

use std::any::Any;
use std::fmt::Debug;

use glam::Vec3;
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use crate::frame::{local_view, scaled_local, view_direction};
use crate::points::PointCloud;
use crate::{Error, Result};

/// A backend's target domain on the tangent plane: where the shared interpolant is evaluated
/// before the fit.
///
/// # Note to implementors
/// `targets` is called once per encode and then shared by every point; it must be cheap to
/// borrow. Positions lie in [-1, 1]^2 (grid cell centres may lie outside the unit disk; the
/// interpolant is defined there too).
pub trait Resampler: Sync {
    /// Tangent-plane positions (u, v) at which each point's interpolant is evaluated.
    fn targets(&self) -> &[[f64; 2]];
}

/// Reconstruction of colour from a fitted field: one direction of one point, and the batch call a
/// renderer makes every frame.
///
/// Colours are RGB, `f32`, in the units of the input samples. Directions are world unit vectors
/// from the point toward the eye. Directions at or below a point's horizon, and an eye exactly at
/// the point, follow [`view_direction`].
///
/// # Note to implementors
/// Implement [`Reconstructor::reconstruct_local`] (the reference path) and
/// [`Reconstructor::reconstruct_range`] (the batch kernel, monomorphised, no allocation and no
/// dynamic dispatch per point); [`for_each_view`] does the per-point frame transform for a
/// scalar kernel, and [`crate::lanes::for_each_view_block`] (or its prefetching two-stage form
/// [`crate::lanes::for_each_view_block_ahead`]) eight points at a time for a lane kernel, with
/// results bit-identical to the scalar path. The other methods have defaults built on those two.
pub trait Reconstructor: Sync {
    /// Number of points the field holds.
    fn point_count(&self) -> usize;

    /// RGB colour of point `point` toward a local view direction (as [`view_direction`] returns:
    /// unit, z >= 0) in the point's frame.
    ///
    /// # Panics
    /// When `point >= self.point_count()`.
    fn reconstruct_local(&self, point: usize, local: Vec3) -> [f32; 3];

    /// Batch: the colours of points `start .. start + out.len()` for one eye position (world).
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`] when the range passes the end of the field or of `cloud`,
    /// [`Error::NonFiniteQuery`] for a non-finite eye.
    fn reconstruct_range(
        &self,
        cloud: &PointCloud,
        eye: Vec3,
        start: usize,
        out: &mut [[f32; 3]],
    ) -> Result<()>;

    /// Batch over an index list: `out[k]` = colour of point `indices[k]` for one eye position.
    ///
    /// # Errors
    /// [`Error::BufferLength`] when `out` and `indices` differ in length,
    /// [`Error::IndexOutOfRange`] for an index past the end, [`Error::NonFiniteQuery`] for a
    /// non-finite eye.
    fn reconstruct_indices(
        &self,
        cloud: &PointCloud,
        eye: Vec3,
        indices: &[u32],
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        check_query(cloud, self.point_count(), eye)?;
        if indices.len() != out.len() {
            return Err(Error::BufferLength {
                expected: indices.len(),
                got: out.len(),
            });
        }
        let n = self.point_count();
        for (slot, &i) in out.iter_mut().zip(indices) {
            let i = i as usize;
            if i >= n {
                return Err(Error::IndexOutOfRange { index: i, len: n });
            }
            let local = local_view(cloud.positions()[i], cloud.normals()[i], eye);
            *slot = self.reconstruct_local(i, local);
        }
        Ok(())
    }

    /// Batch over every point, on the calling thread. `out` must hold `point_count()` colours.
    ///
    /// # Errors
    /// As [`Reconstructor::reconstruct_range`], and [`Error::BufferLength`].
    fn reconstruct_all(&self, cloud: &PointCloud, eye: Vec3, out: &mut [[f32; 3]]) -> Result<()> {
        if out.len() != self.point_count() {
            return Err(Error::BufferLength {
                expected: self.point_count(),
                got: out.len(),
            });
        }
        self.reconstruct_range(cloud, eye, 0, out)
    }

    /// Batch over every point on the rayon thread pool, in chunks of at most [`PAR_CHUNK`]
    /// points (smaller for small fields, so that every thread gets work); without the
    /// `parallel` feature, [`Reconstructor::reconstruct_all`] on this thread.
    ///
    /// # Errors
    /// As [`Reconstructor::reconstruct_all`].
    fn par_reconstruct_all(
        &self,
        cloud: &PointCloud,
        eye: Vec3,
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        if out.len() != self.point_count() {
            return Err(Error::BufferLength {
                expected: self.point_count(),
                got: out.len(),
            });
        }
        #[cfg(feature = "parallel")]
        {
            let chunk = par_chunk(out.len());
            out.par_chunks_mut(chunk)
                .enumerate()
                .try_for_each(|(c, part)| self.reconstruct_range(cloud, eye, c * chunk, part))
        }
        #[cfg(not(feature = "parallel"))]
        self.reconstruct_range(cloud, eye, 0, out)
    }

    /// Colour of one point toward a world direction (point to eye; need not be unit length:
    /// its local coordinates, [`scaled_local`], are normalised once, by [`view_direction`], as
    /// the batch does those of `eye - position`, so that `direction = eye - position` gives
    /// the batch's colour bit for bit).
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`], or [`Error::NonFiniteQuery`] for a non-finite direction.
    fn reconstruct_direction(
        &self,
        cloud: &PointCloud,
        point: usize,
        direction: Vec3,
    ) -> Result<[f32; 3]> {
        if point >= self.point_count() || point >= cloud.len() {
            return Err(Error::IndexOutOfRange {
                index: point,
                len: self.point_count().min(cloud.len()),
            });
        }
        if !direction.is_finite() {
            return Err(Error::NonFiniteQuery {
                what: "direction",
                value: direction.to_array(),
            });
        }
        let local = scaled_local(cloud.normals()[point], direction);
        Ok(self.reconstruct_local(point, view_direction(local)))
    }
}

/// Largest number of points per parallel task in [`Reconstructor::par_reconstruct_all`].
pub const PAR_CHUNK: usize = 8192;

/// Points per parallel task for `n` points: about four tasks per thread, at least 256 points
/// (so that task overhead stays negligible) and at most [`PAR_CHUNK`].
pub fn par_chunk(n: usize) -> usize {
    #[cfg(feature = "parallel")]
    let threads = rayon::current_num_threads();
    #[cfg(not(feature = "parallel"))]
    let threads = 1;
    (n / (4 * threads).max(1)).clamp(256, PAR_CHUNK)
}

fn check_query(cloud: &PointCloud, n: usize, eye: Vec3) -> Result<()> {
    if !eye.is_finite() {
        return Err(Error::NonFiniteQuery {
            what: "eye position",
            value: eye.to_array(),
        });
    }
    if cloud.len() < n {
        return Err(Error::IndexOutOfRange {
            index: n.saturating_sub(1),
            len: cloud.len(),
        });
    }
    Ok(())
}

/// The checks of a batch over `start .. start + len` of a field of `n` points.
pub(crate) fn check_range(
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    len: usize,
) -> Result<()> {
    check_query(cloud, n, eye)?;
    let end = start.saturating_add(len);
    if end > n {
        return Err(Error::IndexOutOfRange {
            index: end - 1,
            len: n,
        });
    }
    Ok(())
}

/// The batch driver a backend's [`Reconstructor::reconstruct_range`] calls: checks the query,
/// then for each point `i` in `start .. start + out.len()` computes the local view direction (frame
/// built from the normal, eye direction, horizon rule) and stores `kernel(i, local)`.
///
/// Generic over the kernel, so it is inlined and monomorphised per backend: no dynamic dispatch
/// and no allocation per point.
///
/// # Errors
/// [`Error::NonFiniteQuery`] for a non-finite eye; [`Error::IndexOutOfRange`] when the range
/// passes `n` (the field's point count) or the cloud's end.
#[inline]
pub fn for_each_view<K>(
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    mut kernel: K,
) -> Result<()>
where
    K: FnMut(usize, Vec3) -> [f32; 3],
{
    check_range(cloud, n, eye, start, out.len())?;
    let end = start + out.len();
    let positions = &cloud.positions()[start..end];
    let normals = &cloud.normals()[start..end];
    for (k, ((slot, &p), &nrm)) in out.iter_mut().zip(positions).zip(normals).enumerate() {
        *slot = kernel(start + k, local_view(p, nrm, eye));
    }
    Ok(())
}

/// The fitted, serialisable data of a whole field for one backend (struct of arrays, not a box
/// per point), serialisable as a trait object through erased-serde.
///
/// # Note to implementors
/// `kind` is the stable lowercase tag under which the backend registers its deserializer
/// ([`crate::Registration`]), never a Rust type name; it is written into files, so it must never
/// change once released.
///
/// `Any` is a supertrait so that a `&dyn Representation` upcasts to `&dyn Any`, for a backend
/// tool that recognises its own type (the SH backend's exact 3DGS conversion); tools ask of any
/// field through the defaulted methods instead.
pub trait Representation: erased_serde::Serialize + Reconstructor + Send + Debug + Any {
    /// The stable lowercase kind tag (`"svd"`, `"sh"`).
    fn kind(&self) -> &'static str;

    /// Exact bytes of this representation's payload in a `.plf` file: its postcard encoding
    /// (implement as [`payload_bytes`]`(self)`). The file adds its fixed header, the point table
    /// and the checksum around it.
    fn stored_bytes(&self) -> u64;

    /// Human-readable parameters (`"svd 40x40 tau=20% nearest, plan rgb k<=40"`), for reports.
    fn describe(&self) -> String;

    /// What a tool shows of each colour channel (`inspect`, the matrix): the channel's name and
    /// the backend's figures for it, such as an SVD's mean and largest rank or an SH order.
    /// Empty by default.
    fn channel_summary(&self) -> Vec<ChannelSummary> {
        Vec::new()
    }

    /// The resampling targets per point the fit used (grid cells, sphere directions), for
    /// reports; `None` when the backend does not resample.
    fn resampling_count(&self) -> Option<usize> {
        None
    }

    /// A field of `n` points whose point i is this field's point i mod `point_count()` (for
    /// benches at scale from a small fit); `None` when the backend does not offer it or the
    /// field has no points.
    ///
    /// The default takes [`Representation::reordered`] of `i mod point_count()`.
    fn tiled(&self, n: usize) -> Option<Box<dyn Representation>> {
        let base = self.point_count();
        if base == 0 {
            return None;
        }
        let order: Vec<usize> = (0..n).map(|i| i % base).collect();
        self.reordered(&order)
    }

    /// A field whose point i is this field's point `order[i]`, in the same stored form (for
    /// writing a field's points along a space-filling curve, [`crate::PointOrder`], and for
    /// [`Representation::tiled`]); each point's colour is the same as before, bit for bit.
    /// `None` when the backend does not offer it.
    ///
    /// # Panics
    /// When an index of `order` is not below `point_count()`.
    fn reordered(&self, order: &[usize]) -> Option<Box<dyn Representation>> {
        let _ = order;
        None
    }

    /// Bytes of this field's data a batch reconstruction reads per point, beyond the point's
    /// position and normal (for comparing a kernel with the machine's memory bandwidth);
    /// `None` when unknown.
    fn bytes_read_per_point(&self) -> Option<f64> {
        None
    }
}

erased_serde::serialize_trait_object!(Representation);

/// One colour channel of a field, as [`Representation::channel_summary`] reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSummary {
    /// The channel's name in its colour space (`R`, `Y`, ...).
    pub channel: &'static str,
    /// Named figures (`("mean_rank", 2.6)`, `("order", 4.0)`), in the backend's order.
    pub figures: Vec<(&'static str, f64)>,
}

impl ChannelSummary {
    /// The figure named `name`, if the backend reports it.
    pub fn figure(&self, name: &str) -> Option<f64> {
        self.figures
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
}

/// The exact length of a representation's payload encoding (postcard, the `.plf` payload
/// format), counted without allocating the bytes.
pub fn payload_bytes(repr: &dyn Representation) -> u64 {
    postcard::serialize_with_flavor::<dyn Representation, _, usize>(
        repr,
        postcard::ser_flavors::Size::default(),
    )
    .map_or(0, |n| n as u64)
}
