//! Colour samples of every point of a field, struct of arrays.

use glam::Vec3;

use crate::points::PointCloud;
use crate::{Error, Result};

/// Largest colour magnitude accepted. Fitted coefficients can exceed the input by a factor of the
/// resampling size (a singular value of an m x n grid is at most sqrt(m n) times its largest
/// entry), and they are stored in `f32`, whose largest finite value is about 3.4e38.
pub const MAX_VALUE_MAGNITUDE: f64 = 1e34;

/// A field-wide sample set: per point, the unit directions toward the cameras that saw it (world
/// coordinates, point to eye) and the colour seen, as shared arrays indexed through per-point
/// offsets.
///
/// Built and validated by [`SampleSet::new`] or [`SampleSetBuilder`]; samples below the horizon
/// (z = d.n <= 0) are dropped there and counted per point ([`SampleSet::dropped_below_horizon`]),
/// never silently used.
#[derive(Debug, Clone, Default)]
pub struct SampleSet {
    points: PointCloud,
    offsets: Vec<usize>,
    directions: Vec<Vec3>,
    values: Vec<[f32; 3]>,
    dropped: Vec<u32>,
}

impl SampleSet {
    /// Validate user data into a sample set.
    ///
    /// `offsets` has `points.len() + 1` entries, starts at 0, never decreases and ends at
    /// `directions.len() == values.len()`; the samples of point `i` are
    /// `offsets[i]..offsets[i + 1]`. Directions need not be unit length; they are normalised.
    ///
    /// # Errors
    /// [`Error::Layout`] for inconsistent lengths or offsets; [`Error::InvalidDirection`] for a
    /// zero or non-finite direction and [`Error::NonFiniteValue`] for a NaN or infinite colour,
    /// each naming the point and the sample; [`Error::ValueOutOfRange`] for a colour larger than
    /// [`MAX_VALUE_MAGNITUDE`].
    pub fn new(
        points: PointCloud,
        offsets: Vec<usize>,
        directions: Vec<Vec3>,
        values: Vec<[f32; 3]>,
    ) -> Result<Self> {
        if offsets.len() != points.len() + 1 {
            return Err(Error::Layout(format!(
                "{} offsets for {} points (need points + 1)",
                offsets.len(),
                points.len()
            )));
        }
        if directions.len() != values.len() {
            return Err(Error::Layout(format!(
                "{} directions but {} values",
                directions.len(),
                values.len()
            )));
        }
        if offsets[0] != 0 || offsets[points.len()] != directions.len() {
            return Err(Error::Layout(format!(
                "offsets must run from 0 to {} (the sample count), got {}..{}",
                directions.len(),
                offsets[0],
                offsets[points.len()]
            )));
        }
        if let Some(i) = offsets.windows(2).position(|w| w[0] > w[1]) {
            return Err(Error::Layout(format!(
                "offsets decrease at point {i}: {} > {}",
                offsets[i],
                offsets[i + 1]
            )));
        }
        let mut kept_offsets = Vec::with_capacity(offsets.len());
        let mut kept_dirs = Vec::with_capacity(directions.len());
        let mut kept_values = Vec::with_capacity(values.len());
        let mut dropped = vec![0u32; points.len()];
        kept_offsets.push(0);
        for point in 0..points.len() {
            let n = points.normals()[point];
            for (sample, idx) in (offsets[point]..offsets[point + 1]).enumerate() {
                let d = directions[idx];
                let d = d.try_normalize().ok_or(Error::InvalidDirection {
                    point,
                    sample,
                    direction: d.to_array(),
                })?;
                let v = values[idx];
                check_value(v, point, sample)?;
                if d.dot(n) <= 0.0 {
                    dropped[point] += 1;
                    continue;
                }
                kept_dirs.push(d);
                kept_values.push(v);
            }
            kept_offsets.push(kept_dirs.len());
        }
        Ok(Self {
            points,
            offsets: kept_offsets,
            directions: kept_dirs,
            values: kept_values,
            dropped,
        })
    }

    /// The points `range` with their samples, as they are here (nothing is validated or
    /// normalised again): a shard of this set.
    ///
    /// # Panics
    /// When `range` passes the end of the points.
    pub fn range(&self, range: std::ops::Range<usize>) -> SampleSet {
        let (a, b) = (self.offsets[range.start], self.offsets[range.end]);
        let points = PointCloud::from_validated(
            self.points.positions()[range.clone()].to_vec(),
            self.points.normals()[range.clone()].to_vec(),
        );
        Self {
            points,
            offsets: self.offsets[range.start..=range.end]
                .iter()
                .map(|o| o - a)
                .collect(),
            directions: self.directions[a..b].to_vec(),
            values: self.values[a..b].to_vec(),
            dropped: self.dropped[range].to_vec(),
        }
    }

