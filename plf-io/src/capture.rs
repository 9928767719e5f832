//! Captures from calibrated photographs in the NeRF-synthetic layout (DESIGN 5).
//!
//! A dataset folder holds `points.ply` (points with normals), optionally `mesh.ply` (exact
//! visibility), and `transforms_{train,val,test}.json`. Per point and camera: projection into
//! the image, a facing test, an alpha test (alpha < 0.5 is background), a depth test (a ray
//! against the mesh when there is one, else a depth map splatted from the points), and a
//! bilinear sample of the sRGB image, converted to linear [0, 1].

use std::path::{Path, PathBuf};

use image::RgbaImage;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use plf_core::glam::Vec3;
use plf_core::{SampleSet, SampleSetBuilder};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{IoError, Result};
use crate::ply::read_ply;

/// Depth tolerance of the splatted depth test, in point spacings.
pub const SPLAT_DEPTH_TOLERANCE: f32 = 3.0;

/// 8-bit sRGB to linear [0, 1].
pub fn srgb8_to_linear(v: u8) -> f32 {
    let s = f32::from(v) / 255.0;
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear [0, 1] (clamped) to 8-bit sRGB.
pub fn linear_to_srgb8(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

#[derive(Debug, Deserialize)]
struct FrameJson {
    file_path: String,
    transform_matrix: [[f32; 4]; 4],
}

#[derive(Debug, Deserialize)]
struct TransformsJson {
    camera_angle_x: Option<f32>,
    fl_x: Option<f32>,
    fl_y: Option<f32>,
    cx: Option<f32>,
    cy: Option<f32>,
    w: Option<u32>,
    h: Option<u32>,
    frames: Vec<FrameJson>,
}

/// A calibrated view: pinhole intrinsics, camera-to-world pose (OpenGL convention) and image.
#[derive(Debug, Clone)]
pub struct View {
    /// The image file.
    pub path: PathBuf,
    /// Centre of projection.
    pub position: Vec3,
    /// Camera +X, +Y and +Z (backward) axes in world coordinates.
    pub axes: [Vec3; 3],
    /// Focal lengths in pixels.
    pub focal: [f32; 2],
    /// Principal point in pixels.
    pub centre: [f32; 2],
    /// The image, RGBA.
    pub image: RgbaImage,
}

impl View {
    /// Continuous pixel coordinates (pixel centres at +0.5) and depth of a world point, or
    /// `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let d = p - self.position;
        let depth = -d.dot(self.axes[2]);
        if depth <= 0.0 {
            return None;
        }
        let x = self.centre[0] + self.focal[0] * d.dot(self.axes[0]) / depth;
        let y = self.centre[1] - self.focal[1] * d.dot(self.axes[1]) / depth;
        Some((x, y, depth))
    }

    /// Bilinear RGBA (linear RGB, alpha in [0, 1]) at continuous pixel coordinates.
    pub fn sample(&self, x: f32, y: f32) -> [f32; 4] {
        let (w, h) = (self.image.width() as i64, self.image.height() as i64);
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let px = |i: i64, j: i64| {
            let p = self
                .image
                .get_pixel(i.clamp(0, w - 1) as u32, j.clamp(0, h - 1) as u32)
                .0;
            [
                srgb8_to_linear(p[0]),
                srgb8_to_linear(p[1]),
                srgb8_to_linear(p[2]),
                f32::from(p[3]) / 255.0,
            ]
        };
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (
            px(x0, y0),
            px(x0 + 1, y0),
            px(x0, y0 + 1),
            px(x0 + 1, y0 + 1),
        );
        [0, 1, 2, 3].map(|k| {
            (a[k] * (1.0 - tx) + b[k] * tx) * (1.0 - ty) + (c[k] * (1.0 - tx) + d[k] * tx) * ty
        })
    }
}

/// How many (point, view) pairs each test removed.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct CaptureReport {
    /// Points.
    pub points: usize,
    /// Views.
    pub views: usize,
    /// Pairs considered.
    pub pairs: u64,
    /// Removed: the point faces away from the camera.
    pub facing: u64,
    /// Removed: the point projects outside the image (or behind the camera).
    pub frame: u64,
    /// Removed: the pixel is background (alpha < 0.5).
    pub alpha: u64,
    /// Removed: something nearer hides the point (mesh ray, or the splatted depth map).
    pub depth: u64,
    /// Samples kept.
    pub samples: u64,
    /// Whether the depth test used the mesh.
    pub mesh_depth: bool,
}

