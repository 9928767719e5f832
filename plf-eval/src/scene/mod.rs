//! Scenes: the file, the geometry it builds, cameras, lights, and the radiance function that is
//! the ground truth of every accuracy figure.

mod file;
mod geometry;

use std::path::Path;

use plf_core::glam::Vec3;

pub use file::{
    CameraLayout, CameraSpec, Effect, GeometrySpec, HeldOutSpec, LightSpec, Material, SceneError,
    SceneFile,
};
pub use geometry::{Hit, Mesh, Occluder, SplitMix64, cup_mesh, fibonacci};

/// The reference sphere scene, embedded so that `plf-eval matrix` runs with no file at hand.
pub const DEFAULT_SCENE: &str = include_str!("../../../scenes/sphere.toml");

/// A pinhole camera in the OpenGL convention (looks down -Z, +Y up, +X right).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Centre of projection.
    pub position: Vec3,
    /// Camera +X in world coordinates.
    pub right: Vec3,
    /// Camera +Y in world coordinates.
    pub up: Vec3,
    /// Viewing direction (camera -Z) in world coordinates.
    pub forward: Vec3,
    /// Horizontal field of view, radians.
    pub fov_x: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Camera {
    /// A camera at `position` looking at `target`, world +Z up (or +Y when looking along Z).
    pub fn look_at(position: Vec3, target: Vec3, fov_x: f32, width: u32, height: u32) -> Self {
        let forward = (target - position).normalize_or(Vec3::NEG_Z);
        let world_up = if forward.cross(Vec3::Z).length() < 1e-3 {
            Vec3::Y
        } else {
            Vec3::Z
        };
        let right = forward.cross(world_up).normalize();
        let up = right.cross(forward);
        Self {
            position,
            right,
            up,
            forward,
            fov_x,
            width,
            height,
        }
    }

    /// Focal length in pixels.
    pub fn focal(&self) -> f32 {
        0.5 * self.width as f32 / (0.5 * self.fov_x).tan()
    }

    /// Pixel coordinates (x right, y down, continuous, pixel centres at +0.5) of a world point
    /// in front of the camera, or `None` behind it.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let d = p - self.position;
        let depth = d.dot(self.forward);
        if depth <= 0.0 {
            return None;
        }
        let f = self.focal();
        let x = 0.5 * self.width as f32 + f * d.dot(self.right) / depth;
        let y = 0.5 * self.height as f32 - f * d.dot(self.up) / depth;
        Some((x, y))
    }

    /// True when `p` projects inside the image.
    pub fn sees_in_frame(&self, p: Vec3) -> bool {
        self.project(p).is_some_and(|(x, y)| {
            x >= 0.0 && y >= 0.0 && x < self.width as f32 && y < self.height as f32
        })
    }

    /// Unit direction of the ray through pixel coordinates (x, y).
    pub fn ray(&self, x: f32, y: f32) -> Vec3 {
        let f = self.focal();
        let cx = (x - 0.5 * self.width as f32) / f;
        let cy = (0.5 * self.height as f32 - y) / f;
        (self.forward + self.right * cx + self.up * cy).normalize()
    }

    /// Camera-to-world matrix, row-major, OpenGL convention (as in `transforms_*.json`).
    pub fn transform_matrix(&self) -> [[f32; 4]; 4] {
        let (r, u, b, p) = (self.right, self.up, -self.forward, self.position);
        [
            [r.x, u.x, b.x, p.x],
            [r.y, u.y, b.y, p.y],
            [r.z, u.z, b.z, p.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// The camera of a camera-to-world matrix (row-major, OpenGL convention).
    pub fn from_transform(m: [[f32; 4]; 4], fov_x: f32, width: u32, height: u32) -> Self {
        let col = |j: usize| Vec3::new(m[0][j], m[1][j], m[2][j]);
        Self {
            position: col(3),
            right: col(0).normalize_or(Vec3::X),
            up: col(1).normalize_or(Vec3::Y),
            forward: -col(2).normalize_or(Vec3::Z),
            fov_x,
            width,
            height,
        }
    }
}

/// A light with world vectors resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// A point light.
    Point {
        /// Position.
        position: Vec3,
        /// RGB intensity.
        intensity: Vec3,
    },
    /// A light at infinity; `toward` points from the scene to the light.
    Directional {
        /// Unit direction toward the light.
        toward: Vec3,
        /// RGB irradiance.
        intensity: Vec3,
    },
    /// A spot light.
    Spot {
        /// Position.
        position: Vec3,
        /// Unit axis of the cone.
        axis: Vec3,
        /// RGB intensity.
        intensity: Vec3,
        /// cos of the full-intensity half-angle.
        cos_inner: f32,
        /// cos of the outer edge of the soft falloff.
        cos_outer: f32,
    },
}

/// Where a light is seen from a point: unit direction toward it, its distance (infinite for a
/// directional light) and its intensity.
#[derive(Debug, Clone, Copy)]
pub struct LightSample {
    /// Unit direction from the point toward the light.
    pub dir: Vec3,
    /// Distance to the light.
    pub dist: f32,
    /// RGB intensity.
    pub intensity: Vec3,
}

impl Light {
    fn resolve(spec: &LightSpec) -> Self {
        let v = |a: [f32; 3]| Vec3::from_array(a);
        match *spec {
            LightSpec::Point {
                position,
                intensity,
            } => Light::Point {
                position: v(position),
                intensity: v(intensity),
            },
            LightSpec::Directional {
                direction,
                intensity,
            } => Light::Directional {
                toward: -v(direction).normalize(),
                intensity: v(intensity),
            },
            LightSpec::Spot {
                position,
                target,
                intensity,
                cone_deg,
                falloff_deg,
            } => Light::Spot {
                position: v(position),
                axis: (v(target) - v(position)).normalize_or(Vec3::NEG_Z),
                intensity: v(intensity),
                cos_inner: cone_deg.to_radians().cos(),
                cos_outer: (cone_deg + falloff_deg).to_radians().cos(),
            },
        }
    }

    /// The light as seen from `p`.
    pub fn sample(&self, p: Vec3) -> LightSample {
        match *self {
            Light::Point {
                position,
                intensity,
            }
            | Light::Spot {
                position,
                intensity,
                ..
            } => {
                let d = position - p;
                let dist = d.length();
                LightSample {
                    dir: d / dist.max(f32::MIN_POSITIVE),
                    dist,
                    intensity,
                }
            }
            Light::Directional { toward, intensity } => LightSample {
                dir: toward,
                dist: f32::INFINITY,
                intensity,
            },
        }
    }

    /// The spot cone factor at `p` (1 for other lights): 1 inside the cone, 0 beyond the soft
    /// edge, smoothstep between.
    pub fn cone_factor(&self, p: Vec3) -> f32 {
        match *self {
            Light::Spot {
                position,
                axis,
                cos_inner,
                cos_outer,
                ..
            } => {
                let c = (p - position).normalize_or_zero().dot(axis);
                if c >= cos_inner {
                    1.0
                } else if c <= cos_outer || cos_inner <= cos_outer {
                    0.0
                } else {
                    let t = (c - cos_outer) / (cos_inner - cos_outer);
                    t * t * (3.0 - 2.0 * t)
                }
            }
            _ => 1.0,
        }
    }

    /// True for lights whose intensity falls with distance (point and spot).
    pub fn has_distance(&self) -> bool {
        !matches!(self, Light::Directional { .. })
    }

    /// True for spot lights.
    pub fn is_spot(&self) -> bool {
        matches!(self, Light::Spot { .. })
    }
}

/// The set of effects a scene lists, for fast tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Effects {
    bits: u8,
}

