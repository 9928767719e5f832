//! Interpolation of one point's samples on its tangent plane (CONVENTIONS 2).

use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, HasPosition, Point2, PositionInTriangulation, Triangulation};

use crate::{Error, Result};

/// A colour channel triple in `f64`, as interpolated.
pub type Value3 = [f64; 3];

/// What the interpolant had to work with, after duplicates were merged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum InterpolantShape {
    /// No samples: the interpolant is zero everywhere.
    Empty,
    /// One distinct position: constant.
    Single,
    /// Two or more distinct positions on one line: linear along the segment they span, and the
    /// value at the closest point of that segment elsewhere.
    Collinear,
    /// A proper Delaunay triangulation.
    Triangulated,
}

#[derive(Debug, Clone, Copy)]
struct Site {
    pos: Point2<f64>,
    value: Value3,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

#[derive(Debug)]
enum Inner {
    Empty,
    Constant(Value3),
    Segment {
        origin: [f64; 2],
        axis: [f64; 2],
        /// Parameters along `axis`, sorted ascending, with their values.
        ts: Vec<f64>,
        values: Vec<Value3>,
    },
    Delaunay {
        tri: Box<DelaunayTriangulation<Site>>,
        /// The convex hull as a closed polygon (positions and values).
        hull: Vec<Site>,
        /// +1 when `hull` runs counter-clockwise, -1 when clockwise.
        orient: f64,
    },
}

/// The shared tangent-plane interpolant of one point: Delaunay triangulation (spade) of the
/// projected samples, barycentric inside the convex hull; outside it, the value at the closest
/// point of the hull boundary (linear along that hull edge).
///
/// Duplicate (u, v) positions are merged first and their values averaged. Degenerate inputs have
/// defined results ([`InterpolantShape`]): no samples give zero, one gives a constant, two or
/// more on one line give the closest point of their segment. Coordinates smaller in magnitude
/// than [`spade::MIN_ALLOWED_VALUE`] (about 1e-19) are flushed to zero before they reach spade,
/// which refuses them; that moves a point by less than 1e-19 in the unit disk.
///
/// ```
/// use plf_core::TangentInterpolant;
/// let uv = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// let vals = [[0.0; 3], [1.0; 3], [2.0; 3]];
/// let f = TangentInterpolant::new(&uv, &vals).unwrap();
/// let v = f.eval([0.25, 0.25]);
/// assert!((v[0] - 0.75).abs() < 1e-12);
/// ```
#[derive(Debug)]
pub struct TangentInterpolant {
    inner: Inner,
    sites: usize,
}

fn flush(c: f64) -> f64 {
    // `+ 0.0` turns -0.0 into +0.0 so that the two compare as duplicates.
    if c.abs() < spade::MIN_ALLOWED_VALUE {
        0.0
    } else {
        c + 0.0
    }
}

fn lerp3(a: Value3, b: Value3, t: f64) -> Value3 {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Closest point of segment ab to p, as the parameter in [0, 1] and the squared distance.
fn closest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (t, d[0] * d[0] + d[1] * d[1])
}

impl TangentInterpolant {
    /// Build the interpolant of samples at tangent-plane positions `uv` with colours `values`.
    ///
    /// # Errors
    /// [`Error::Layout`] when the slices differ in length; [`Error::InvalidParameter`] when a
    /// position or value is not finite, or a position lies outside [-1, 1]^2 by more than
    /// rounding (tangent-plane positions of unit directions lie in the unit disk).
    pub fn new(uv: &[[f64; 2]], values: &[Value3]) -> Result<Self> {
        if uv.len() != values.len() {
            return Err(Error::Layout(format!(
                "{} positions but {} values",
                uv.len(),
                values.len()
            )));
        }
        const LIMIT: f64 = 1.0 + 1e-6;
        for (i, (p, v)) in uv.iter().zip(values).enumerate() {
            if !p.iter().all(|c| c.is_finite() && c.abs() <= LIMIT) {
                return Err(Error::InvalidParameter {
                    name: "uv",
                    reason: format!("sample {i}: position {p:?} is not finite or not in [-1, 1]^2"),
                });
            }
            if !v.iter().all(|c| c.is_finite()) {
                return Err(Error::InvalidParameter {
                    name: "values",
                    reason: format!("sample {i}: value {v:?} is not finite"),
                });
            }
        }
        let sites = merge_duplicates(uv, values);
        let count = sites.len();
        let inner = match sites.len() {
            0 => Inner::Empty,
            1 => Inner::Constant(sites[0].value),
            _ => {
                let mut tri = DelaunayTriangulation::<Site>::new();
                for s in &sites {
                    // Positions were validated and flushed, so spade cannot refuse them.
                    tri.insert(*s).map_err(|e| Error::Numerical {
                        point: usize::MAX,
                        reason: format!("triangulation refused a site: {e:?}"),
                    })?;
                }
                if tri.num_inner_faces() == 0 {
                    segment_of(&sites)
                } else {
                    let hull = tri
                        .convex_hull()
                        .map(|e| *e.from().data())
                        .collect::<Vec<_>>();
                    let orient = hull_orientation(&hull);
                    Inner::Delaunay {
                        tri: Box::new(tri),
                        hull,
                        orient,
                    }
                }
            }
        };
        Ok(Self {
            inner,
            sites: count,
        })
    }

