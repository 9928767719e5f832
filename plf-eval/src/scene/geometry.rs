//! The object's geometry: sample points with normals, and ray casting against it (parry3d).

use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use plf_core::glam::Vec3;

/// SplitMix64: the seeded generator behind every random choice of a scene.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform value in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` near-uniform unit vectors (Fibonacci lattice), optionally restricted to z > 0.
pub fn fibonacci(n: usize, upper_only: bool) -> Vec<Vec3> {
    let golden = std::f64::consts::PI * (3.0 - 5.0f64.sqrt());
    (0..n)
        .map(|i| {
            let t = (2.0 * i as f64 + 1.0) / (2.0 * n as f64);
            let z = if upper_only { 1.0 - t } else { 1.0 - 2.0 * t };
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Vec3::new((r * a.cos()) as f32, (r * a.sin()) as f32, z as f32)
        })
        .collect()
}

/// A triangle mesh with vertex normals.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Vec3>,
    /// Unit vertex normals.
    pub normals: Vec<Vec3>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Area-weighted vertex normals from the faces' winding.
    pub fn vertex_normals(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
        let mut acc = vec![Vec3::ZERO; vertices.len()];
        for f in faces {
            let [a, b, c] = f.map(|i| vertices[i as usize]);
            let n = (b - a).cross(c - a); // length = twice the area
            for &i in f {
                acc[i as usize] += n;
            }
        }
        acc.into_iter().map(|n| n.normalize_or(Vec3::Z)).collect()
    }

    /// Centre on the bounding box and scale to fit a sphere of `radius`.
    pub fn fit(&mut self, radius: f32) {
        let (lo, hi) = self.vertices.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        );
        let c = 0.5 * (lo + hi);
        let r = self
            .vertices
            .iter()
            .map(|v| (*v - c).length())
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE);
        for v in &mut self.vertices {
            *v = (*v - c) * (radius / r);
        }
    }

    /// True when every vertex lies on the inner side of every face plane (within rounding).
    pub fn is_convex(&self) -> bool {
        let scale = self
            .vertices
            .iter()
            .map(|v| v.length())
            .fold(0.0f32, f32::max);
        self.faces.iter().all(|f| {
            let [a, b, c] = f.map(|i| self.vertices[i as usize]);
            let n = (b - a).cross(c - a).normalize_or_zero();
            self.vertices.iter().all(|v| n.dot(*v - a) <= 1e-4 * scale)
        })
    }

    /// `n` points sampled on the surface by area (seeded), with normals interpolated from the
    /// vertex normals, and the index of the face each lies on.
    pub fn sample(&self, n: usize, rng: &mut SplitMix64) -> (Vec<Vec3>, Vec<Vec3>, Vec<u32>) {
        let mut cum = Vec::with_capacity(self.faces.len());
        let mut total = 0.0f64;
        for f in &self.faces {
            let [a, b, c] = f.map(|i| self.vertices[i as usize]);
            total += f64::from(0.5 * (b - a).cross(c - a).length());
            cum.push(total);
        }
        let (mut ps, mut ns, mut fs) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for _ in 0..n {
            let t = rng.next_f64() * total;
            let fi = cum.partition_point(|&c| c <= t).min(self.faces.len() - 1);
            let f = self.faces[fi];
            let (r1, r2) = (rng.next_f64().sqrt() as f32, rng.next_f64() as f32);
            let w = [1.0 - r1, r1 * (1.0 - r2), r1 * r2];
            let p = (0..3)
                .map(|k| self.vertices[f[k] as usize] * w[k])
                .sum::<Vec3>();
            let nrm = (0..3)
                .map(|k| self.normals[f[k] as usize] * w[k])
                .sum::<Vec3>();
            ps.push(p);
            ns.push(nrm.normalize_or(self.face_normal(fi)));
            fs.push(fi as u32);
        }
        (ps, ns, fs)
    }

    /// Unit normal of face `f` from its winding.
    pub fn face_normal(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.faces[f].map(|i| self.vertices[i as usize]);
        (b - a).cross(c - a).normalize_or(Vec3::Z)
    }

    /// Interpolated vertex normal at a point of face `f`.
    pub fn normal_at(&self, f: usize, p: Vec3) -> Vec3 {
        let [ia, ib, ic] = self.faces[f];
        let [a, b, c] = [ia, ib, ic].map(|i| self.vertices[i as usize]);
        let n = (b - a).cross(c - a);
        let d = n.length_squared();
        if d == 0.0 {
            return self.face_normal(f);
        }
        let wa = (c - b).cross(p - b).dot(n) / d;
        let wb = (a - c).cross(p - c).dot(n) / d;
        let wc = 1.0 - wa - wb;
        (self.normals[ia as usize] * wa
            + self.normals[ib as usize] * wb
            + self.normals[ic as usize] * wc)
            .normalize_or(n.normalize())
    }
}