/// One view's kept samples (point, colour) and its removals (facing, frame, alpha, depth).
type ViewSamples = (Vec<(u32, [f32; 3])>, [u64; 4]);

/// A loaded dataset split.
#[derive(Debug)]
pub struct Dataset {
    /// Point positions.
    pub positions: Vec<Vec3>,
    /// Point normals.
    pub normals: Vec<Vec3>,
    /// The mesh, when the dataset has `mesh.ply`.
    pub mesh: Option<TriMesh>,
    /// The views of the split.
    pub views: Vec<View>,
}

fn find_image(dir: &Path, file_path: &str) -> PathBuf {
    let p = dir.join(file_path);
    if p.extension().is_some() && p.exists() {
        return p;
    }
    let with = dir.join(format!("{file_path}.png"));
    if with.exists() { with } else { p }
}

impl Dataset {
    /// Load `dir`'s points, mesh (if any) and the views of `split` (`train`, `val` or `test`).
    ///
    /// # Errors
    /// [`IoError`] naming the file: a missing or malformed `transforms_{split}.json`, points
    /// without normals, an unreadable image, or intrinsics that cannot be determined.
    pub fn load(dir: &Path, split: &str) -> Result<Self> {
        let points_path = dir.join("points.ply");
        let pts = read_ply(&points_path)?;
        let normals = pts.normals.ok_or_else(|| IoError::Missing {
            path: points_path.clone(),
            what: "vertex properties nx, ny, nz (normals); a capture needs them".into(),
        })?;
        let mesh_path = dir.join("mesh.ply");
        let mesh = if mesh_path.exists() {
            let m = read_ply(&mesh_path)?;
            Some(
                TriMesh::new(m.positions, m.faces)
                    .map_err(|e| IoError::format(&mesh_path, format!("unusable mesh: {e:?}")))?,
            )
        } else {
            None
        };
        let tpath = dir.join(format!("transforms_{split}.json"));
        let text = std::fs::read_to_string(&tpath).map_err(|e| IoError::io(&tpath, e))?;
        let t: TransformsJson =
            serde_json::from_str(&text).map_err(|e| IoError::format(&tpath, e.to_string()))?;
        let views = t
            .frames
            .par_iter()
            .enumerate()
            .map(|(i, f)| {
                let path = find_image(dir, &f.file_path);
                let image = image::open(&path)
                    .map_err(|e| IoError::format(&path, e.to_string()))?
                    .to_rgba8();
                let (w, h) = (
                    t.w.unwrap_or(image.width()) as f32,
                    t.h.unwrap_or(image.height()) as f32,
                );
                let fx = match (t.fl_x, t.camera_angle_x) {
                    (Some(f), _) => f,
                    (None, Some(a)) if a > 0.0 && a < std::f32::consts::PI => {
                        0.5 * w / (0.5 * a).tan()
                    }
                    _ => {
                        return Err(IoError::format(
                            &tpath,
                            format!("frame {i}: neither fl_x nor a valid camera_angle_x"),
                        ));
                    }
                };
                let m = f.transform_matrix;
                if m.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(IoError::format(
                        &tpath,
                        format!("frame {i}: transform_matrix is not finite"),
                    ));
                }
                let col = |j: usize| Vec3::new(m[0][j], m[1][j], m[2][j]);
                let axes = [col(0), col(1), col(2)].map(|a| a.normalize_or_zero());
                if axes.contains(&Vec3::ZERO) {
                    return Err(IoError::format(
                        &tpath,
                        format!("frame {i}: degenerate camera axes"),
                    ));
                }
                Ok(View {
                    path,
                    position: col(3),
                    axes,
                    focal: [fx, t.fl_y.unwrap_or(fx)],
                    centre: [t.cx.unwrap_or(0.5 * w), t.cy.unwrap_or(0.5 * h)],
                    image,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            positions: pts.positions,
            normals,
            mesh,
            views,
        })
    }

    /// Typical spacing between points: the diagonal of the bounding box over sqrt(points).
    fn spacing(&self) -> f32 {
        let (lo, hi) = self.positions.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        (hi - lo).length() / (self.positions.len().max(1) as f32).sqrt()
    }

    /// Depth map of view `v` splatted from the points that face it (discs of about the point
    /// spacing).
    fn splat_depth(&self, v: &View, spacing: f32) -> Vec<f32> {
        let (w, h) = (v.image.width() as i64, v.image.height() as i64);
        let mut z = vec![f32::INFINITY; (w * h) as usize];
        for (p, n) in self.positions.iter().zip(&self.normals) {
            if n.dot(v.position - *p) <= 0.0 {
                continue;
            }
            let Some((x, y, d)) = v.project(*p) else {
                continue;
            };
            let r = (0.6 * v.focal[0] * spacing / d).clamp(0.5, 16.0);
            let (x0, x1) = ((x - r).floor() as i64, (x + r).ceil() as i64);
            let (y0, y1) = ((y - r).floor() as i64, (y + r).ceil() as i64);
            for j in y0.max(0)..y1.min(h) {
                for i in x0.max(0)..x1.min(w) {
                    let k = (j * w + i) as usize;
                    if d < z[k] {
                        z[k] = d;
                    }
                }
            }
        }
        z
    }

    /// Samples of every point from every view of the split, the view of each sample, and the
    /// count each test removed. For large clouds, [`Dataset::capture_chunks`] holds one chunk
    /// of points' samples at a time instead.
    ///
    /// # Errors
    /// [`IoError::Data`] when the points are invalid (a zero normal, naming the point).
    pub fn capture(&self) -> Result<(SampleSet, Vec<u32>, CaptureReport)> {
        let mut chunks = self.capture_chunks(self.positions.len().max(1));
        let (set, cams) = match chunks.next() {
            Some(c) => c?,
            None => (SampleSet::default(), Vec::new()),
        };
        Ok((set, cams, chunks.report()))
    }

    /// The capture as an iterator of chunks of `chunk` consecutive points (the last may be
    /// shorter): each item is the chunk's samples (points indexed from 0 within the chunk) and
    /// the view of each sample. Memory holds one chunk's samples and, without a mesh, one depth
    /// map per view (computed once, from every point), never every point's times every view's.
    /// [`CaptureChunks::report`] sums the chunks read so far; the chunks, concatenated, equal
    /// [`Dataset::capture`]'s samples.
    ///
    /// # Panics
    /// When `chunk` is 0.
    pub fn capture_chunks(&self, chunk: usize) -> CaptureChunks<'_> {
        assert!(
            chunk > 0,
            "capture_chunks: the chunk size must be at least 1"
        );
        let spacing = self.spacing();
        let depth_maps = if self.mesh.is_none() {
            self.views
                .par_iter()
                .map(|v| self.splat_depth(v, spacing))
                .collect()
        } else {
            Vec::new()
        };
        CaptureChunks {
            dataset: self,
            chunk,
            next: 0,
            spacing,
            depth_maps,
            report: CaptureReport {
                views: self.views.len(),
                mesh_depth: self.mesh.is_some(),
                ..Default::default()
            },
        }
    }