    /// Number of distinct positions after duplicates were merged.
    pub fn site_count(&self) -> usize {
        self.sites
    }

    /// What kind of input the interpolant had (degenerate cases included).
    pub fn shape(&self) -> InterpolantShape {
        match self.inner {
            Inner::Empty => InterpolantShape::Empty,
            Inner::Constant(_) => InterpolantShape::Single,
            Inner::Segment { .. } => InterpolantShape::Collinear,
            Inner::Delaunay { .. } => InterpolantShape::Triangulated,
        }
    }

    /// The interpolated colour at tangent-plane position `uv`.
    ///
    /// Defined for every finite `uv` (positions outside the hull take the closest hull point);
    /// a non-finite `uv` gives the value at the origin's closest point, never a panic.
    pub fn eval(&self, uv: [f64; 2]) -> Value3 {
        let p = if uv[0].is_finite() && uv[1].is_finite() {
            [flush(uv[0].clamp(-2.0, 2.0)), flush(uv[1].clamp(-2.0, 2.0))]
        } else {
            [0.0, 0.0]
        };
        match &self.inner {
            Inner::Empty => [0.0; 3],
            Inner::Constant(v) => *v,
            Inner::Segment {
                origin,
                axis,
                ts,
                values,
            } => {
                let t = (p[0] - origin[0]) * axis[0] + (p[1] - origin[1]) * axis[1];
                eval_segment(ts, values, t)
            }
            Inner::Delaunay { tri, hull, orient } => eval_delaunay(tri, hull, *orient, p),
        }
    }
}

/// Resampling targets bucketed on a uniform grid over [-1, 1]^2, built once per encode and
/// shared by every point, for [`TangentInterpolant::eval_indexed`].
#[derive(Debug, Clone)]
pub struct TargetIndex {
    side: usize,
    /// Targets as `eval` sees them (clamped to [-2, 2], tiny coordinates flushed).
    points: Vec<[f64; 2]>,
    /// Bucket b holds `ids[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    ids: Vec<u32>,
}

impl TargetIndex {
    /// The index of `targets` (finite; others are taken as the origin, as `eval` does).
    pub fn new(targets: &[[f64; 2]]) -> Self {
        let points: Vec<[f64; 2]> = targets
            .iter()
            .map(|t| {
                if t[0].is_finite() && t[1].is_finite() {
                    [flush(t[0].clamp(-2.0, 2.0)), flush(t[1].clamp(-2.0, 2.0))]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        let side = ((targets.len() as f64 / 2.0).sqrt().ceil() as usize).clamp(1, 256);
        let mut counts = vec![0u32; side * side + 1];
        let bucket = |p: &[f64; 2]| {
            let (x, y) = (Self::cell(p[0], side), Self::cell(p[1], side));
            y * side + x
        };
        for p in &points {
            counts[bucket(p) + 1] += 1;
        }
        for b in 1..counts.len() {
            counts[b] += counts[b - 1];
        }
        let starts = counts.clone();
        let mut ids = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            let b = bucket(p);
            ids[counts[b] as usize] = i as u32;
            counts[b] += 1;
        }
        Self {
            side,
            points,
            starts,
            ids,
        }
    }

    /// Number of targets.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no targets.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The bucket column (or row) of coordinate `x` (clamped to the grid).
    #[inline]
    fn cell(x: f64, side: usize) -> usize {
        (((x + 1.0) * 0.5 * side as f64).floor().max(0.0) as usize).min(side - 1)
    }
}

impl TangentInterpolant {
    /// The interpolated colours at every target of `index`, into `out` (cleared first, in
    /// target order). Equal to [`TangentInterpolant::eval`] at each target up to rounding
    /// (tested), and faster: instead of locating every target in the triangulation, it walks
    /// the triangles and fills the targets each covers (found through the index's buckets);
    /// the targets left are outside the hull and take the closest hull point directly.
    pub fn eval_indexed(&self, index: &TargetIndex, out: &mut Vec<Value3>) {
        out.clear();
        let Inner::Delaunay { tri, hull, orient } = &self.inner else {
            out.extend(index.points.iter().map(|&t| self.eval(t)));
            return;
        };
        const UNSET: f64 = f64::NAN;
        out.resize(index.len(), [UNSET; 3]);
        // A target on a shared edge may be filled by both faces (the same value to rounding);
        // the tolerance keeps targets on edges from falling between them.
        const TOL: f64 = 1e-12;
        let side = index.side;
        for face in tri.inner_faces() {
            let [a, b, c] = face.vertices().map(|v| *v.data());
            let lo = [
                a.pos.x.min(b.pos.x).min(c.pos.x),
                a.pos.y.min(b.pos.y).min(c.pos.y),
            ];
            let hi = [
                a.pos.x.max(b.pos.x).max(c.pos.x),
                a.pos.y.max(b.pos.y).max(c.pos.y),
            ];
            let v0 = [b.pos.x - a.pos.x, b.pos.y - a.pos.y];
            let v1 = [c.pos.x - a.pos.x, c.pos.y - a.pos.y];
            let det = v0[0] * v1[1] - v1[0] * v0[1];
            if det == 0.0 {
                continue;
            }
            let (x0, x1) = (
                TargetIndex::cell(lo[0] - TOL, side),
                TargetIndex::cell(hi[0] + TOL, side),
            );
            let (y0, y1) = (
                TargetIndex::cell(lo[1] - TOL, side),
                TargetIndex::cell(hi[1] + TOL, side),
            );
            for y in y0..=y1 {
                let row = y * side;
                let ids = &index.ids
                    [index.starts[row + x0] as usize..index.starts[row + x1 + 1] as usize];
                for &id in ids {
                    let p = index.points[id as usize];
                    if p[0] < lo[0] - TOL || p[0] > hi[0] + TOL {
                        continue;
                    }
                    let v2 = [p[0] - a.pos.x, p[1] - a.pos.y];
                    let wb = (v2[0] * v1[1] - v1[0] * v2[1]) / det;
                    let wc = (v0[0] * v2[1] - v2[0] * v0[1]) / det;
                    if wb >= -TOL && wc >= -TOL && wb + wc <= 1.0 + TOL {
                        out[id as usize] = barycentric(p, &a, &b, &c);
                    }
                }
            }
        }
        // In no face (even with the tolerance): outside the hull, where `eval` takes the
        // closest hull point too, without locating first.
        for (slot, &t) in out.iter_mut().zip(&index.points) {
            if slot[0].is_nan() {
                *slot = closest_on_hull(hull, *orient, t);
            }
        }
    }
}

fn merge_duplicates(uv: &[[f64; 2]], values: &[Value3]) -> Vec<Site> {
    let mut order: Vec<(u64, u64, usize)> = uv
        .iter()
        .enumerate()
        .map(|(i, p)| (flush(p[0]).to_bits(), flush(p[1]).to_bits(), i))
        .collect();
    order.sort_unstable();
    let mut sites: Vec<Site> = Vec::with_capacity(uv.len());
    let mut i = 0;
    while i < order.len() {
        let (ub, vb, _) = order[i];
        let mut j = i;
        let mut sum = [0.0f64; 3];
        while j < order.len() && order[j].0 == ub && order[j].1 == vb {
            let v = values[order[j].2];
            for c in 0..3 {
                sum[c] += v[c];
            }
            j += 1;
        }
        let n = (j - i) as f64;
        sites.push(Site {
            pos: Point2::new(f64::from_bits(ub), f64::from_bits(vb)),
            value: sum.map(|s| s / n),
        });
        i = j;
    }
    sites
}

fn segment_of(sites: &[Site]) -> Inner {
    // All sites on one line: parametrise along the direction from the first site to the one
    // farthest from it.
    let o = [sites[0].pos.x, sites[0].pos.y];
    let far = sites
        .iter()
        .map(|s| {
            let d = [s.pos.x - o[0], s.pos.y - o[1]];
            (d[0] * d[0] + d[1] * d[1], d)
        })
        .fold(
            (0.0, [1.0, 0.0]),
            |best, x| if x.0 > best.0 { x } else { best },
        );
    let len = far.0.sqrt();
    let axis = [far.1[0] / len, far.1[1] / len];
    let mut pairs: Vec<(f64, Value3)> = sites
        .iter()
        .map(|s| {
            (
                (s.pos.x - o[0]) * axis[0] + (s.pos.y - o[1]) * axis[1],
                s.value,
            )
        })
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (ts, values) = pairs.into_iter().unzip();
    Inner::Segment {
        origin: o,
        axis,
        ts,
        values,
    }
}

fn eval_segment(ts: &[f64], values: &[Value3], t: f64) -> Value3 {
    let last = ts.len() - 1;
    if t <= ts[0] {
        return values[0];
    }
    if t >= ts[last] {
        return values[last];
    }
    // First index with ts[k] > t; 1 <= k <= last.
    let k = ts.partition_point(|&x| x <= t);
    let w = (t - ts[k - 1]) / (ts[k] - ts[k - 1]);
    lerp3(values[k - 1], values[k], w)
}

fn vertex_site(tri: &DelaunayTriangulation<Site>, h: FixedVertexHandle) -> Site {
    *tri.vertex(h).data()
}

fn eval_delaunay(
    tri: &DelaunayTriangulation<Site>,
    hull: &[Site],
    orient: f64,
    p: [f64; 2],
) -> Value3 {
    match tri.locate(Point2::new(p[0], p[1])) {
        PositionInTriangulation::OnVertex(h) => vertex_site(tri, h).value,
        PositionInTriangulation::OnEdge(e) => {
            let [a, b] = tri.directed_edge(e).vertices().map(|v| *v.data());
            let (t, _) = closest_on_segment(p, [a.pos.x, a.pos.y], [b.pos.x, b.pos.y]);
            lerp3(a.value, b.value, t)
        }
        PositionInTriangulation::OnFace(f) => {
            let [a, b, c] = tri.face(f).vertices().map(|v| *v.data());
            barycentric(p, &a, &b, &c)
        }
        PositionInTriangulation::OutsideOfConvexHull(_)
        | PositionInTriangulation::NoTriangulation => closest_on_hull(hull, orient, p),
    }
}

fn barycentric(p: [f64; 2], a: &Site, b: &Site, c: &Site) -> Value3 {
    let (ax, ay) = (a.pos.x, a.pos.y);
    let v0 = [b.pos.x - ax, b.pos.y - ay];
    let v1 = [c.pos.x - ax, c.pos.y - ay];
    let v2 = [p[0] - ax, p[1] - ay];
    let det = v0[0] * v1[1] - v1[0] * v0[1];
    if det == 0.0 {
        // A face spade accepted is never flat; guard anyway by the nearest vertex.
        return a.value;
    }
    let wb = ((v2[0] * v1[1] - v1[0] * v2[1]) / det).clamp(0.0, 1.0);
    let wc = ((v0[0] * v2[1] - v2[0] * v0[1]) / det).clamp(0.0, 1.0 - wb);
    let wa = 1.0 - wb - wc;
    [0, 1, 2].map(|k| wa * a.value[k] + wb * b.value[k] + wc * c.value[k])
}

/// The value at the closest point of the hull boundary to `p` (outside the hull, or on it).
///
/// For a convex polygon and a point outside it, the closest boundary point lies on an edge
/// whose outer side holds the point, so only those edges are measured (found by the sign of one
/// cross product each, with a tolerance of rounding so that no candidate is lost); all edges
/// when none qualifies (a point inside, by rounding).
fn closest_on_hull(hull: &[Site], orient: f64, p: [f64; 2]) -> Value3 {
    let mut best = (f64::INFINITY, hull[0].value);
    measure_hull(hull, orient, p, false, &mut best);
    if best.0 == f64::INFINITY {
        measure_hull(hull, orient, p, true, &mut best);
    }
    best.1
}

/// The closest of the hull edges to `p` (those whose inner side does not strictly hold `p`,
/// or `all`) into `best` (squared distance, value).
fn measure_hull(hull: &[Site], orient: f64, p: [f64; 2], all: bool, best: &mut (f64, Value3)) {
    for (i, a) in hull.iter().enumerate() {
        let b = &hull[(i + 1) % hull.len()];
        let ab = [b.pos.x - a.pos.x, b.pos.y - a.pos.y];
        let ap = [p[0] - a.pos.x, p[1] - a.pos.y];
        let cross = orient * (ab[0] * ap[1] - ab[1] * ap[0]);
        let scale = (ab[0].abs() + ab[1].abs()) * (ap[0].abs() + ap[1].abs());
        if !all && cross > 1e-12 * scale {
            continue; // strictly on the inner side of this edge
        }
        let (t, d2) = closest_on_segment(p, [a.pos.x, a.pos.y], [b.pos.x, b.pos.y]);
        if d2 < best.0 {
            *best = (d2, lerp3(a.value, b.value, t));
        }
    }
}

/// +1 when the hull polygon runs counter-clockwise, -1 when clockwise (shoelace sign).
fn hull_orientation(hull: &[Site]) -> f64 {
    let mut area = 0.0;
    for (i, a) in hull.iter().enumerate() {
        let b = &hull[(i + 1) % hull.len()];
        area += a.pos.x * b.pos.y - b.pos.x * a.pos.y;
    }
    if area < 0.0 { -1.0 } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn affine(p: [f64; 2]) -> Value3 {
        [
            0.3 + 2.0 * p[0] - p[1],
            -1.0 + 0.5 * p[1],
            4.0 * p[0] + 3.0 * p[1] + 7.0,
        ]
    }

    fn close(a: Value3, b: Value3, tol: f64) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
    }

    /// Per inner face of a triangulated interpolant: its longest edge, its area and the largest
    /// range of a channel over its corners (nothing for other shapes).
    fn face_measures(f: &TangentInterpolant) -> Vec<(f64, f64, f64)> {
        let Inner::Delaunay { tri, .. } = &f.inner else {
            return Vec::new();
        };
        tri.inner_faces()
            .map(|face| {
                let [a, b, c] = face.vertices().map(|v| *v.data());
                let e = |p: Site, q: Site| (p.pos.x - q.pos.x).hypot(p.pos.y - q.pos.y);
                let longest = e(a, b).max(e(b, c)).max(e(c, a));
                let area = 0.5
                    * ((b.pos.x - a.pos.x) * (c.pos.y - a.pos.y)
                        - (c.pos.x - a.pos.x) * (b.pos.y - a.pos.y))
                        .abs();
                let range = (0..3)
                    .map(|k| {
                        let vs = [a.value[k], b.value[k], c.value[k]];
                        vs.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v))
                            - vs.iter().fold(f64::INFINITY, |m, v| m.min(*v))
                    })
                    .fold(0.0, f64::max);
                (longest, area, range)
            })
            .collect()
    }

