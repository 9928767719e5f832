//! The scene file (TOML): what is there and which effects the simulator computes.
//!
//! Every field is documented in `scenes/README.md`. Unknown fields are errors, so a typo names
//! itself, with the line number from the TOML parser.

use std::path::{Path, PathBuf};

use serde::Deserialize;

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

/// An error in a scene file, naming the file and (from the TOML parser) the line and field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
    /// The TOML is malformed or a field is wrong; the parser's message has line and column.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range.
    #[error("{path}: field `{field}`: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, dotted (`cameras.count`).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A file the scene refers to could not be read.
    #[error("{path}: {source}")]
    Input {
        /// The scene file.
        path: PathBuf,
        /// The error reading the referred file.
        source: plf_io::IoError,
    },
}

impl SceneFile {
    /// Parse scene text; `path` names it in errors.
    ///
    /// # Errors
    /// [`SceneError::Parse`] with the parser's line and column, [`SceneError::Invalid`] for a
    /// value out of range.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SceneError> {
        let f: SceneFile = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.into(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        f.validate(path)?;
        Ok(f)
    }

    /// Read and parse a scene file.
    ///
    /// # Errors
    /// As [`SceneFile::parse`], and [`SceneError::Io`].
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.into(),
            source: e,
        })?;
        Self::parse(&text, path)
    }

    fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let bad = |field: &str, reason: String| SceneError::Invalid {
            path: path.into(),
            field: field.into(),
            reason,
        };
        let points = match self.geometry {
            GeometrySpec::Sphere { points, radius, .. } => {
                if !(radius > 0.0 && radius.is_finite()) {
                    return Err(bad(
                        "geometry.radius",
                        format!("{radius} is not a positive length"),
                    ));
                }
                points
            }
            GeometrySpec::Mesh {
                points, fit_radius, ..
            } => {
                if !(fit_radius > 0.0 && fit_radius.is_finite()) {
                    return Err(bad(
                        "geometry.fit_radius",
                        format!("{fit_radius} is not a positive length"),
                    ));
                }
                points
            }
            GeometrySpec::Cup {
                points,
                radius,
                height,
                thickness,
                segments,
            } => {
                if !(radius > 0.0
                    && height > 0.0
                    && thickness > 0.0
                    && 2.0 * thickness < radius.min(height))
                {
                    return Err(bad(
                        "geometry",
                        "cup needs radius, height > 0 and 0 < thickness < min(radius, height) / 2"
                            .into(),
                    ));
                }
                if segments < 8 {
                    return Err(bad("geometry.segments", format!("{segments} < 8")));
                }
                points
            }
        };
        if points == 0 || points > 20_000_000 {
            return Err(bad(
                "geometry.points",
                format!("{points} is outside 1..=20000000"),
            ));
        }
        let c = &self.cameras;
        if c.count == 0 {
            return Err(bad("cameras.count", "no cameras".into()));
        }
        if !(c.fov_deg > 0.0 && c.fov_deg < 179.0) {
            return Err(bad(
                "cameras.fov_deg",
                format!("{} is outside (0, 179)", c.fov_deg),
            ));
        }
        if c.width == 0 || c.height == 0 || c.width > 8192 || c.height > 8192 {
            return Err(bad(
                "cameras.width",
                format!("image {}x{} is outside 1..=8192", c.width, c.height),
            ));
        }
        if !(c.distance > 0.0 && c.distance.is_finite()) {
            return Err(bad(
                "cameras.distance",
                format!("{} is not a positive distance", c.distance),
            ));
        }
        if self.material.exponent < 0.0 || !self.material.exponent.is_finite() {
            return Err(bad(
                "material.exponent",
                format!("{} < 0", self.material.exponent),
            ));
        }
        for (i, l) in self.lights.iter().enumerate() {
            let (LightSpec::Point { intensity, .. }
            | LightSpec::Directional { intensity, .. }
            | LightSpec::Spot { intensity, .. }) = l;
            if !intensity.iter().all(|c| c.is_finite() && *c >= 0.0) {
                return Err(bad(
                    &format!("lights[{i}].intensity"),
                    format!("{intensity:?} must be finite and >= 0"),
                ));
            }
            if let LightSpec::Spot {
                cone_deg,
                falloff_deg,
                ..
            } = l
                && !(*cone_deg >= 0.0 && *falloff_deg >= 0.0 && cone_deg + falloff_deg <= 180.0)
            {
                return Err(bad(
                    &format!("lights[{i}].cone_deg"),
                    "cone and falloff must be >= 0 and sum to at most 180".into(),
                ));
            }
            if let LightSpec::Directional { direction, .. } = l
                && direction.iter().all(|&d| d == 0.0)
            {
                return Err(bad(
                    &format!("lights[{i}].direction"),
                    "zero direction".into(),
                ));
            }
        }
        let mut seen = self.effects.clone();
        seen.sort();
        if let Some(w) = seen.windows(2).find(|w| w[0] == w[1]) {
            return Err(bad("effects", format!("`{}` is listed twice", w[0].name())));
        }
        Ok(())
    }

    /// True when the scene lists `effect`.
    pub fn has(&self, effect: Effect) -> bool {
        self.effects.contains(&effect)
    }
}