    /// Capture points `range`: per view (in parallel) the tests, then regrouped per point.
    fn capture_range(
        &self,
        range: std::ops::Range<usize>,
        spacing: f32,
        depth_maps: &[Vec<f32>],
        r: &mut CaptureReport,
    ) -> Result<(SampleSet, Vec<u32>)> {
        let first = range.start;
        let per_view: Vec<ViewSamples> = self
            .views
            .par_iter()
            .enumerate()
            .map(|(vi, v)| {
                let mut kept = Vec::new();
                let mut removed = [0u64; 4];
                for (k, (p, n)) in self.positions[range.clone()]
                    .iter()
                    .zip(&self.normals[range.clone()])
                    .enumerate()
                {
                    let to_cam = v.position - *p;
                    if n.dot(to_cam) <= 0.0 {
                        removed[0] += 1;
                        continue;
                    }
                    let Some((x, y, d)) = v.project(*p) else {
                        removed[1] += 1;
                        continue;
                    };
                    if x < 0.0
                        || y < 0.0
                        || x >= v.image.width() as f32
                        || y >= v.image.height() as f32
                    {
                        removed[1] += 1;
                        continue;
                    }
                    let px = v.sample(x, y);
                    if px[3] < 0.5 {
                        removed[2] += 1;
                        continue;
                    }
                    let hidden = match &self.mesh {
                        Some(m) => {
                            let dist = to_cam.length();
                            let dir = -to_cam / dist;
                            let toi = m.cast_local_ray(&Ray::new(v.position, dir), dist, false);
                            toi.is_some_and(|t| t < dist - 1e-3 * spacing.max(1e-6) - 1e-4 * dist)
                        }
                        None => {
                            let k = (y as i64 * v.image.width() as i64 + x as i64) as usize;
                            // Neighbours on a surface seen obliquely lie nearer by up to a few
                            // spacings; anything nearer than that is another surface.
                            d > depth_maps[vi][k] + SPLAT_DEPTH_TOLERANCE * spacing
                        }
                    };
                    if hidden {
                        removed[3] += 1;
                        continue;
                    }
                    kept.push((k as u32, [px[0], px[1], px[2]]));
                }
                (kept, removed)
            })
            .collect();
        // Regroup per point, views in order.
        let n = range.len();
        let mut counts = vec![0usize; n];
        for (kept, _) in &per_view {
            for (p, _) in kept {
                counts[*p as usize] += 1;
            }
        }
        let mut per_point: Vec<Vec<(u32, [f32; 3])>> =
            counts.iter().map(|&c| Vec::with_capacity(c)).collect();
        for (vi, (kept, _)) in per_view.iter().enumerate() {
            for (p, c) in kept {
                per_point[*p as usize].push((vi as u32, *c));
            }
        }
        let mut b = SampleSetBuilder::new();
        let mut cams = Vec::new();
        for (k, list) in per_point.iter().enumerate() {
            let pi = first + k;
            b.push_point(self.positions[pi], self.normals[pi]);
            for (vi, c) in list {
                b.push_sample(self.views[*vi as usize].position - self.positions[pi], *c);
                cams.push(*vi);
            }
        }
        let set = b.build().map_err(|e| IoError::Data {
            path: "points.ply".into(),
            source: e.offset_points(first),
        })?;
        r.points += n;
        r.pairs += (n * self.views.len()) as u64;
        for (_, rm) in &per_view {
            r.facing += rm[0];
            r.frame += rm[1];
            r.alpha += rm[2];
            r.depth += rm[3];
        }
        r.samples += set.sample_count() as u64;
        Ok((set, cams))
    }
}

/// The iterator of [`Dataset::capture_chunks`].
pub struct CaptureChunks<'a> {
    dataset: &'a Dataset,
    chunk: usize,
    next: usize,
    spacing: f32,
    depth_maps: Vec<Vec<f32>>,
    report: CaptureReport,
}

impl CaptureChunks<'_> {
    /// The report of the chunks read so far (every point once the iterator is done).
    pub fn report(&self) -> CaptureReport {
        self.report.clone()
    }
}

impl Iterator for CaptureChunks<'_> {
    type Item = Result<(SampleSet, Vec<u32>)>;

    fn next(&mut self) -> Option<Self::Item> {
        let n = self.dataset.positions.len();
        if self.next >= n {
            return None;
        }
        let range = self.next..(self.next + self.chunk).min(n);
        self.next = range.end;
        Some(
            self.dataset
                .capture_range(range, self.spacing, &self.depth_maps, &mut self.report),
        )
    }
}