impl Effects {
    /// The effects of a list.
    pub fn of(list: &[Effect]) -> Self {
        Self {
            bits: list.iter().fold(0, |b, e| b | 1 << (*e as u8)),
        }
    }
    /// True when `e` is in the set.
    pub fn has(&self, e: Effect) -> bool {
        self.bits & (1 << (e as u8)) != 0
    }
}

/// A loaded scene: the file, the sampled points, the geometry to cast rays against, the lights
/// and the cameras.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file as written.
    pub file: SceneFile,
    /// Effects listed.
    pub effects: Effects,
    /// Point positions.
    pub positions: Vec<Vec3>,
    /// Unit point normals (shading).
    pub normals: Vec<Vec3>,
    /// Unit geometric normals, for offsetting ray origins off the surface.
    pub offset_normals: Vec<Vec3>,
    /// The triangle mesh, when the geometry is one.
    pub mesh: Option<Mesh>,
    /// What rays are cast against.
    pub occluder: Occluder,
    /// True when the geometry is convex (no self-occlusion beyond back-facing).
    pub convex: bool,
    /// Lights.
    pub lights: Vec<Light>,
    /// Training cameras.
    pub cameras: Vec<Camera>,
    /// Held-out cameras (test split).
    pub test_cameras: Vec<Camera>,
    /// Ray origin offset along the normal, world units.
    pub epsilon: f32,
}

