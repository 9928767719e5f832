//! Scenes: the file, the geometry it builds, cameras, lights, and the radiance function that is
//! the ground truth of every accuracy figure.

mod camera;
mod error;
mod file;
mod geometry;
mod light;
mod validate;

use std::path::Path;

use plf_core::glam::Vec3;

pub use camera::Camera;
pub use error::SceneError;
pub use file::{
    CameraLayout, CameraSpec, DEFAULT_CHUNK_POINTS, Effect, GeometrySpec, HeldOutSpec, LightSpec,
    Material, SceneFile,
};
pub use geometry::{Hit, Mesh, Occluder, SplitMix64, cup_mesh, fibonacci};
pub use light::{Light, LightSample};

/// The reference sphere scene, embedded so that `plf-eval matrix` runs with no file at hand.
pub const DEFAULT_SCENE: &str = include_str!("../../../scenes/sphere.toml");

/// The embedded reference sphere ([`DEFAULT_SCENE`]) with `points` points instead of its own
/// (`None`: as written), built: the one place every command and bench loads it.
///
/// # Errors
/// [`SceneError`] only if the embedded text were broken (it is tested).
pub fn sphere_scene(points: Option<usize>) -> Result<Scene, SceneError> {
    let name = Path::new("scenes/sphere.toml (embedded)");
    let mut file = SceneFile::parse(DEFAULT_SCENE, name)?;
    if let (Some(n), GeometrySpec::Sphere { points, .. }) = (points, &mut file.geometry) {
        *points = n;
    }
    Scene::build(file, Path::new("."), name)
}

/// The embedded reference sphere as written.
///
/// # Errors
/// As [`sphere_scene`].
pub fn default_scene() -> Result<Scene, SceneError> {
    sphere_scene(None)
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
