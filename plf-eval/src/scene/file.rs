//! The scene file (TOML): what is there and which effects the simulator computes.
//!
//! Every field is documented in `scenes/README.md`. Unknown fields are errors, so a typo names
//! itself, with the line number from the TOML parser.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::{SceneError, check_numbers, locate_field};

/// A scene file as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// A short name for reports.
    pub name: String,
    /// Seed of every pseudo-random choice (mesh point sampling, held-out directions).
    #[serde(default)]
    pub seed: u64,
    /// The effects the simulator computes; nothing else is computed.
    pub effects: Vec<Effect>,
    /// Ambient light intensity (RGB), used when `ambient` is listed.
    #[serde(default)]
    pub ambient: [f32; 3],
    /// The one object of the scene.
    pub geometry: GeometrySpec,
    /// Its material.
    pub material: Material,
    /// Light sources.
    #[serde(default)]
    pub lights: Vec<LightSpec>,
    /// The training cameras.
    pub cameras: CameraSpec,
    /// Held-out directions and cameras, for accuracy away from the training views.
    #[serde(default)]
    pub heldout: HeldOutSpec,
}

/// One stage of the simulator, run only when the scene lists it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize, PartialOrd, Ord,
)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// Ambient light times the albedo.
    Ambient,
    /// Lambertian diffuse reflection of each light.
    Diffuse,
    /// Blinn-Phong specular highlights.
    Specular,
    /// The cone (and soft edge) of spot lights; without it a spot light shines everywhere.
    SpotCone,
    /// Inverse-square falloff of point and spot lights.
    DistanceFalloff,
    /// Light visibility: a light hidden by the geometry does not light the point.
    Shadows,
    /// Camera visibility: a sample hidden by the geometry is not a sample.
    Occlusion,
}

impl Effect {
    /// Every effect, in report order.
    pub const ALL: [Effect; 7] = [
        Effect::Ambient,
        Effect::Diffuse,
        Effect::Specular,
        Effect::SpotCone,
        Effect::DistanceFalloff,
        Effect::Shadows,
        Effect::Occlusion,
    ];

    /// The name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ambient => "ambient",
            Self::Diffuse => "diffuse",
            Self::Specular => "specular",
            Self::SpotCone => "spot_cone",
            Self::DistanceFalloff => "distance_falloff",
            Self::Shadows => "shadows",
            Self::Occlusion => "occlusion",
        }
    }
}

/// The object.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum GeometrySpec {
    /// An analytic sphere, points on a Fibonacci lattice.
    Sphere {
        /// Number of points.
        points: usize,
        /// Radius.
        #[serde(default = "one")]
        radius: f32,
        /// Centre.
        #[serde(default)]
        center: [f32; 3],
    },
    /// A triangle mesh from a PLY file, with points sampled on its surface by area.
    Mesh {
        /// The PLY file, relative to the scene file's folder.
        path: PathBuf,
        /// Number of points.
        points: usize,
        /// The mesh is centred and scaled to fit a sphere of this radius.
        #[serde(default = "one")]
        fit_radius: f32,
    },
    /// A procedural cup: a surface of revolution with an inside, so it occludes itself.
    Cup {
        /// Number of points.
        points: usize,
        /// Outer radius.
        #[serde(default = "default_cup_radius")]
        radius: f32,
        /// Height.
        #[serde(default = "default_cup_height")]
        height: f32,
        /// Wall (and base) thickness.
        #[serde(default = "default_cup_thickness")]
        thickness: f32,
        /// Segments around the axis.
        #[serde(default = "default_cup_segments")]
        segments: usize,
    },
}

fn one() -> f32 {
    1.0
}
fn default_cup_radius() -> f32 {
    0.6
}
fn default_cup_height() -> f32 {
    1.2
}
fn default_cup_thickness() -> f32 {
    0.06
}
fn default_cup_segments() -> usize {
    96
}

/// Blinn-Phong material of the object.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Diffuse albedo (RGB, 0 to 1).
    pub albedo: [f32; 3],
    /// Specular colour (RGB).
    #[serde(default)]
    pub specular: [f32; 3],
    /// Blinn-Phong exponent of (n . h).
    #[serde(default = "default_exponent")]
    pub exponent: f32,
}

fn default_exponent() -> f32 {
    32.0
}

/// A light source. Intensities are RGB radiant intensity (point, spot: at distance 1 when
/// `distance_falloff` is listed) or irradiance (directional).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum LightSpec {
    /// A point light.
    Point {
        /// Position.
        position: [f32; 3],
        /// RGB intensity.
        intensity: [f32; 3],
    },
    /// A light at infinity.
    Directional {
        /// Direction the light travels (from the light toward the scene).
        direction: [f32; 3],
        /// RGB irradiance.
        intensity: [f32; 3],
    },
    /// A spot light.
    Spot {
        /// Position.
        position: [f32; 3],
        /// The point the spot aims at.
        target: [f32; 3],
        /// RGB intensity.
        intensity: [f32; 3],
        /// Half-angle of the full-intensity cone, degrees.
        cone_deg: f32,
        /// Width of the soft edge beyond the cone, degrees (smoothstep).
        #[serde(default)]
        falloff_deg: f32,
    },
}

/// How cameras are placed around the object.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum CameraLayout {
    /// A Fibonacci lattice over the whole sphere of directions.
    Sphere,
    /// A Fibonacci lattice over the upper hemisphere (z > 0).
    Hemisphere,
}