impl Scene {
    /// Load a scene file and build it (a mesh path is relative to the file's folder).
    ///
    /// # Errors
    /// As [`SceneFile::load`], and [`SceneError::Input`] when the mesh cannot be read.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let file = SceneFile::load(path)?;
        Self::build(file, path.parent().unwrap_or(Path::new(".")), path)
    }

    /// Build a parsed scene; `base` is the folder mesh paths are relative to, `path` names the
    /// scene in errors.
    ///
    /// # Errors
    /// [`SceneError::Input`] when a mesh cannot be read, [`SceneError::Invalid`] when it has no
    /// usable triangle.
    pub fn build(file: SceneFile, base: &Path, path: &Path) -> Result<Self, SceneError> {
        let mut rng = SplitMix64::new(file.seed ^ 0x5EED_0F5C_E7E5_0001);
        let invalid = |field: &str, reason: String| SceneError::Invalid {
            path: path.into(),
            field: field.into(),
            line: None,
            reason,
        };
        let (positions, normals, offset_normals, mesh, occluder, convex, scale) = match &file
            .geometry
        {
            GeometrySpec::Sphere {
                points,
                radius,
                center,
            } => {
                let c = Vec3::from_array(*center);
                let n = fibonacci(*points, false);
                let p = n.iter().map(|d| c + *d * *radius).collect();
                (
                    p,
                    n.clone(),
                    n,
                    None,
                    Occluder::Sphere {
                        center: c,
                        radius: *radius,
                    },
                    true,
                    *radius,
                )
            }
            GeometrySpec::Mesh {
                path: rel,
                points,
                fit_radius,
            } => {
                let full = base.join(rel);
                let ply = plf_io::ply::read_ply(&full).map_err(|e| SceneError::Input {
                    path: path.into(),
                    source: e,
                })?;
                if ply.faces.is_empty() {
                    return Err(invalid(
                        "geometry.path",
                        format!("{} has no faces", full.display()),
                    ));
                }
                let normals = ply
                    .normals
                    .clone()
                    .unwrap_or_else(|| Mesh::vertex_normals(&ply.positions, &ply.faces));
                let mut m = Mesh {
                    vertices: ply.positions,
                    normals,
                    faces: ply.faces,
                };
                m.fit(*fit_radius);
                Self::from_mesh(m, *points, &mut rng, *fit_radius)
                    .map_err(|e| invalid("geometry.path", e))?
            }
            GeometrySpec::Cup {
                points,
                radius,
                height,
                thickness,
                segments,
            } => {
                let m = cup_mesh(*radius, *height, *thickness, *segments);
                let scale = radius.max(0.5 * height);
                Self::from_mesh(m, *points, &mut rng, scale).map_err(|e| invalid("geometry", e))?
            }
        };
        let c = &file.cameras;
        let fov = c.fov_deg.to_radians();
        let dirs = fibonacci(c.count, c.layout == CameraLayout::Hemisphere);
        let cameras = dirs
            .iter()
            .map(|d| Camera::look_at(*d * c.distance, Vec3::ZERO, fov, c.width, c.height))
            .collect();
        // Held-out cameras: the same layout, rotated by half the golden angle about z and at a
        // slightly different latitude lattice, so none coincides with a training camera.
        let test_cameras = fibonacci(
            file.heldout.cameras.max(1) * 2 + 1,
            c.layout == CameraLayout::Hemisphere,
        )
        .into_iter()
        .skip(1)
        .step_by(2)
        .take(file.heldout.cameras)
        .map(|d| {
            let (s, co) = (1.2f32).sin_cos();
            let r = Vec3::new(co * d.x - s * d.y, s * d.x + co * d.y, d.z);
            Camera::look_at(r * c.distance, Vec3::ZERO, fov, c.width, c.height)
        })
        .collect();
        Ok(Self {
            effects: Effects::of(&file.effects),
            lights: file.lights.iter().map(Light::resolve).collect(),
            file,
            positions,
            normals,
            offset_normals,
            mesh,
            occluder,
            convex,
            cameras,
            test_cameras,
            epsilon: 1e-4 * scale,
        })
    }

    #[allow(clippy::type_complexity)]
    fn from_mesh(
        m: Mesh,
        points: usize,
        rng: &mut SplitMix64,
        scale: f32,
    ) -> Result<
        (
            Vec<Vec3>,
            Vec<Vec3>,
            Vec<Vec3>,
            Option<Mesh>,
            Occluder,
            bool,
            f32,
        ),
        String,
    > {
        let (p, n, faces) = m.sample(points, rng);
        // Geometric normals lift ray origins off the surface; orient them with the shading normal.
        let offs: Vec<Vec3> = faces
            .iter()
            .zip(&n)
            .map(|(&f, s)| {
                let g = m.face_normal(f as usize);
                if g.dot(*s) < 0.0 { -g } else { g }
            })
            .collect();
        let occ = Occluder::mesh(&m)?;
        let convex = m.is_convex();
        Ok((p, n, offs, Some(m), occ, convex, scale))
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the scene has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The material.
    pub fn material(&self) -> &Material {
        &self.file.material
    }

    /// True when a ray from the surface at `p` (geometric normal `offset_n`) toward `dir`
    /// reaches `max_t` unobstructed.
    pub fn visible_along(&self, p: Vec3, offset_n: Vec3, dir: Vec3, max_t: f32) -> bool {
        let o = p + offset_n * self.epsilon;
        !self
            .occluder
            .blocked(o, dir, (max_t - 2.0 * self.epsilon).max(0.0))
    }

    /// The exact colour (linear RGB radiance) of surface point `p` with shading normal `n`
    /// toward the unit direction `view` (point to eye), with every listed effect and no other.
    /// Back-facing views (n . view <= 0) are black. `offset_n` is the geometric normal used to
    /// lift shadow rays off the surface.
    pub fn radiance(&self, p: Vec3, n: Vec3, offset_n: Vec3, view: Vec3) -> [f32; 3] {
        if n.dot(view) <= 0.0 {
            return [0.0; 3];
        }
        let m = self.material();
        let albedo = Vec3::from_array(m.albedo);
        let spec = Vec3::from_array(m.specular);
        let e = self.effects;
        let mut c = Vec3::ZERO;
        if e.has(Effect::Ambient) {
            c += albedo * Vec3::from_array(self.file.ambient);
        }
        for light in &self.lights {
            let ls = light.sample(p);
            let ndl = n.dot(ls.dir);
            if ndl <= 0.0 {
                continue;
            }
            let mut w = ls.intensity;
            if e.has(Effect::SpotCone) {
                w *= light.cone_factor(p);
            }
            if e.has(Effect::DistanceFalloff) && light.has_distance() {
                w /= (ls.dist * ls.dist).max(f32::MIN_POSITIVE);
            }
            if e.has(Effect::Shadows)
                && w != Vec3::ZERO
                && !self.visible_along(p, offset_n, ls.dir, ls.dist)
            {
                continue;
            }
            if e.has(Effect::Diffuse) {
                c += albedo * w * ndl;
            }
            if e.has(Effect::Specular) {
                c += spec * w * blinn_phong(n, ls.dir, view, m.exponent);
            }
        }
        c.to_array()
    }
}

/// The Blinn-Phong lobe (n . h)^exponent with h the half vector of `to_light` and `view`; zero
/// when the light or the view is below the surface.
pub fn blinn_phong(n: Vec3, to_light: Vec3, view: Vec3, exponent: f32) -> f32 {
    if n.dot(to_light) <= 0.0 || n.dot(view) <= 0.0 {
        return 0.0;
    }
    let h = (to_light + view).normalize_or_zero();
    n.dot(h).max(0.0).powf(exponent)
}
