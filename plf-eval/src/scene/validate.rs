//! The range and consistency checks of a parsed scene file.

use std::path::Path;

use super::error::SceneError;
use super::file::*;

impl SceneFile {
    pub(super) fn validate(&self, path: &Path) -> Result<(), SceneError> {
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
}