/// The training cameras.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Layout of the camera directions.
    pub layout: CameraLayout,
    /// Number of cameras (the paper: 144, 576, 1,472).
    pub count: usize,
    /// Distance of each camera from the origin, looking at the origin.
    pub distance: f32,
    /// Horizontal field of view, degrees.
    pub fov_deg: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// Held-out directions per point and held-out cameras (the `test` split of a dataset).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HeldOutSpec {
    /// Held-out directions per point (where the point is seen).
    #[serde(default = "default_heldout_dirs")]
    pub directions: usize,
    /// Held-out cameras, placed on the training layout's sphere between its cameras.
    #[serde(default = "default_heldout_cams")]
    pub cameras: usize,
}

impl Default for HeldOutSpec {
    fn default() -> Self {
        Self {
            directions: default_heldout_dirs(),
            cameras: default_heldout_cams(),
        }
    }
}

fn default_heldout_dirs() -> usize {
    16
}
fn default_heldout_cams() -> usize {
    8
}

/// Points simulated at a time when checking a scene's memory estimate in
/// [`SceneFile::parse`] (the default chunk of `encode`).
pub const DEFAULT_CHUNK_POINTS: usize = 65_536;

impl SceneFile {
    /// Parse scene text; `path` names it in errors.
    ///
    /// # Errors
    /// [`SceneError::Parse`] with the parser's line and column; [`SceneError::Invalid`] naming
    /// the field and its line for a value out of range or a number that is not finite
    /// anywhere in the file; [`SceneError::TooLarge`] when a count would need more memory than
    /// this program allows when simulated in chunks of [`DEFAULT_CHUNK_POINTS`] points.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SceneError> {
        check_numbers(text, path)?;
        let f: SceneFile = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.into(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        let with_line = |mut e: SceneError| {
            if let SceneError::Invalid { field, line, .. }
            | SceneError::TooLarge { field, line, .. } = &mut e
                && line.is_none()
            {
                *line = locate_field(text, field);
            }
            e
        };
        f.validate(path).map_err(with_line)?;
        f.check_memory(path, DEFAULT_CHUNK_POINTS)
            .map_err(with_line)?;
        Ok(f)
    }

    /// Read and parse a scene file (a regular file of at most
    /// [`plf_io::files::MAX_TEXT_BYTES`]).
    ///
    /// # Errors
    /// As [`SceneFile::parse`], and [`SceneError::Input`] when the file cannot be read, is not
    /// a regular file or is too large.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text =
            plf_io::files::read_regular_text(path, plf_io::files::MAX_TEXT_BYTES).map_err(|e| {
                SceneError::Input {
                    path: path.into(),
                    source: e,
                }
            })?;
        Self::parse(&text, path)
    }

    /// Number of points the geometry asks for.
    pub fn point_count(&self) -> usize {
        match self.geometry {
            GeometrySpec::Sphere { points, .. }
            | GeometrySpec::Mesh { points, .. }
            | GeometrySpec::Cup { points, .. } => points,
        }
    }

    /// Estimated peak memory in bytes of simulating the scene `chunk_points` points at a time:
    /// the points, the cameras, the cup's mesh, and one chunk's (point, camera) pairs and
    /// held-out directions. An estimate for refusing absurd scenes before allocation, not a
    /// measurement.
    pub fn memory_estimate(&self, chunk_points: usize) -> f64 {
        let points = self.point_count() as f64;
        let chunk = points.min(chunk_points.max(1) as f64);
        let cameras = self.cameras.count as f64;
        let segments = match self.geometry {
            GeometrySpec::Cup { segments, .. } => segments as f64,
            _ => 0.0,
        };
        points * 96.0
            + (cameras + self.heldout.cameras as f64) * 160.0
            + segments * 1024.0
            + chunk * (cameras * 32.0 + self.heldout.directions as f64 * 28.0)
    }

    /// Refuse a scene whose [`SceneFile::memory_estimate`] for chunks of `chunk_points` points
    /// exceeds [`plf_io::files::memory_budget`], naming the largest count.
    ///
    /// # Errors
    /// [`SceneError::TooLarge`] with the estimate.
    pub fn check_memory(&self, path: &Path, chunk_points: usize) -> Result<(), SceneError> {
        let estimate = self.memory_estimate(chunk_points);
        if estimate <= plf_io::files::memory_budget() as f64 {
            return Ok(());
        }
        let points = self.point_count();
        let segments = match self.geometry {
            GeometrySpec::Cup { segments, .. } => segments,
            _ => 0,
        };
        let mut counts = [
            ("cameras.count", "cameras", self.cameras.count),
            (
                "heldout.directions",
                "held-out directions per point",
                self.heldout.directions,
            ),
            ("heldout.cameras", "held-out cameras", self.heldout.cameras),
            ("geometry.segments", "cup segments", segments),
            ("geometry.points", "points", points),
        ];
        counts.sort_by_key(|c| std::cmp::Reverse(c.2));
        let (field, label, value) = counts[0];
        let what = format!(
            "{value} {label} with {points} points (simulated {} points at a time)",
            points.min(chunk_points.max(1))
        );
        Err(SceneError::TooLarge {
            path: path.into(),
            field: field.into(),
            line: None,
            reason: plf_io::files::memory_refusal(&what, estimate).unwrap_or_default(),
        })
    }

    /// True when the scene lists `effect`.
    pub fn has(&self, effect: Effect) -> bool {
        self.effects.contains(&effect)
    }
}