    /// The points (positions and unit normals).
    pub fn points(&self) -> &PointCloud {
        &self.points
    }

    /// Number of points.
    pub fn point_count(&self) -> usize {
        self.points.len()
    }

    /// Number of kept samples over all points.
    pub fn sample_count(&self) -> usize {
        self.directions.len()
    }

    /// The kept samples of point `i`: unit world directions (point to eye) and colours.
    ///
    /// # Panics
    /// When `i >= self.point_count()`.
    pub fn point_samples(&self, i: usize) -> (&[Vec3], &[[f32; 3]]) {
        let r = self.offsets[i]..self.offsets[i + 1];
        (&self.directions[r.clone()], &self.values[r])
    }

    /// Per point, the number of input samples dropped because they were at or below the horizon.
    pub fn dropped_below_horizon(&self) -> &[u32] {
        &self.dropped
    }

    /// Total number of samples dropped below the horizon.
    pub fn total_dropped_below_horizon(&self) -> u64 {
        self.dropped.iter().map(|&d| u64::from(d)).sum()
    }

    /// Offsets of each point's samples into the shared arrays (`point_count() + 1` entries).
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// The same samples with every colour passed through `f` (for example a change of colour
    /// encoding); points, directions and dropped counts are kept.
    ///
    /// # Errors
    /// [`Error::NonFiniteValue`] or [`Error::ValueOutOfRange`] naming the point and sample when
    /// `f` returns a colour that [`SampleSet::new`] would refuse.
    pub fn map_values(mut self, f: impl Fn([f32; 3]) -> [f32; 3]) -> Result<Self> {
        for p in 0..self.points.len() {
            for s in self.offsets[p]..self.offsets[p + 1] {
                let v = f(self.values[s]);
                check_value(v, p, s - self.offsets[p])?;
                self.values[s] = v;
            }
        }
        Ok(self)
    }
}

/// A colour [`SampleSet::new`] accepts: finite, magnitude at most [`MAX_VALUE_MAGNITUDE`].
fn check_value(v: [f32; 3], point: usize, sample: usize) -> Result<()> {
    if v.iter().any(|c| !c.is_finite()) {
        return Err(Error::NonFiniteValue {
            point,
            sample,
            value: v,
        });
    }
    let magnitude = v.iter().fold(0.0f64, |m, c| m.max(f64::from(c.abs())));
    if magnitude > MAX_VALUE_MAGNITUDE {
        return Err(Error::ValueOutOfRange {
            point,
            magnitude,
            limit: MAX_VALUE_MAGNITUDE,
        });
    }
    Ok(())
}

/// Builds a [`SampleSet`] one point at a time.
///
/// ```
/// use glam::Vec3;
/// use plf_core::SampleSetBuilder;
///
/// let mut b = SampleSetBuilder::new();
/// b.push_point(Vec3::ZERO, Vec3::Z);
/// b.push_sample(Vec3::new(0.0, 0.0, 1.0), [1.0, 0.5, 0.25]);
/// b.push_sample(Vec3::new(0.0, 0.0, -1.0), [9.0, 9.0, 9.0]); // below the horizon
/// let set = b.build().unwrap();
/// assert_eq!(set.sample_count(), 1);
/// assert_eq!(set.total_dropped_below_horizon(), 1);
/// ```
#[derive(Debug, Default, Clone)]
pub struct SampleSetBuilder {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    offsets: Vec<usize>,
    directions: Vec<Vec3>,
    values: Vec<[f32; 3]>,
}

