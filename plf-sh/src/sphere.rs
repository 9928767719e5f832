//! Near-uniform sphere directions by recursive subdivision of an icosahedron (the dual of the
//! paper's dodecahedron), with exact per-direction cell areas.

use std::collections::HashMap;

use plf_core::{Error, Result};

/// Which point set of a subdivided icosahedron is used as directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SphereLayout {
    /// The vertices: 10 * 4^level + 2 directions (12, 42, 162, 642, 2562, 10242, ...). Cells are
    /// the spherical Voronoi cells (polygons of the incident faces' circumcentres).
    Vertices,
    /// The face centres, the vertices of the dual (dodecahedral) subdivision: 20 * 4^level
    /// directions (20, 80, 320, 1280, 5120, ...). Cells are the faces themselves.
    FaceCentres,
}

/// Deepest subdivision level offered (163,842 vertices, 327,680 faces).
pub const MAX_LEVEL: u32 = 7;

/// A set of unit directions on the whole sphere with a cell area (steradians) for each; the areas
/// sum to 4 pi.
///
/// The base icosahedron is oriented with vertices (+-1, +-phi, 0) on the equator z = 0, so in a
/// point's local frame some directions lie exactly on the horizon, and the set is symmetric under
/// z -> -z bit for bit (the mirror rule of CONVENTIONS 4 pairs each lower direction with an upper one).
#[derive(Debug, Clone, PartialEq)]
pub struct SphereSampling {
    layout: SphereLayout,
    level: u32,
    directions: Vec<[f64; 3]>,
    areas: Vec<f64>,
}

struct Mesh {
    verts: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / r, v[1] / r, v[2] / r]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Area of the spherical triangle abc (unit vectors), by Van Oosterom and Strackee's formula.
pub fn spherical_triangle_area(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let num = dot(a, cross(b, c)).abs();
    let den = 1.0 + dot(a, b) + dot(b, c) + dot(c, a);
    2.0 * num.atan2(den)
}

fn icosahedron() -> Mesh {
    let p = (1.0 + 5.0f64.sqrt()) / 2.0;
    let raw = [
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ];
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    Mesh {
        verts: raw.iter().map(|v| normalize(*v)).collect(),
        faces,
    }
}

fn subdivide(mesh: &Mesh) -> Mesh {
    let mut verts = mesh.verts.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut midpoint = |a: u32, b: u32, verts: &mut Vec<[f64; 3]>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let (va, vb) = (verts[a as usize], verts[b as usize]);
            verts.push(normalize([va[0] + vb[0], va[1] + vb[1], va[2] + vb[2]]));
            (verts.len() - 1) as u32
        })
    };
    let mut faces = Vec::with_capacity(mesh.faces.len() * 4);
    for &[a, b, c] in &mesh.faces {
        let ab = midpoint(a, b, &mut verts);
        let bc = midpoint(b, c, &mut verts);
        let ca = midpoint(c, a, &mut verts);
        faces.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    Mesh { verts, faces }
}

fn circumcentre(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let n = normalize(cross(sub(b, a), sub(c, a)));
    let centroid = [a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]];
    if dot(n, centroid) < 0.0 {
        [-n[0], -n[1], -n[2]]
    } else {
        n
    }
}

fn voronoi_areas(mesh: &Mesh) -> Vec<f64> {
    let mut incident: Vec<Vec<u32>> = vec![Vec::with_capacity(6); mesh.verts.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        for &v in face {
            incident[v as usize].push(f as u32);
        }
    }
    let centres: Vec<[f64; 3]> = mesh
        .faces
        .iter()
        .map(|&[a, b, c]| {
            circumcentre(
                mesh.verts[a as usize],
                mesh.verts[b as usize],
                mesh.verts[c as usize],
            )
        })
        .collect();
    incident
        .iter()
        .enumerate()
        .map(|(v, faces)| {
            let p = mesh.verts[v];
            // Order the circumcentres by angle around p in its tangent plane.
            let e1 = normalize(if p[0].abs() < 0.9 {
                cross(p, [1.0, 0.0, 0.0])
            } else {
                cross(p, [0.0, 1.0, 0.0])
            });
            let e2 = cross(p, e1);
            let mut ring: Vec<(f64, [f64; 3])> = faces
                .iter()
                .map(|&f| {
                    let q = centres[f as usize];
                    (dot(q, e2).atan2(dot(q, e1)), q)
                })
                .collect();
            ring.sort_by(|a, b| a.0.total_cmp(&b.0));
            (0..ring.len())
                .map(|i| spherical_triangle_area(p, ring[i].1, ring[(i + 1) % ring.len()].1))
                .sum()
        })
        .collect()
}

