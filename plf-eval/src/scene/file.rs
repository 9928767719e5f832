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
    #[error("{path}{loc}: field `{field}`: {reason}", path = .path.display(), loc = line_suffix(*.line))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, dotted (`cameras.count`, `lights[0].position`).
        field: String,
        /// The line of the field in the file (1-based), where it is written there.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// The scene asks for more memory than this program allows; the message gives the estimate.
    #[error("{path}{loc}: field `{field}`: {reason}", path = .path.display(), loc = line_suffix(*.line))]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The field whose size is too large.
        field: String,
        /// Its line in the file.
        line: Option<usize>,
        /// The estimate and the limit.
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

fn line_suffix(line: Option<usize>) -> String {
    line.map_or_else(String::new, |l| format!(":{l}"))
}

/// Line (1-based) of byte `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    1 + text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// The line where a dotted field (`lights[1].position`, `cameras.count`) is written, if it is.
fn locate_field(text: &str, field: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let doc = DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut found = None;
    for part in field.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let (key, value) = table.get_key_value(name)?;
        let mut value = value;
        found = Some(key.span().start);
        if let Some(i) = index {
            let DeValue::Array(a) = value.get_ref() else {
                return found.map(|at| line_of(text, at));
            };
            value = a.get(i)?;
            found = Some(value.span().start);
        }
        match value.get_ref() {
            DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found.map(|at| line_of(text, at))
}

/// Every float in the file must be finite and within `f32` (every number of a scene is an
/// `f32`): `nan`, `inf` or `1e39` anywhere is an error naming the field and line.
fn check_numbers(text: &str, path: &Path) -> Result<(), SceneError> {
    use toml::de::{DeTable, DeValue};
    fn walk(
        v: &DeValue<'_>,
        at: usize,
        field: &str,
        text: &str,
        path: &Path,
    ) -> Result<(), SceneError> {
        match v {
            DeValue::Float(f) => {
                let x: f64 = f.as_str().replace('_', "").parse().unwrap_or(f64::NAN);
                if !x.is_finite() || x.abs() > f64::from(f32::MAX) {
                    return Err(SceneError::Invalid {
                        path: path.into(),
                        field: field.into(),
                        line: Some(line_of(text, at)),
                        reason: format!("{} is not a finite number within f32 range", f.as_str()),
                    });
                }
                Ok(())
            }
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    walk(
                        e.get_ref(),
                        e.span().start,
                        &format!("{field}[{i}]"),
                        text,
                        path,
                    )?;
                }
                Ok(())
            }
            DeValue::Table(t) => {
                for (k, e) in t {
                    let name = if field.is_empty() {
                        k.get_ref().to_string()
                    } else {
                        format!("{field}.{}", k.get_ref())
                    };
                    walk(e.get_ref(), e.span().start, &name, text, path)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    let Ok(doc) = DeTable::parse(text) else {
        return Ok(()); // the typed parse reports syntax errors with their line
    };
    walk(&DeValue::Table(doc.into_inner()), 0, "", text, path)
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

    fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let bad = |field: &str, reason: String| SceneError::Invalid {
            path: path.into(),
            field: field.into(),
            line: None,
            reason,
        };
        let non_negative = |field: &str, v: &[f32]| -> Result<(), SceneError> {
            if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                Ok(())
            } else {
                Err(bad(field, format!("{v:?} must be finite and >= 0")))
            }
        };
        let finite = |field: &str, v: &[f32]| -> Result<(), SceneError> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(bad(field, format!("{v:?} is not finite")))
            }
        };
        non_negative("ambient", &self.ambient)?;
        if !self.material.albedo.iter().all(|a| (0.0..=1.0).contains(a)) {
            return Err(bad(
                "material.albedo",
                format!("{:?} must lie in [0, 1] per channel", self.material.albedo),
            ));
        }
        non_negative("material.specular", &self.material.specular)?;
        if let GeometrySpec::Sphere { center, .. } = self.geometry {
            finite("geometry.center", &center)?;
        }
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
            match l {
                LightSpec::Point { position, .. } => {
                    finite(&format!("lights[{i}].position"), position)?;
                }
                LightSpec::Directional { direction, .. } => {
                    finite(&format!("lights[{i}].direction"), direction)?;
                }
                LightSpec::Spot {
                    position, target, ..
                } => {
                    finite(&format!("lights[{i}].position"), position)?;
                    finite(&format!("lights[{i}].target"), target)?;
                    if position == target {
                        return Err(bad(
                            &format!("lights[{i}].target"),
                            "a spot light's target equals its position: it aims nowhere".into(),
                        ));
                    }
                }
            }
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