    /// The worst conditioning of the triangulation's faces, (longest edge)^2 / (2 area): about
    /// 1.15 for an equilateral triangle, unbounded for a sliver. Barycentric coordinates, and so
    /// the interpolated value, carry a rounding error of about eps times this.
    fn worst_condition(f: &TangentInterpolant) -> f64 {
        face_measures(f)
            .into_iter()
            .map(|(l, area, _)| {
                if area > 0.0 {
                    l * l / (2.0 * area)
                } else {
                    f64::INFINITY
                }
            })
            .fold(1.0, f64::max)
    }

    /// An upper bound on the slope of the interpolant (per channel, per unit of (u, v)): over
    /// every face, 1.5 (value range) (longest edge) / area, which bounds the gradient of the
    /// barycentric interpolant on it (each barycentric coordinate has a gradient of (opposite
    /// edge) / (2 area)); outside the hull the closest-point rule is no steeper than the hull's
    /// faces. A sliver with different values at its corners is steep, and continuity tests
    /// must allow for it.
    fn slope_bound(f: &TangentInterpolant) -> f64 {
        face_measures(f)
            .into_iter()
            .map(|(l, area, range)| {
                if area > 0.0 {
                    1.5 * range * l / area
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max)
    }

    /// Tolerance of an affine reproduction test: 640 eps (values up to about 14 in size, a few
    /// operations) times the worst face's conditioning.
    fn affine_tolerance(f: &TangentInterpolant) -> f64 {
        640.0 * f64::EPSILON * worst_condition(f)
    }

    /// The case that failed once on a fresh clone with an absolute tolerance (proptest seed
    /// cc 38ee485e...): a nearly collinear, thin triangle, where the barycentric coordinates
    /// lose digits in proportion to its conditioning. The error is rounding, within the
    /// conditioning-scaled tolerance.
    #[test]
    fn affine_reproduction_on_a_thin_triangle_is_exact_to_its_conditioning() {
        let pts = [
            [0.02536, -0.15357],
            [-0.27388, -0.68282],
            [0.51899, 0.71931],
        ];
        let wts = [0.0, 0.23978, 0.20879];
        let vals: Vec<Value3> = pts.iter().map(|&p| affine(p)).collect();
        let f = TangentInterpolant::new(&pts, &vals).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Triangulated);
        let cond = worst_condition(&f);
        assert!(cond > 10.0, "the triangle is thin: condition {cond}");
        let s: f64 = wts.iter().sum();
        let q = [0usize, 1, 2].iter().fold([0.0, 0.0], |acc, &k| {
            [
                acc[0] + wts[k] / s * pts[k][0],
                acc[1] + wts[k] / s * pts[k][1],
            ]
        });
        let tol = affine_tolerance(&f);
        assert!(
            close(f.eval(q), affine(q), tol),
            "{:?} vs {:?} (tol {tol:e})",
            f.eval(q),
            affine(q)
        );
        for p in &pts {
            assert!(close(f.eval(*p), affine(*p), tol));
        }
    }

    fn disk_point() -> impl Strategy<Value = [f64; 2]> {
        (0.0f64..=1.0, 0.0f64..std::f64::consts::TAU).prop_map(|(r, a)| {
            let r = r.sqrt();
            [r * a.cos(), r * a.sin()]
        })
    }

    fn grid(rows: usize, cols: usize) -> Vec<[f64; 2]> {
        let c = |k: usize, n: usize| -1.0 + (2 * k + 1) as f64 / n as f64;
        (0..rows)
            .flat_map(|i| (0..cols).map(move |j| [c(j, cols), c(i, rows)]))
            .collect()
    }

    #[test]
    fn triangle_walk_equals_eval_for_degenerate_inputs() {
        let g = grid(7, 5);
        for pts in [
            vec![],
            vec![[0.1, 0.2]],
            vec![[-0.5, -0.5], [0.5, 0.5], [0.0, 0.0]],
            // Sites exactly on cell centres and on a grid line.
            vec![
                [-1.0 + 1.0 / 5.0, -1.0 + 1.0 / 7.0],
                [0.2, -1.0 + 3.0 / 7.0],
                [0.6, 0.9],
            ],
        ] {
            let vals: Vec<Value3> = pts.iter().map(|&p| affine(p)).collect();
            let f = TangentInterpolant::new(&pts, &vals).unwrap();
            let mut out = Vec::new();
            f.eval_indexed(&TargetIndex::new(&g), &mut out);
            for (k, t) in g.iter().enumerate() {
                assert!(
                    close(out[k], f.eval(*t), 256.0 * f64::EPSILON),
                    "{pts:?} at {t:?}"
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn triangle_walk_equals_eval_at_every_target(
            pts in prop::collection::vec(disk_point(), 3..80),
            vals in prop::collection::vec(prop::array::uniform3(-1.0f64..1.0), 80),
            rows in 1usize..24,
            cols in 1usize..24,
            scattered in prop::collection::vec(disk_point(), 0..200),
        ) {
            let vals = &vals[..pts.len()];
            let f = TangentInterpolant::new(&pts, vals).unwrap();
            // A grid (as the SVD backend's) and then scattered targets (as the sphere's),
            // with the sites themselves among them.
            let mut g = grid(rows, cols);
            g.extend(&scattered);
            g.extend(&pts);
            let mut out = Vec::new();
            f.eval_indexed(&TargetIndex::new(&g), &mut out);
            prop_assert_eq!(out.len(), g.len());
            // Both paths compute barycentric coordinates, possibly in neighbouring faces: they
            // agree to rounding scaled by the faces' conditioning.
            let tol = 256.0 * f64::EPSILON * worst_condition(&f);
            for (k, t) in g.iter().enumerate() {
                let want = f.eval(*t);
                prop_assert!(close(out[k], want, tol), "cell {} at {:?}: {:?} vs {:?} (tol {:e})", k, t, out[k], want, tol);
            }
        }

        #[test]
        fn exact_for_affine_functions_inside_the_hull(
            pts in prop::collection::vec(disk_point(), 3..60),
            wts in prop::collection::vec(0.0f64..1.0, 3),
        ) {
            let vals: Vec<Value3> = pts.iter().map(|&p| affine(p)).collect();
            let f = TangentInterpolant::new(&pts, &vals).unwrap();
            prop_assume!(f.shape() == InterpolantShape::Triangulated);
            // A convex combination of three sites lies inside the hull.
            let s: f64 = wts.iter().sum::<f64>().max(1e-9);
            let q = [0usize, 1, 2].iter().fold([0.0, 0.0], |acc, &k| {
                [acc[0] + wts[k] / s * pts[k][0], acc[1] + wts[k] / s * pts[k][1]]
            });
            let tol = affine_tolerance(&f);
            prop_assert!(close(f.eval(q), affine(q), tol), "{:?} vs {:?} (tol {:e})", f.eval(q), affine(q), tol);
            for p in &pts {
                prop_assert!(close(f.eval(*p), affine(*p), tol));
            }
        }

        #[test]
        fn continuous_across_the_hull_boundary(
            pts in prop::collection::vec(disk_point(), 3..40),
            seed in 0usize..1000,
            t in 0.0f64..1.0,
        ) {
            let vals: Vec<Value3> = pts.iter().map(|p| [p[0].sin(), p[1] * p[1], p[0] * p[1]]).collect();
            let f = TangentInterpolant::new(&pts, &vals).unwrap();
            prop_assume!(f.shape() == InterpolantShape::Triangulated);
            let Inner::Delaunay { hull, .. } = &f.inner else { unreachable!() };
            let a = hull[seed % hull.len()];
            let b = hull[(seed + 1) % hull.len()];
            let on = [a.pos.x + t * (b.pos.x - a.pos.x), a.pos.y + t * (b.pos.y - a.pos.y)];
            // Outward normal of a counter-clockwise hull edge is (dy, -dx); spade's hull order
            // may be either, so step both ways and keep the one outside.
            let (dx, dy) = (b.pos.x - a.pos.x, b.pos.y - a.pos.y);
            let len = (dx * dx + dy * dy).sqrt();
            let h = 1e-9;
            let v_on = f.eval(on);
            // A step of h moves the value by at most h times the steepest face's slope (a
            // sliver is steep), plus rounding scaled by the worst conditioning.
            let tol = 1e-6 + 2.0 * h * slope_bound(&f) + affine_tolerance(&f);
            for s in [1.0, -1.0] {
                let q = [on[0] + s * h * dy / len, on[1] - s * h * dx / len];
                prop_assert!(close(f.eval(q), v_on, tol), "{:?} vs {:?} (tol {:e})", f.eval(q), v_on, tol);
            }
        }
    }

    #[test]
    fn no_samples_give_zero() {
        let f = TangentInterpolant::new(&[], &[]).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Empty);
        assert_eq!(f.eval([0.3, 0.1]), [0.0; 3]);
    }

    #[test]
    fn one_sample_gives_a_constant() {
        let f = TangentInterpolant::new(&[[0.2, -0.1]], &[[1.0, 2.0, 3.0]]).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Single);
        assert_eq!(f.eval([-0.9, 0.9]), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn two_samples_are_linear_along_their_segment_and_clamped_beyond() {
        let f = TangentInterpolant::new(&[[-0.5, 0.0], [0.5, 0.0]], &[[0.0; 3], [1.0; 3]]).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Collinear);
        assert!(close(f.eval([0.0, 0.7]), [0.5; 3], 1e-15));
        assert!(close(f.eval([0.25, -0.3]), [0.75; 3], 1e-15));
        assert_eq!(f.eval([-1.0, 0.0]), [0.0; 3]);
        assert_eq!(f.eval([0.9, 0.9]), [1.0; 3]);
    }

    #[test]
    fn collinear_samples_give_the_closest_point_of_their_segment() {
        let uv: Vec<[f64; 2]> = (0..7)
            .map(|i| {
                let t = -0.6 + 0.2 * i as f64;
                [t, 0.5 * t]
            })
            .collect();
        let vals: Vec<Value3> = uv.iter().map(|p| [p[0], p[0] * p[0], 1.0]).collect();
        let f = TangentInterpolant::new(&uv, &vals).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Collinear);
        // On the line between sites 2 (t=-0.2) and 3 (t=0): linear.
        let q = [-0.1, -0.05];
        assert!(
            close(f.eval(q), [-0.1, 0.02, 1.0], 1e-12),
            "{:?}",
            f.eval(q)
        );
        // Off the line, perpendicular offset: same value as its foot.
        let n = [-0.5 / 1.25f64.sqrt(), 1.0 / 1.25f64.sqrt()];
        let off = [q[0] + 0.3 * n[0], q[1] + 0.3 * n[1]];
        assert!(close(f.eval(off), f.eval(q), 1e-12));
        // Beyond the ends: the end values.
        assert_eq!(f.eval([1.0, 0.5]), vals[6]);
    }

    #[test]
    fn duplicates_are_averaged() {
        let uv = [
            [0.1, 0.1],
            [0.1, 0.1],
            [0.1, 0.1],
            [-0.0, 0.5],
            [0.0, 0.5],
            [0.6, -0.2],
        ];
        let vals = [[1.0; 3], [2.0; 3], [6.0; 3], [0.0; 3], [2.0; 3], [5.0; 3]];
        let f = TangentInterpolant::new(&uv, &vals).unwrap();
        assert_eq!(f.site_count(), 3, "exact duplicates (and -0 / +0) merge");
        assert!(close(f.eval([0.1, 0.1]), [3.0; 3], 1e-15));
        assert!(close(f.eval([0.0, 0.5]), [1.0; 3], 1e-15));
    }

    #[test]
    fn grazing_samples_near_the_unit_circle() {
        // Directions with z ~ 1e-6 project to within 1e-12 of the unit circle.
        let uv: Vec<[f64; 2]> = (0..16)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 16.0;
                let r = (1.0 - 1e-12f64).sqrt();
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let vals: Vec<Value3> = uv.iter().map(|&p| affine(p)).collect();
        let f = TangentInterpolant::new(&uv, &vals).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Triangulated);
        assert!(close(f.eval([0.1, 0.2]), affine([0.1, 0.2]), 1e-12));
    }

    #[test]
    fn tiny_coordinates_are_flushed_not_refused() {
        let uv = [[1e-25, 0.0], [0.5, 1e-30], [0.0, 0.5]];
        let f = TangentInterpolant::new(&uv, &[[1.0; 3], [2.0; 3], [3.0; 3]]).unwrap();
        assert_eq!(f.shape(), InterpolantShape::Triangulated);
        assert!(close(f.eval([1e-200, -1e-200]), [1.0; 3], 1e-15));
    }

    #[test]
    fn non_finite_input_is_an_error_not_a_panic() {
        assert!(TangentInterpolant::new(&[[f64::NAN, 0.0]], &[[0.0; 3]]).is_err());
        assert!(TangentInterpolant::new(&[[0.0, 0.0]], &[[f64::INFINITY, 0.0, 0.0]]).is_err());
        assert!(TangentInterpolant::new(&[[3.0, 0.0]], &[[0.0; 3]]).is_err());
        let f =
            TangentInterpolant::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], &[[1.0; 3]; 3]).unwrap();
        assert_eq!(f.eval([f64::NAN, 0.0]), [1.0; 3]);
    }

    #[test]
    fn outside_the_hull_takes_the_closest_hull_edge() {
        let uv = [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]];
        let vals = [[0.0; 3], [1.0; 3], [2.0; 3]];
        let f = TangentInterpolant::new(&uv, &vals).unwrap();
        // Below the edge (0,0)-(0.5,0): foot at (0.25, 0), value 0.5.
        assert!(close(f.eval([0.25, -0.8]), [0.5; 3], 1e-12));
        // Beyond the hypotenuse: foot at its midpoint (0.25, 0.25), value 1.5.
        assert!(close(f.eval([0.75, 0.75]), [1.5; 3], 1e-12));
        // Past a corner: the corner's value.
        assert!(close(f.eval([-0.5, -0.5]), [0.0; 3], 1e-12));
    }
}
