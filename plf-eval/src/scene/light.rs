//! Lights with their world vectors resolved, and where a point sees them.

use plf_core::glam::Vec3;

use super::LightSpec;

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
    pub(super) fn resolve(spec: &LightSpec) -> Self {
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
