//! The per-point encode pipeline shared by every backend.

use glam::Vec3;
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use crate::interpolant::{InterpolantShape, TangentInterpolant, TargetIndex, Value3};
use crate::points::PointCloud;
use crate::representation::{Representation, Resampler};
use crate::samples::SampleSet;
use crate::{Error, Result};

/// What a fitter sees of one point: the paper's resampled values and the samples themselves.
#[derive(Debug, Clone, Copy)]
pub struct PointInput<'a> {
    /// Interpolated RGB values at the resampler's targets, in target order (the paper's
    /// pipeline: Delaunay interpolation on the tangent plane, CONVENTIONS 2).
    pub resampled: &'a [Value3],
    /// The point's samples as unit directions in its local frame (x = d.t, y = d.b, z = d.n > 0;
    /// samples below the horizon were dropped when the sample set was built).
    pub local: &'a [Vec3],
    /// The samples' RGB values, parallel to `local`.
    pub values: &'a [Value3],
}

/// The fitting half of a backend: turns each point's samples (resampled, or as they are) into
/// its coefficients, and the per-point results into a [`Representation`].
///
/// # Note to implementors
/// [`encode`] calls, in order: [`Fitter::resampler`] once; then, in parallel over points,
/// [`Fitter::new_scratch`] once per worker and [`Fitter::fit_point`] once per point with the
/// interpolated RGB values at the resampler's targets (in target order) and the raw samples in
/// the local frame ([`PointInput`]); finally [`Fitter::assemble`] once with every point's fit in
/// point order. A fit to the paper's resampling reads `resampled`; a sample-faithful fit reads
/// `local` and `values` (and may use `resampled` as a prior where samples are sparse).
pub trait Fitter: Sync {
    /// The representation this fitter produces.
    type Output: Representation;
    /// Per-worker scratch space, reused across points (no allocation per point).
    type Scratch: Send;
    /// One point's fitted data. Serializable, so that the points of a field can be fitted in
    /// shards on different machines ([`encode_fits`]) and assembled together afterwards
    /// ([`assemble_fits`]) into the field one encode of every point gives.
    type PointFit: Send + serde::Serialize + serde::de::DeserializeOwned;

    /// The target domain.
    fn resampler(&self) -> &dyn Resampler;

    /// Fresh scratch space for one worker.
    fn new_scratch(&self) -> Self::Scratch;

    /// Fit one point from its samples ([`PointInput`]).
    ///
    /// # Errors
    /// A backend error naming `point` (for example [`Error::Numerical`]).
    fn fit_point(
        &self,
        point: usize,
        input: &PointInput<'_>,
        scratch: &mut Self::Scratch,
    ) -> Result<Self::PointFit>;

    /// Assemble the field from every point's fit, in point order.
    ///
    /// # Errors
    /// A backend error (for example when the field would be too large to index).
    fn assemble(&self, fits: Vec<Self::PointFit>) -> Result<Self::Output>;
}

/// What an encode saw, for reports.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EncodeReport {
    /// Points encoded.
    pub points: usize,
    /// Samples used (above the horizon).
    pub samples: usize,
    /// Samples dropped below the horizon when the sample set was built.
    pub dropped_below_horizon: u64,
    /// Points with no sample at all (their colour is zero everywhere).
    pub points_without_samples: usize,
    /// Points whose samples all had one tangent-plane position.
    pub points_single_site: usize,
    /// Points whose samples were collinear on the tangent plane.
    pub points_collinear: usize,
    /// Samples merged into another at the same tangent-plane position.
    pub duplicates_merged: usize,
    /// Resampling targets per point.
    pub targets: usize,
}