/// The procedural cup: outer wall, inner wall, rim, inner and outer bottom, each with its own
/// vertices so that the creases stay sharp; centred on the origin, axis z.
pub fn cup_mesh(radius: f32, height: f32, thickness: f32, segments: usize) -> Mesh {
    let mut m = Mesh {
        vertices: Vec::new(),
        normals: Vec::new(),
        faces: Vec::new(),
    };
    let inner = radius - thickness;
    let z0 = -0.5 * height;
    let angle = |s: usize| std::f32::consts::TAU * s as f32 / segments as f32;
    // A band between two circles (r0, z0) -> (r1, z1) with a normal function of the angle.
    let band = |m: &mut Mesh,
                (ra, za): (f32, f32),
                (rb, zb): (f32, f32),
                normal: &dyn Fn(f32) -> Vec3,
                flip: bool| {
        let base = m.vertices.len() as u32;
        for s in 0..=segments {
            let a = angle(s);
            let (c, sn) = (a.cos(), a.sin());
            m.vertices.push(Vec3::new(ra * c, ra * sn, za));
            m.vertices.push(Vec3::new(rb * c, rb * sn, zb));
            m.normals.push(normal(a));
            m.normals.push(normal(a));
        }
        for s in 0..segments as u32 {
            let (i0, i1, j0, j1) = (
                base + 2 * s,
                base + 2 * s + 1,
                base + 2 * s + 2,
                base + 2 * s + 3,
            );
            if flip {
                m.faces.push([i0, i1, j0]);
                m.faces.push([j0, i1, j1]);
            } else {
                m.faces.push([i0, j0, i1]);
                m.faces.push([j0, j1, i1]);
            }
        }
    };
    let radial = |a: f32| Vec3::new(a.cos(), a.sin(), 0.0);
    let up = |_a: f32| Vec3::Z;
    let down = |_a: f32| Vec3::NEG_Z;
    let top = z0 + height;
    let floor = z0 + thickness;
    band(&mut m, (radius, z0), (radius, top), &radial, false); // outer wall
    band(&mut m, (inner, floor), (inner, top), &|a| -radial(a), true); // inner wall
    band(&mut m, (inner, top), (radius, top), &up, true); // rim
    band(&mut m, (0.0, floor), (inner, floor), &up, true); // inner bottom
    band(&mut m, (0.0, z0), (radius, z0), &down, false); // outer bottom
    m
}

/// What rays are cast against.
#[derive(Debug, Clone)]
pub enum Occluder {
    /// An analytic sphere.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
    /// A triangle mesh, through parry3d's BVH.
    Mesh(Box<TriMesh>),
}

/// A ray hit: distance along the ray and the surface normal there.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Distance from the origin (the ray direction is unit).
    pub t: f32,
    /// Face hit (meshes), for interpolating vertex normals.
    pub face: Option<usize>,
}

impl Occluder {
    /// The occluder of a mesh.
    ///
    /// # Errors
    /// When parry3d refuses the mesh (for example, no triangle).
    pub fn mesh(mesh: &Mesh) -> Result<Self, String> {
        TriMesh::new(mesh.vertices.clone(), mesh.faces.clone())
            .map(|t| Self::Mesh(Box::new(t)))
            .map_err(|e| format!("{e:?}"))
    }

    /// The first hit of the ray `origin + t dir` (dir unit) with t in (0, max_t].
    pub fn first_hit(&self, origin: Vec3, dir: Vec3, max_t: f32) -> Option<Hit> {
        match self {
            Self::Sphere { center, radius } => {
                let oc = origin - *center;
                let b = oc.dot(dir);
                let c = oc.length_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                let t = if -b - s > 1e-6 { -b - s } else { -b + s };
                (t > 1e-6 && t <= max_t).then_some(Hit { t, face: None })
            }
            Self::Mesh(tri) => {
                let ray = Ray::new(origin, dir);
                // parry reports the triangle hit as the intersection's sub-shape.
                tri.cast_local_ray_and_get_normal(&ray, max_t, false)
                    .map(|h| Hit {
                        t: h.time_of_impact,
                        face: Some(h.subshape as usize).filter(|&f| f < tri.indices().len()),
                    })
            }
        }
    }

    /// True when something lies on the segment from `origin` along `dir` up to `max_t`.
    pub fn blocked(&self, origin: Vec3, dir: Vec3, max_t: f32) -> bool {
        match self {
            Self::Sphere { .. } => self.first_hit(origin, dir, max_t).is_some(),
            Self::Mesh(tri) => tri.intersects_local_ray(&Ray::new(origin, dir), max_t),
        }
    }
}
