//! The point cloud: positions and unit normals, struct of arrays.

use glam::Vec3;

use crate::frame::{LocalFrame, unit_normal};
use crate::{Error, Result};

/// Positions and unit normals of a field's points, struct of arrays.
///
/// Built with [`PointCloud::new`], which validates every point; afterwards every normal is unit
/// length and every position finite, so the frame of a point ([`PointCloud::frame`]) never fails.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
}

impl PointCloud {
    /// A validated cloud. Normals are normalised.
    ///
    /// # Errors
    /// [`Error::Layout`] when the two arrays differ in length; [`Error::InvalidPosition`] or
    /// [`Error::InvalidNormal`] naming the first bad point.
    pub fn new(positions: Vec<Vec3>, mut normals: Vec<Vec3>) -> Result<Self> {
        if positions.len() != normals.len() {
            return Err(Error::Layout(format!(
                "{} positions but {} normals",
                positions.len(),
                normals.len()
            )));
        }
        for (point, p) in positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(Error::InvalidPosition {
                    point,
                    position: p.to_array(),
                });
            }
        }
        for (point, n) in normals.iter_mut().enumerate() {
            *n = unit_normal(point, *n)?;
        }
        Ok(Self { positions, normals })
    }

    /// A cloud of points taken from validated clouds (a range of one), not checked again.
    pub(crate) fn from_validated(positions: Vec<Vec3>, normals: Vec<Vec3>) -> Self {
        debug_assert_eq!(positions.len(), normals.len());
        Self { positions, normals }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Positions, world units.
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    /// Unit normals.
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }

    /// Append the points of `other` (already validated) after this cloud's: for assembling a
    /// cloud from chunks of consecutive points.
    pub fn append(&mut self, other: &PointCloud) {
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
    }

    /// The cloud whose point i is this cloud's point `order[i]` (a permutation, as
    /// [`crate::PointOrder::permutation`] gives, or any selection of points).
    ///
    /// # Panics
    /// When an index of `order` is not below `self.len()`.
    pub fn reordered(&self, order: &[usize]) -> PointCloud {
        Self {
            positions: order.iter().map(|&i| self.positions[i]).collect(),
            normals: order.iter().map(|&i| self.normals[i]).collect(),
        }
    }

    /// The typical spacing between the points ([`point_spacing`]).
    pub fn spacing(&self) -> f32 {
        point_spacing(&self.positions)
    }

    /// The local frame of point `i`.
    ///
    /// # Panics
    /// When `i >= self.len()`.
    #[inline]
    pub fn frame(&self, i: usize) -> LocalFrame {
        LocalFrame::from_unit_normal(self.normals[i])
    }
}

/// The typical spacing between points: the diagonal of their bounding box over the square root
/// of their number (about the distance to a neighbour on a surface), at least 1e-6 so that it
/// can size discs and tolerances: the capture's depth tests are measured in it, and the point
/// renderer's splat radii (each from its own point's neighbours) are kept within a range of it.
pub fn point_spacing(positions: &[Vec3]) -> f32 {
    let (lo, hi) = positions.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let diagonal = if positions.is_empty() {
        0.0
    } else {
        (hi - lo).length()
    };
    (diagonal / (positions.len().max(1) as f32).sqrt()).max(1e-6)
}