impl SampleSetBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self {
            offsets: vec![0],
            ..Self::default()
        }
    }

    /// Start a new point; later samples belong to it. Returns its index.
    pub fn push_point(&mut self, position: Vec3, normal: Vec3) -> usize {
        if self.offsets.is_empty() {
            self.offsets.push(0);
        }
        if !self.positions.is_empty() {
            self.offsets.push(self.directions.len());
        }
        self.positions.push(position);
        self.normals.push(normal);
        self.positions.len() - 1
    }

    /// Add a sample to the current point: the direction toward the eye and the colour seen.
    ///
    /// # Panics
    /// When no point has been pushed yet.
    pub fn push_sample(&mut self, direction: Vec3, value: [f32; 3]) {
        assert!(
            !self.positions.is_empty(),
            "push_point must come before push_sample"
        );
        self.directions.push(direction);
        self.values.push(value);
    }

    /// Validate and build.
    ///
    /// # Errors
    /// As [`PointCloud::new`] and [`SampleSet::new`].
    pub fn build(mut self) -> Result<SampleSet> {
        if self.offsets.is_empty() {
            self.offsets.push(0);
        }
        if !self.positions.is_empty() {
            self.offsets.push(self.directions.len());
        }
        let points = PointCloud::new(self.positions, self.normals)?;
        SampleSet::new(points, self.offsets, self.directions, self.values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_point(dirs: &[Vec3], vals: &[[f32; 3]]) -> Result<SampleSet> {
        let mut b = SampleSetBuilder::new();
        b.push_point(Vec3::ZERO, Vec3::Z);
        for (d, v) in dirs.iter().zip(vals) {
            b.push_sample(*d, *v);
        }
        b.build()
    }

    #[test]
    fn samples_below_the_horizon_are_dropped_and_counted() {
        let set = one_point(
            &[
                Vec3::Z,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, -0.1),
                Vec3::new(0.2, 0.0, 1.0),
            ],
            &[[1.0; 3], [2.0; 3], [3.0; 3], [4.0; 3]],
        )
        .unwrap();
        assert_eq!(set.sample_count(), 2);
        assert_eq!(set.dropped_below_horizon(), &[2]);
        let (d, v) = set.point_samples(0);
        assert_eq!(v, &[[1.0; 3], [4.0; 3]]);
        assert!(
            (d[1].length() - 1.0).abs() < 1e-6,
            "directions are normalised"
        );
    }

    #[test]
    fn grazing_samples_are_kept() {
        let set = one_point(&[Vec3::new(1.0, 0.0, 1e-6)], &[[1.0; 3]]).unwrap();
        assert_eq!(set.sample_count(), 1);
    }

    #[test]
    fn nan_or_infinite_value_is_an_error_naming_point_and_sample() {
        let mut b = SampleSetBuilder::new();
        b.push_point(Vec3::ZERO, Vec3::Z);
        b.push_sample(Vec3::Z, [0.0; 3]);
        b.push_point(Vec3::ONE, Vec3::Z);
        b.push_sample(Vec3::Z, [0.0; 3]);
        b.push_sample(Vec3::Z, [0.0, f32::NAN, 0.0]);
        let err = b.build().unwrap_err();
        assert!(
            matches!(
                err,
                Error::NonFiniteValue {
                    point: 1,
                    sample: 1,
                    ..
                }
            ),
            "{err}"
        );
        let err = one_point(&[Vec3::Z], &[[f32::INFINITY, 0.0, 0.0]]).unwrap_err();
        assert!(matches!(
            err,
            Error::NonFiniteValue {
                point: 0,
                sample: 0,
                ..
            }
        ));
    }

    #[test]
    fn zero_or_nan_direction_is_an_error_naming_point_and_sample() {
        for bad in [Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 1.0)] {
            let err = one_point(&[Vec3::Z, bad], &[[0.0; 3]; 2]).unwrap_err();
            assert!(
                matches!(
                    err,
                    Error::InvalidDirection {
                        point: 0,
                        sample: 1,
                        ..
                    }
                ),
                "{err}"
            );
        }
    }

    #[test]
    fn zero_normal_in_a_sample_set_names_the_point() {
        let mut b = SampleSetBuilder::new();
        b.push_point(Vec3::ZERO, Vec3::Z);
        b.push_point(Vec3::ZERO, Vec3::ZERO);
        assert!(matches!(
            b.build().unwrap_err(),
            Error::InvalidNormal { point: 1, .. }
        ));
    }

    #[test]
    fn huge_values_beyond_the_storable_range_are_refused() {
        assert!(one_point(&[Vec3::Z], &[[1e30; 3]]).is_ok());
        let err = one_point(&[Vec3::Z], &[[1e36, 0.0, 0.0]]).unwrap_err();
        assert!(matches!(err, Error::ValueOutOfRange { point: 0, .. }));
    }

    #[test]
    fn inconsistent_layout_is_refused() {
        let cloud = PointCloud::new(vec![Vec3::ZERO; 2], vec![Vec3::Z; 2]).unwrap();
        let e = SampleSet::new(cloud.clone(), vec![0, 1], vec![Vec3::Z], vec![[0.0; 3]]);
        assert!(matches!(e, Err(Error::Layout(_))));
        let e = SampleSet::new(cloud.clone(), vec![0, 2, 1], vec![Vec3::Z], vec![[0.0; 3]]);
        assert!(matches!(e, Err(Error::Layout(_))));
        let e = SampleSet::new(cloud, vec![0, 0, 1], vec![Vec3::Z], vec![]);
        assert!(matches!(e, Err(Error::Layout(_))));
    }

    #[test]
    fn no_points_and_points_without_samples() {
        let empty = SampleSetBuilder::new().build().unwrap();
        assert_eq!(empty.point_count(), 0);
        let mut b = SampleSetBuilder::new();
        b.push_point(Vec3::ZERO, Vec3::Z);
        b.push_point(Vec3::ONE, Vec3::Z);
        b.push_sample(Vec3::Z, [1.0; 3]);
        let set = b.build().unwrap();
        assert_eq!(set.point_samples(0).0.len(), 0);
        assert_eq!(set.point_samples(1).0.len(), 1);
    }
}