impl SphereSampling {
    /// The directions of one layout at one subdivision level.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `level` when it exceeds [`MAX_LEVEL`].
    pub fn new(layout: SphereLayout, level: u32) -> Result<Self> {
        if level > MAX_LEVEL {
            return Err(Error::InvalidParameter {
                name: "level",
                reason: format!("sphere subdivision level {level} exceeds {MAX_LEVEL}"),
            });
        }
        let mut mesh = icosahedron();
        for _ in 0..level {
            mesh = subdivide(&mesh);
        }
        let (directions, areas) = match layout {
            SphereLayout::Vertices => {
                let areas = voronoi_areas(&mesh);
                (mesh.verts, areas)
            }
            SphereLayout::FaceCentres => mesh
                .faces
                .iter()
                .map(|&[a, b, c]| {
                    let (va, vb, vc) = (
                        mesh.verts[a as usize],
                        mesh.verts[b as usize],
                        mesh.verts[c as usize],
                    );
                    let centre = normalize([
                        va[0] + vb[0] + vc[0],
                        va[1] + vb[1] + vc[1],
                        va[2] + vb[2] + vc[2],
                    ]);
                    (centre, spherical_triangle_area(va, vb, vc))
                })
                .unzip(),
        };
        Ok(Self {
            layout,
            level,
            directions,
            areas,
        })
    }

    /// The number of directions of a layout at a level, without building it.
    pub fn count(layout: SphereLayout, level: u32) -> usize {
        match layout {
            SphereLayout::Vertices => 10 * 4usize.pow(level) + 2,
            SphereLayout::FaceCentres => 20 * 4usize.pow(level),
        }
    }

    /// The layout and level whose direction count is nearest to `n` (both layouts, every level up
    /// to [`MAX_LEVEL`]; ties go to the larger set). The paper's 320 gives 320 face centres
    /// (level 2); its 2560 gives 2562 vertices (level 4).
    pub fn nearest(n: usize) -> (SphereLayout, u32) {
        let mut best = (SphereLayout::Vertices, 0, usize::MAX);
        for level in 0..=MAX_LEVEL {
            for layout in [SphereLayout::Vertices, SphereLayout::FaceCentres] {
                let c = Self::count(layout, level);
                let d = c.abs_diff(n);
                if d < best.2 || (d == best.2 && c > Self::count(best.0, best.1)) {
                    best = (layout, level, d);
                }
            }
        }
        (best.0, best.1)
    }

    /// The layout.
    pub fn layout(&self) -> SphereLayout {
        self.layout
    }

    /// The subdivision level.
    pub fn level(&self) -> u32 {
        self.level
    }

    /// Number of directions.
    pub fn len(&self) -> usize {
        self.directions.len()
    }

    /// Never true: level 0 has 12 or 20 directions.
    pub fn is_empty(&self) -> bool {
        self.directions.is_empty()
    }

    /// Unit directions (local frame coordinates of a point: z along the normal).
    pub fn directions(&self) -> &[[f64; 3]] {
        &self.directions
    }

    /// Cell area of each direction, steradians; they sum to 4 pi.
    pub fn areas(&self) -> &[f64] {
        &self.areas
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_counts_are_exact() {
        for level in 0..=4 {
            for layout in [SphereLayout::Vertices, SphereLayout::FaceCentres] {
                let s = SphereSampling::new(layout, level).unwrap();
                assert_eq!(s.len(), SphereSampling::count(layout, level));
                for d in s.directions() {
                    assert!((dot(*d, *d) - 1.0).abs() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn cell_areas_sum_to_4_pi() {
        for level in 0..=4 {
            for layout in [SphereLayout::Vertices, SphereLayout::FaceCentres] {
                let s = SphereSampling::new(layout, level).unwrap();
                let total: f64 = s.areas().iter().sum();
                let tol = 1e-12 * s.len() as f64;
                assert!(
                    (total - 4.0 * std::f64::consts::PI).abs() < tol,
                    "{layout:?} {level}: {total}"
                );
                assert!(s.areas().iter().all(|&a| a > 0.0));
            }
        }
    }

    #[test]
    fn papers_counts_map_to_the_nearest_levels() {
        assert_eq!(SphereSampling::nearest(320), (SphereLayout::FaceCentres, 2));
        assert_eq!(SphereSampling::nearest(2560), (SphereLayout::Vertices, 4));
        assert_eq!(SphereSampling::nearest(1), (SphereLayout::Vertices, 0));
    }

    #[test]
    fn sphere_directions_exactly_on_the_horizon_and_mirror_symmetric() {
        let s = SphereSampling::new(SphereLayout::Vertices, 3).unwrap();
        let on = s.directions().iter().filter(|d| d[2] == 0.0).count();
        assert!(on >= 4, "some directions lie exactly on the horizon: {on}");
        let mut upper: Vec<(u64, u64)> = s
            .directions()
            .iter()
            .filter(|d| d[2] > 0.0)
            .map(|d| (d[0].to_bits(), d[1].to_bits()))
            .collect();
        let mut lower: Vec<(u64, u64)> = s
            .directions()
            .iter()
            .filter(|d| d[2] < 0.0)
            .map(|d| (d[0].to_bits(), d[1].to_bits()))
            .collect();
        upper.sort_unstable();
        lower.sort_unstable();
        assert_eq!(upper, lower, "bit-exact mirror symmetry through z = 0");
    }

    #[test]
    fn level_beyond_the_maximum_names_the_parameter() {
        let e = SphereSampling::new(SphereLayout::Vertices, MAX_LEVEL + 1).unwrap_err();
        assert!(e.to_string().contains("level"));
    }
}
