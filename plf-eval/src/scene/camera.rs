//! The pinhole camera of scenes, datasets and the renderer.

use plf_core::glam::Vec3;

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