/// Encode a sample set with a backend: per point, project the samples to the tangent plane,
/// interpolate ([`TangentInterpolant`]) at the resampler's targets, fit; in parallel over points
/// (rayon, with the default `parallel` feature); `progress` is called with the number of points finished since the last call.
///
/// # Errors
/// The first error of any point (interpolation or fit), naming the point.
pub fn encode<F: Fitter>(
    samples: &SampleSet,
    fitter: &F,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(F::Output, EncodeReport)> {
    let mut state = ChunkState::new(fitter);
    state.fit(samples, fitter, progress)?;
    let (field, report) = state.finish(fitter)?;
    Ok((field, report))
}

/// Encode sample sets that arrive in chunks of consecutive points (simulated or captured a
/// chunk at a time), so that only one chunk's samples are in memory at once: the samples of
/// each chunk are resampled and fitted (in parallel), kept only as their fits, and dropped
/// before the next chunk is read. The field, the cloud and the report equal those of
/// [`encode`] on the concatenated sample set (tested bit for bit).
///
/// Returns the field, the cloud of every point (the chunks' clouds in order) and the report.
///
/// # Errors
/// The first error the iterator yields, returned as it is (a chunk producer names points in
/// the whole cloud, as [`Error::offset_points`] lets it), or the first error of any point's
/// resampling or fit, naming the point by its index in the whole cloud.
pub fn encode_chunks<F, I>(
    chunks: I,
    fitter: &F,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(F::Output, PointCloud, EncodeReport)>
where
    F: Fitter,
    I: IntoIterator<Item = Result<SampleSet>>,
{
    let mut state = ChunkState::new(fitter);
    let mut cloud = PointCloud::default();
    for chunk in chunks {
        let set = chunk?;
        state.fit(&set, fitter, progress)?;
        cloud.append(set.points());
    }
    let (field, report) = state.finish(fitter)?;
    Ok((field, cloud, report))
}

/// The first half of [`encode_chunks`] for one shard of a field's points: the chunks are
/// resampled and fitted as there, and the per-point fits returned, serialized (postcard), with
/// the cloud and the report, without assembling a field. [`assemble_fits`] of every shard's
/// fits, in point order, is the field [`encode_chunks`] of all the points gives, bit for bit
/// (a field-wide step of the assembly, such as a quantiser's scale or a codebook, sees every
/// point).
///
/// # Errors
/// As [`encode_chunks`], a point named by its index in the whole cloud, the shard's first point
/// being `first_point` (a chunk's own error is returned as it is: its producer names points in
/// the whole cloud); [`Error::Layout`] if the fits cannot be serialized.
pub fn encode_fits<F, I>(
    chunks: I,
    first_point: usize,
    fitter: &F,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<u8>, PointCloud, EncodeReport)>
where
    F: Fitter,
    I: IntoIterator<Item = Result<SampleSet>>,
{
    let mut state = ChunkState::new(fitter);
    state.first_point = first_point;
    let mut cloud = PointCloud::default();
    for chunk in chunks {
        let set = chunk?;
        state.fit(&set, fitter, progress)?;
        cloud.append(set.points());
    }
    let bytes = postcard::to_stdvec(&state.fits)
        .map_err(|e| Error::Layout(format!("serializing the shard's fits: {e}")))?;
    Ok((bytes, cloud, state.report))
}

/// The second half: assemble the field from the serialized fits of every shard ([`encode_fits`]),
/// in point order.
///
/// # Errors
/// [`Error::Layout`] naming the shard whose fits do not decode as this fitter's (another
/// backend's, or damaged), or the assembly's error.
pub fn assemble_fits<F: Fitter>(fitter: &F, shards: &[&[u8]]) -> Result<F::Output> {
    let mut fits = Vec::new();
    for (i, bytes) in shards.iter().enumerate() {
        let (part, rest): (Vec<F::PointFit>, _) = postcard::take_from_bytes(bytes)
            .map_err(|e| Error::Layout(format!("shard {i}: its fits do not decode: {e}")))?;
        if !rest.is_empty() {
            return Err(Error::Layout(format!(
                "shard {i}: {} bytes after its fits",
                rest.len()
            )));
        }
        fits.extend(part);
    }
    fitter.assemble(fits)
}

/// The fits and the report so far of an encode over chunks.
struct ChunkState<P> {
    fits: Vec<P>,
    report: EncodeReport,
    /// Index in the whole cloud of the first point fitted here (a shard's first point).
    first_point: usize,
    /// The resampler's targets, bucketed once for every chunk and point.
    index: TargetIndex,
}

impl<P: Send> ChunkState<P> {
    fn new<F: Fitter<PointFit = P>>(fitter: &F) -> Self {
        let targets = fitter.resampler().targets();
        Self {
            fits: Vec::new(),
            first_point: 0,
            report: EncodeReport {
                targets: targets.len(),
                ..EncodeReport::default()
            },
            index: TargetIndex::new(targets),
        }
    }

    /// Resample and fit the points of one chunk, which follow the points fitted so far.
    fn fit<F: Fitter<PointFit = P>>(
        &mut self,
        samples: &SampleSet,
        fitter: &F,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<()> {
        let index = &self.index;
        let first = self.first_point + self.report.points;
        let init = || (fitter.new_scratch(), PointBuffers::default());
        let one = |(scratch, bufs): &mut (F::Scratch, PointBuffers), point: usize| {
            let stats = resample_point(samples, point, first + point, index, bufs)?;
            let input = PointInput {
                resampled: &bufs.resampled,
                local: &bufs.local,
                values: &bufs.values,
            };
            let fit = fitter.fit_point(first + point, &input, scratch)?;
            progress(1);
            Ok((fit, stats))
        };
        let n = samples.point_count();
        // In parallel over points with the `parallel` feature, else in order on this thread.
        #[cfg(feature = "parallel")]
        let results: Vec<(F::PointFit, PointStats)> = (0..n)
            .into_par_iter()
            .with_min_len(64)
            .map_init(init, one)
            .collect::<Result<_>>()?;
        #[cfg(not(feature = "parallel"))]
        let results: Vec<(F::PointFit, PointStats)> = {
            let mut state = init();
            (0..n).map(|p| one(&mut state, p)).collect::<Result<_>>()?
        };
        let report = &mut self.report;
        report.points += samples.point_count();
        report.samples += samples.sample_count();
        report.dropped_below_horizon += samples.total_dropped_below_horizon();
        self.fits.reserve(results.len());
        for (fit, s) in results {
            match s.shape {
                InterpolantShape::Empty => report.points_without_samples += 1,
                InterpolantShape::Single => report.points_single_site += 1,
                InterpolantShape::Collinear => report.points_collinear += 1,
                _ => {}
            }
            report.duplicates_merged += s.merged;
            self.fits.push(fit);
        }
        Ok(())
    }

    fn finish<F: Fitter<PointFit = P>>(self, fitter: &F) -> Result<(F::Output, EncodeReport)> {
        Ok((fitter.assemble(self.fits)?, self.report))
    }
}

#[derive(Default)]
struct PointBuffers {
    uv: Vec<[f64; 2]>,
    local: Vec<Vec3>,
    values: Vec<Value3>,
    resampled: Vec<Value3>,
}

struct PointStats {
    shape: InterpolantShape,
    merged: usize,
}

/// Resample point `point` of `samples`; errors name `global`, its index in the whole cloud.
fn resample_point(
    samples: &SampleSet,
    point: usize,
    global: usize,
    index: &TargetIndex,
    bufs: &mut PointBuffers,
) -> Result<PointStats> {
    let frame = samples.points().frame(point);
    let (dirs, vals) = samples.point_samples(point);
    bufs.uv.clear();
    bufs.local.clear();
    bufs.values.clear();
    for (d, v) in dirs.iter().zip(vals) {
        let l = frame.to_local(*d);
        bufs.uv.push([f64::from(l.x), f64::from(l.y)]);
        bufs.local.push(l);
        bufs.values.push(v.map(f64::from));
    }
    let interp = TangentInterpolant::new(&bufs.uv, &bufs.values).map_err(|e| Error::Numerical {
        point: global,
        reason: e.to_string(),
    })?;
    interp.eval_indexed(index, &mut bufs.resampled);
    Ok(PointStats {
        shape: interp.shape(),
        merged: dirs.len() - interp.site_count(),
    })
}
