//! Captures from calibrated photographs in the NeRF-synthetic layout (CONVENTIONS 9).
//!
//! A dataset folder holds `points.ply` (points with normals), optionally `mesh.ply` (exact
//! visibility), and `transforms_{train,val,test}.json`. Per point and camera: projection into
//! the image, a facing test, an alpha test (alpha < 0.5 is background), a depth test (a ray
//! against the mesh when there is one, else a depth map splatted from the points), and a
//! bilinear sample of the image. Colours are the image's display values (8-bit sRGB mapped to
//! [0, 1] with no linearisation, [`CAPTURE_ENCODING`]; CONVENTIONS 5): a caller that wants linear
//! light converts them with [`plf_color::ColorEncoding::convert`].

use std::path::{Path, PathBuf};

use image::RgbaImage;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use plf_color::display_from_u8;
use plf_core::glam::Vec3;
use plf_core::{SampleSet, SampleSetBuilder};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{IoError, Result};
use crate::ply::read_ply;

/// Depth tolerance of the splatted depth test, in point spacings.
pub const SPLAT_DEPTH_TOLERANCE: f32 = 3.0;

/// Depth tolerance of the mesh ray test, in point spacings: a surface hit this close to the
/// point, along the ray, is the point's own surface.
pub const MESH_DEPTH_TOLERANCE: f32 = 0.5;

/// Depth tolerance of [`orient_normals`]'s splatted test, in point spacings: tighter than the
/// capture's ([`SPLAT_DEPTH_TOLERANCE`]), so that the far side of a part thinner than a few
/// spacings (an ear, a handle) does not vote as seen.
pub const ORIENT_DEPTH_TOLERANCE: f32 = 1.0;

/// The encoding of every colour a capture yields: the display values of its images.
pub const CAPTURE_ENCODING: plf_color::ColorEncoding = plf_color::ColorEncoding::Display;

/// One frame of a transforms file.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct FrameJson {
    /// The image, relative to the dataset folder, with or without `.png`.
    pub file_path: String,
    /// Camera-to-world, OpenGL convention (row-major).
    pub transform_matrix: [[f32; 4]; 4],
}

/// A `transforms_{split}.json` (CONVENTIONS 9), read and validated by [`Transforms::read`]: the
/// same rules for capture and for every other command that takes cameras from such a file. The
/// dataset writer writes the same struct: one definition of the file.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct Transforms {
    /// Horizontal field of view, radians, in (0, pi) (needed unless `fl_x` is given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_angle_x: Option<f32>,
    /// Focal length in pixels along x (overrides `camera_angle_x`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_x: Option<f32>,
    /// Focal length in pixels along y (default `fl_x`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_y: Option<f32>,
    /// Principal point x, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f32>,
    /// Principal point y, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f32>,
    /// Image width, pixels (checked against every image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<u32>,
    /// Image height, pixels (checked against every image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<u32>,
    /// The views.
    pub frames: Vec<FrameJson>,
}

impl Transforms {
    /// Read and validate a transforms file: at least one frame; focal lengths finite and
    /// positive; `cx`, `cy` finite; `w`, `h` not 0; `camera_angle_x` in (0, pi) when there is
    /// no `fl_x`; every `transform_matrix` finite with non-degenerate axes.
    ///
    /// # Errors
    /// [`IoError`] naming the file and the frame or key at fault.
    pub fn read(path: &Path) -> Result<Self> {
        let text = crate::files::read_regular_text(path, crate::files::MAX_TEXT_BYTES)?;
        let t: Transforms =
            serde_json::from_str(&text).map_err(|e| IoError::format(path, e.to_string()))?;
        t.validate(path)?;
        Ok(t)
    }

    fn validate(&self, tpath: &Path) -> Result<()> {
        let t = self;
        if t.frames.is_empty() {
            return Err(IoError::format(
                tpath,
                "`frames` is empty: a split needs at least one calibrated view",
            ));
        }
        if !(positive_finite(t.fl_x) && positive_finite(t.fl_y)) {
            return Err(IoError::format(
                tpath,
                format!(
                    "fl_x = {:?}, fl_y = {:?}: focal lengths must be finite and > 0",
                    t.fl_x, t.fl_y
                ),
            ));
        }
        for (name, v) in [("cx", t.cx), ("cy", t.cy)] {
            if v.is_some_and(|x| !x.is_finite()) {
                return Err(IoError::format(
                    tpath,
                    format!("{name} = {v:?} is not finite"),
                ));
            }
        }
        for (name, v) in [("w", t.w), ("h", t.h)] {
            if v == Some(0) {
                return Err(IoError::format(
                    tpath,
                    format!("{name} = 0: an image needs pixels"),
                ));
            }
        }
        if t.fl_x.is_none() {
            match t.camera_angle_x {
                Some(a) if a.is_finite() && a > 0.0 && a < std::f32::consts::PI => {}
                a => {
                    return Err(IoError::format(
                        tpath,
                        format!(
                            "camera_angle_x = {a:?}: without fl_x it must be a horizontal field of view in (0, pi) radians"
                        ),
                    ));
                }
            }
        }
        for (i, f) in t.frames.iter().enumerate() {
            f.axes(i, tpath)?;
        }
        Ok(())
    }

    /// Horizontal field of view in radians for images `width` pixels wide: from `fl_x`, else
    /// `camera_angle_x`; `None` when the file gives neither ([`Transforms::read`] refuses such a
    /// file).
    pub fn fov_x(&self, width: u32) -> Option<f32> {
        match (self.fl_x, self.camera_angle_x) {
            (Some(f), _) => Some(2.0 * (0.5 * width as f32 / f).atan()),
            (None, a) => a,
        }
    }

    /// Focal lengths and principal point, pixels, of frame `i` for images `width` x `height`:
    /// `fl_x` (else from `camera_angle_x`), `fl_y` (else `fl_x`), `cx`, `cy` (else the centre).
    ///
    /// # Errors
    /// [`IoError::Format`] naming `tpath` and frame `i` when neither `fl_x` nor
    /// `camera_angle_x` is given.
    pub fn intrinsics(
        &self,
        i: usize,
        width: u32,
        height: u32,
        tpath: &Path,
    ) -> Result<([f32; 2], [f32; 2])> {
        let (w, h) = (width as f32, height as f32);
        let fx = match (self.fl_x, self.camera_angle_x) {
            (Some(f), _) => f,
            (None, Some(a)) => 0.5 * w / (0.5 * a).tan(),
            (None, None) => {
                return Err(IoError::format(
                    tpath,
                    format!("frame {i}: neither fl_x nor camera_angle_x"),
                ));
            }
        };
        Ok((
            [fx, self.fl_y.unwrap_or(fx)],
            [self.cx.unwrap_or(0.5 * w), self.cy.unwrap_or(0.5 * h)],
        ))
    }
}

impl FrameJson {
    /// Refuse a `file_path` that leaves the dataset folder (absolute, or through `..`) unless
    /// `options` allow it.
    fn check_inside(&self, i: usize, tpath: &Path, options: &CaptureOptions) -> Result<()> {
        if options.allow_outside || crate::manifest::stays_inside(Path::new(&self.file_path)) {
            return Ok(());
        }
        Err(IoError::format(
            tpath,
            format!(
                "frame {i}: file_path {:?} leaves the dataset folder (absolute or through ..); pass --allow-outside to read it anyway",
                self.file_path
            ),
        ))
    }

    /// Camera centre and unit axes (+X, +Y, +Z backward) of the frame.
    ///
    /// # Errors
    /// [`IoError::Format`] naming `tpath` and frame `i` for a non-finite matrix or a zero axis.
    pub fn axes(&self, i: usize, tpath: &Path) -> Result<(Vec3, [Vec3; 3])> {
        let m = self.transform_matrix;
        if m.iter().flatten().any(|x| !x.is_finite()) {
            return Err(IoError::format(
                tpath,
                format!("frame {i}: transform_matrix is not finite"),
            ));
        }
        let col = |j: usize| Vec3::new(m[0][j], m[1][j], m[2][j]);
        let axes = [col(0), col(1), col(2)].map(|a| a.normalize_or_zero());
        if axes.contains(&Vec3::ZERO) {
            return Err(IoError::format(
                tpath,
                format!("frame {i}: degenerate camera axes"),
            ));
        }
        Ok((col(3), axes))
    }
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

/// A calibrated camera without its image: pose, intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Centre of projection.
    pub position: Vec3,
    /// Camera +X, +Y and +Z (backward) axes in world coordinates.
    pub axes: [Vec3; 3],
    /// Focal lengths in pixels.
    pub focal: [f32; 2],
    /// Principal point in pixels.
    pub centre: [f32; 2],
    /// Image width and height, pixels.
    pub size: [u32; 2],
}

impl Pinhole {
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

    /// The pixel index (row-major) holding continuous pixel coordinates (x, y), or `None`
    /// outside the image.
    fn pixel_index(&self, x: f32, y: f32) -> Option<usize> {
        let [w, h] = self.size;
        (x >= 0.0 && y >= 0.0 && x < w as f32 && y < h as f32)
            .then(|| y as usize * w as usize + x as usize)
    }
}

impl View {
    /// The view's camera without its image.
    pub fn pinhole(&self) -> Pinhole {
        Pinhole {
            position: self.position,
            axes: self.axes,
            focal: self.focal,
            centre: self.centre,
            size: [self.image.width(), self.image.height()],
        }
    }

    /// Continuous pixel coordinates (pixel centres at +0.5) and depth of a world point, or
    /// `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        self.pinhole().project(p)
    }

    /// RGBA (display values and alpha, each in [0, 1]) of the pixel that holds continuous pixel
    /// coordinates (x, y) (clamped to the image).
    pub fn pixel(&self, x: f32, y: f32) -> [f32; 4] {
        let (w, h) = (self.image.width(), self.image.height());
        let (i, j) = (x.floor().max(0.0) as u32, y.floor().max(0.0) as u32);
        self.image
            .get_pixel(i.min(w - 1), j.min(h - 1))
            .0
            .map(display_from_u8)
    }

    /// Bilinear RGBA (display values and alpha, each in [0, 1]) at continuous pixel coordinates.
    /// Colour is interpolated weighted by alpha (straight alpha, as PNG stores it), so that
    /// transparent background pixels, whose colour means nothing, never bleed into the edge of
    /// the object; alpha itself is interpolated plainly.
    pub fn sample(&self, x: f32, y: f32) -> [f32; 4] {
        let (w, h) = (self.image.width() as i64, self.image.height() as i64);
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let mut acc = [0.0f32; 4];
        for (i, j, wgt) in [
            (x0, y0, (1.0 - tx) * (1.0 - ty)),
            (x0 + 1, y0, tx * (1.0 - ty)),
            (x0, y0 + 1, (1.0 - tx) * ty),
            (x0 + 1, y0 + 1, tx * ty),
        ] {
            let p = self
                .image
                .get_pixel(i.clamp(0, w - 1) as u32, j.clamp(0, h - 1) as u32)
                .0;
            let a = display_from_u8(p[3]);
            for k in 0..3 {
                acc[k] += wgt * a * display_from_u8(p[k]);
            }
            acc[3] += wgt * a;
        }
        if acc[3] > 0.0 {
            [acc[0] / acc[3], acc[1] / acc[3], acc[2] / acc[3], acc[3]]
        } else {
            [0.0; 4]
        }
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
    /// Points that no view kept a sample of.
    pub points_without_samples: u64,
}

impl CaptureReport {
    /// Warnings a user should see: more than [`UNSEEN_WARNING_SHARE`] of the points have no
    /// sample (their colour will be the fallback of an empty interpolant).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.points > 0
            && self.points_without_samples as f64 > UNSEEN_WARNING_SHARE * self.points as f64
        {
            w.push(format!(
                "{} of {} points ({:.0} %) were seen by no camera and get no colour: check the camera poses, intrinsics and image masks",
                self.points_without_samples,
                self.points,
                100.0 * self.points_without_samples as f64 / self.points as f64
            ));
        }
        w
    }

    /// The error for a capture that kept no sample at all.
    fn no_samples(&self, transforms: &Path) -> IoError {
        IoError::format(
            transforms,
            format!(
                "no point was seen by any camera ({} points x {} views: {} facing away, {} outside the frame, {} background, {} hidden): check the transform_matrix convention (camera-to-world, OpenGL: the camera looks down -Z) and camera_angle_x / fl_x",
                self.points, self.views, self.facing, self.frame, self.alpha, self.depth
            ),
        )
    }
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
    /// The transforms file the views came from (named in errors).
    pub transforms: PathBuf,
    /// How each colour is read from the images (training samples by default).
    pub sampling: Sampling,
    /// What [`CaptureOptions::orient_normals`] did, when it was asked for.
    pub orientation: Option<Orientation>,
}

/// How a capture reads a point's colour from an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampling {
    /// Samples to fit: the alpha-weighted bilinear sample at the projection (it averages a
    /// little of the pixels' noise), and with the alpha test (alpha < 0.5 is background).
    #[default]
    Training,
    /// Ground truth to score against: the pixel the point projects into, as the photograph
    /// has it (the convention of the reference figures: nearest pixel). With a mesh, the ray
    /// test alone decides visibility, as image-based evaluations do, so the alpha test is
    /// skipped; without one, the alpha test stays (the splatted depth map cannot tell an edge).
    GroundTruth,
}

/// The image a frame's `file_path` names in dataset folder `dir`: the path as given when it has
/// an extension and exists, else with `.png` added when that exists, else the path as given.
pub fn find_image(dir: &Path, file_path: &str) -> PathBuf {
    let p = dir.join(file_path);
    if p.extension().is_some() && p.exists() {
        return p;
    }
    let with = dir.join(format!("{file_path}.png"));
    if with.exists() { with } else { p }
}

/// The files a capture of the dataset `dir` may read: points, mesh, manifest, every
/// `transforms_*.json` and the images they name (as far as they can be read), so that a command
/// can refuse an output that would replace one of them.
pub fn dataset_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = ["points.ply", "mesh.ply", crate::manifest::MANIFEST_NAME]
        .iter()
        .map(|f| dir.join(f))
        .collect();
    for split in ["train", "val", "test"] {
        let t = dir.join(format!("transforms_{split}.json"));
        if let Ok(text) = crate::files::read_regular_text(&t, crate::files::MAX_TEXT_BYTES)
            && let Ok(tj) = serde_json::from_str::<Transforms>(&text)
        {
            files.extend(tj.frames.iter().map(|f| find_image(dir, &f.file_path)));
        }
        files.push(t);
    }
    files
}

/// How strictly a dataset is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureOptions {
    /// Refuse a dataset without a manifest ([`crate::manifest`]) or one whose files disagree
    /// with it (the default). Turn off for a hand-made dataset such as real photographs; image
    /// sizes are still checked against the transforms file.
    pub require_manifest: bool,
    /// Accept a `file_path` that leaves the dataset folder (absolute, or through `..`). Off by
    /// default: a transforms file should not make the program read files elsewhere.
    pub allow_outside: bool,
    /// Turn each point's normal toward the training cameras that see it
    /// ([`orient_normals`]): for points whose normals were estimated without a sign, or come
    /// from a mesh whose patches disagree. Off by default: the points' normals are used as
    /// given. Every split of a dataset is oriented by the same training cameras, so a
    /// capture and its held-out truth agree.
    pub orient_normals: bool,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            require_manifest: true,
            allow_outside: false,
            orient_normals: false,
        }
    }
}

/// Share of points without any sample above which capture warns.
pub const UNSEEN_WARNING_SHARE: f64 = 0.2;

fn positive_finite(v: Option<f32>) -> bool {
    v.is_none_or(|x| x.is_finite() && x > 0.0)
}

/// Decode an image that is a regular file (never a FIFO or a device), under the image crate's
/// default memory limits, as 8-bit RGBA.
///
/// # Errors
/// [`IoError`] naming the file when it is not a regular file or does not decode.
pub fn open_image(path: &Path) -> Result<RgbaImage> {
    let (file, _) = crate::files::open_regular(path)?;
    image::ImageReader::new(std::io::BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| IoError::io(path, e))?
        .decode()
        .map_err(|e| IoError::format(path, e.to_string()))
        .map(|i| i.to_rgba8())
}

impl Dataset {
    /// Load `dir`'s points, mesh (if any) and the views of `split` (`train`, `val` or `test`)
    /// with the default [`CaptureOptions`]: the manifest is required, and every `file_path`
    /// stays inside `dir`.
    ///
    /// # Errors
    /// As [`Dataset::load_with`].
    pub fn load(dir: &Path, split: &str) -> Result<Self> {
        Self::load_with(dir, split, &CaptureOptions::default())
    }

    /// Load `dir`'s points, mesh (if any) and the views of `split` (`train`, `val` or `test`).
    /// With [`CaptureOptions::orient_normals`], the normals are turned toward the training
    /// cameras ([`orient_normals`]; [`Dataset::orientation`] says how many turned): for another
    /// split, `transforms_train.json` is read too, and its images' headers when it gives no
    /// `w` and `h`.
    ///
    /// # Errors
    /// [`IoError`] naming the file: a missing or malformed `transforms_{split}.json` (or, when
    /// orienting another split, `transforms_train.json`), one with no frames, a `file_path` outside `dir` (unless allowed), a missing manifest or files that
    /// disagree with it (when required), points without normals, an unreadable image, an image
    /// whose size disagrees with `w` / `h`, or intrinsics that cannot be determined or are not
    /// finite and positive.
    pub fn load_with(dir: &Path, split: &str, options: &CaptureOptions) -> Result<Self> {
        let tpath = dir.join(format!("transforms_{split}.json"));
        let t = Transforms::read(&tpath)?;
        let mut images = Vec::with_capacity(t.frames.len().min(1 << 16));
        for (i, f) in t.frames.iter().enumerate() {
            f.check_inside(i, &tpath, options)?;
            images.push(find_image(dir, &f.file_path));
        }
        let points_path = dir.join("points.ply");
        let mesh_path = dir.join("mesh.ply");
        let has_mesh = mesh_path.exists();
        if options.require_manifest {
            let mut used = vec!["points.ply".to_owned(), format!("transforms_{split}.json")];
            if options.orient_normals && split != "train" {
                used.push("transforms_train.json".into());
            }
            if has_mesh {
                used.push("mesh.ply".into());
            }
            used.extend(
                images
                    .iter()
                    .filter_map(|p| p.strip_prefix(dir).ok().map(crate::manifest::normalise)),
            );
            crate::manifest::verify_manifest(dir, &used)?;
        }
        let pts = read_ply(&points_path)?;
        let mut normals = pts.normals.ok_or_else(|| IoError::Missing {
            path: points_path.clone(),
            what: "vertex properties nx, ny, nz (normals); a capture needs them".into(),
        })?;
        let mesh = if has_mesh {
            let m = read_ply(&mesh_path)?;
            Some(
                TriMesh::new(m.positions, m.faces)
                    .map_err(|e| IoError::format(&mesh_path, format!("unusable mesh: {e:?}")))?,
            )
        } else {
            None
        };
        let views = t
            .frames
            .par_iter()
            .zip(images)
            .enumerate()
            .map(|(i, (f, path))| {
                let image = open_image(&path)?;
                if t.w.is_some_and(|w| w != image.width())
                    || t.h.is_some_and(|h| h != image.height())
                {
                    return Err(IoError::format(
                        &path,
                        format!(
                            "frame {i}: the image is {}x{} but {} says w = {}, h = {}",
                            image.width(),
                            image.height(),
                            tpath.display(),
                            t.w.map_or("-".into(), |w| w.to_string()),
                            t.h.map_or("-".into(), |h| h.to_string())
                        ),
                    ));
                }
                let (focal, centre) = t.intrinsics(i, image.width(), image.height(), &tpath)?;
                let (position, axes) = f.axes(i, &tpath)?;
                Ok(View {
                    path,
                    position,
                    axes,
                    focal,
                    centre,
                    image,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let orientation = if options.orient_normals {
            // The training cameras decide for every split: with a mesh their centres are all
            // that is needed, without one their images' sizes (read from the headers) too.
            let cameras = if split == "train" {
                views.iter().map(View::pinhole).collect()
            } else {
                train_pinholes(dir, options)?
            };
            let o = orient_normals(&pts.positions, &mut normals, mesh.as_ref(), &cameras);
            Some(o)
        } else {
            None
        };
        Ok(Self {
            positions: pts.positions,
            normals,
            mesh,
            views,
            transforms: tpath,
            sampling: Sampling::Training,
            orientation,
        })
    }

    /// Typical spacing between points ([`plf_core::point_spacing`]).
    fn spacing(&self) -> f32 {
        plf_core::point_spacing(&self.positions)
    }

    /// Depth map of view `v` splatted from the points that face it ([`splat_depth`]).
    fn splat_depth(&self, v: &View, spacing: f32) -> Vec<f32> {
        splat_depth(&self.positions, Some(&self.normals), &v.pinhole(), spacing)
    }

    /// Samples of every point from every view of the split, the view of each sample, and the
    /// count each test removed. For large clouds, [`Dataset::capture_chunks`] holds one chunk
    /// of points' samples at a time instead.
    ///
    /// # Errors
    /// [`IoError::Data`] when the points are invalid (a zero normal, naming the point);
    /// [`IoError::Format`] naming the transforms file when no view kept any sample.
    pub fn capture(&self) -> Result<(SampleSet, Vec<u32>, CaptureReport)> {
        let mut chunks = self.capture_chunks(self.positions.len().max(1));
        let (set, cams) = match chunks.next() {
            Some(c) => c?,
            None => (SampleSet::default(), Vec::new()),
        };
        // The item after the last chunk is the error of a capture that kept nothing.
        if let Some(Err(e)) = chunks.next() {
            return Err(e);
        }
        Ok((set, cams, chunks.report()))
    }

    /// The capture as an iterator of chunks of `chunk` consecutive points (the last may be
    /// shorter): each item is the chunk's samples (points indexed from 0 within the chunk) and
    /// the view of each sample. Memory holds one chunk's samples and, without a mesh, one depth
    /// map per view (computed once, from every point), never every point's times every view's.
    /// [`CaptureChunks::report`] sums the chunks read so far; the chunks, concatenated, equal
    /// [`Dataset::capture`]'s samples. When no view kept any sample, one more item follows the
    /// last chunk: the error saying so.
    ///
    /// # Panics
    /// When `chunk` is 0.
    pub fn capture_chunks(&self, chunk: usize) -> CaptureChunks<'_> {
        self.capture_chunks_in(0..self.positions.len(), chunk)
    }

    /// As [`Dataset::capture_chunks`], for the points `range` only (a shard): the chunks,
    /// concatenated, equal the points `range` of the whole capture's (the depth maps of a
    /// dataset without a mesh still come from every point). The error for a capture without
    /// any sample is given only when `range` is every point: a shard may see none.
    ///
    /// # Panics
    /// When `chunk` is 0 or `range` passes the end of the points.
    pub fn capture_chunks_in(
        &self,
        range: std::ops::Range<usize>,
        chunk: usize,
    ) -> CaptureChunks<'_> {
        assert!(
            chunk > 0,
            "capture_chunks: the chunk size must be at least 1"
        );
        assert!(
            range.end <= self.positions.len(),
            "capture_chunks_in: {range:?} passes the end"
        );
        let whole = range == (0..self.positions.len());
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
            next: range.start,
            end: range.end,
            spacing,
            depth_maps,
            checked: !whole,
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
                    let px = match self.sampling {
                        Sampling::Training => v.sample(x, y),
                        Sampling::GroundTruth => v.pixel(x, y),
                    };
                    let alpha_test = self.sampling == Sampling::Training || self.mesh.is_none();
                    if alpha_test && px[3] < 0.5 {
                        removed[2] += 1;
                        continue;
                    }
                    let hidden = match &self.mesh {
                        Some(m) => mesh_hides(m, v.position, *p, spacing),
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
        r.points_without_samples += counts.iter().filter(|&&c| c == 0).count() as u64;
        Ok((set, cams))
    }
}

/// The iterator of [`Dataset::capture_chunks`].
pub struct CaptureChunks<'a> {
    dataset: &'a Dataset,
    chunk: usize,
    next: usize,
    end: usize,
    spacing: f32,
    depth_maps: Vec<Vec<f32>>,
    checked: bool,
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
        let n = self.end;
        if self.next >= n {
            if !self.checked {
                self.checked = true;
                if self.report.samples == 0 {
                    return Some(Err(self.report.no_samples(&self.dataset.transforms)));
                }
            }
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

/// Whether `mesh` hides point `p` from a camera at `eye`: a surface crosses the ray from the
/// camera to the point before it. A hit within [`MESH_DEPTH_TOLERANCE`] point spacings of the
/// point is the point's own surface (the points sample it at that spacing): rays that graze a
/// neighbouring triangle near a silhouette still see the point. A camera at the point is not
/// hidden from it.
fn mesh_hides(mesh: &TriMesh, eye: Vec3, p: Vec3, spacing: f32) -> bool {
    let dist = eye.distance(p);
    if dist <= 0.0 {
        return false;
    }
    let ray = Ray::new(eye, (p - eye) / dist);
    mesh.cast_local_ray(&ray, dist, false)
        .is_some_and(|t| t < dist - MESH_DEPTH_TOLERANCE * spacing.max(1e-6) - 1e-4 * dist)
}

/// Depth map of camera `cam` (row-major, `f32::INFINITY` where nothing lands) splatted from
/// the points (discs of about the point spacing `spacing`): with `normals`, only the points
/// that face the camera; without, every point.
fn splat_depth(
    positions: &[Vec3],
    normals: Option<&[Vec3]>,
    cam: &Pinhole,
    spacing: f32,
) -> Vec<f32> {
    let (w, h) = (i64::from(cam.size[0]), i64::from(cam.size[1]));
    let mut z = vec![f32::INFINITY; (w * h) as usize];
    for (k, p) in positions.iter().enumerate() {
        if normals.is_some_and(|n| n[k].dot(cam.position - *p) <= 0.0) {
            continue;
        }
        let Some((x, y, d)) = cam.project(*p) else {
            continue;
        };
        let r = (0.6 * cam.focal[0] * spacing / d).clamp(0.5, 16.0);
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

/// What [`orient_normals`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Orientation {
    /// Points.
    pub points: usize,
    /// Normals turned around: more of the cameras that see the point saw it from behind its
    /// normal than from in front.
    pub flipped: usize,
    /// Points no camera sees (their normals are kept as given).
    pub unseen: usize,
}

impl std::fmt::Display for Orientation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "turned {} of {} normals toward the training cameras that see their points ({} seen by none kept as given)",
            self.flipped, self.points, self.unseen
        )
    }
}

/// Turn each normal toward the cameras that see its point. A camera sees a point when nothing
/// hides it: with a mesh, no surface crosses the ray from the camera's centre to the point
/// before it (the capture's ray test, whatever the frame); without, the point is in the frame
/// and within [`ORIENT_DEPTH_TOLERANCE`] spacings of the depth map splatted from every point
/// (the capture's splatted test, made without normals and tighter). Each camera that sees a
/// point votes for the side of its tangent plane it stands on; a normal turns around when more
/// votes are behind it than in front. A surface seen from outside is seen only from the side
/// its outward normal points to, so the votes agree but for grazing cameras.
pub fn orient_normals(
    positions: &[Vec3],
    normals: &mut [Vec3],
    mesh: Option<&TriMesh>,
    cameras: &[Pinhole],
) -> Orientation {
    let n = positions.len();
    let spacing = plf_core::point_spacing(positions);
    let given: &[Vec3] = normals;
    // Votes per point: (in front of the normal, behind it).
    let votes = cameras
        .par_iter()
        .fold(
            || vec![(0u32, 0u32); n],
            |mut votes, cam| {
                let depth = mesh
                    .is_none()
                    .then(|| splat_depth(positions, None, cam, spacing));
                for (k, p) in positions.iter().enumerate() {
                    let to_cam = cam.position - *p;
                    let seen = match (mesh, &depth) {
                        (Some(m), _) => !mesh_hides(m, cam.position, *p, spacing),
                        (None, Some(z)) => cam.project(*p).is_some_and(|(x, y, d)| {
                            cam.pixel_index(x, y)
                                .is_some_and(|i| d <= z[i] + ORIENT_DEPTH_TOLERANCE * spacing)
                        }),
                        (None, None) => false,
                    };
                    if seen {
                        let side = given[k].dot(to_cam);
                        if side > 0.0 {
                            votes[k].0 += 1;
                        } else if side < 0.0 {
                            votes[k].1 += 1;
                        }
                    }
                }
                votes
            },
        )
        .reduce(
            || vec![(0u32, 0u32); n],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    x.0 += y.0;
                    x.1 += y.1;
                }
                a
            },
        );
    let mut o = Orientation {
        points: n,
        ..Orientation::default()
    };
    for (normal, (front, behind)) in normals.iter_mut().zip(votes) {
        if front == 0 && behind == 0 {
            o.unseen += 1;
        } else if behind > front {
            *normal = -*normal;
            o.flipped += 1;
        }
    }
    o
}

/// The training cameras of dataset `dir` without their images (sizes from `w` / `h`, else
/// from each image's header), for [`orient_normals`] when another split is loaded.
///
/// # Errors
/// As [`Dataset::load_with`] for `transforms_train.json` and its images' headers.
fn train_pinholes(dir: &Path, options: &CaptureOptions) -> Result<Vec<Pinhole>> {
    let tpath = dir.join("transforms_train.json");
    let t = Transforms::read(&tpath)?;
    t.frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            f.check_inside(i, &tpath, options)?;
            let size = match (t.w, t.h) {
                (Some(w), Some(h)) => [w, h],
                _ => {
                    let path = find_image(dir, &f.file_path);
                    let (file, _) = crate::files::open_regular(&path)?;
                    let (w, h) = image::ImageReader::new(std::io::BufReader::new(file))
                        .with_guessed_format()
                        .map_err(|e| IoError::io(&path, e))?
                        .into_dimensions()
                        .map_err(|e| IoError::format(&path, e.to_string()))?;
                    [w, h]
                }
            };
            let (focal, centre) = t.intrinsics(i, size[0], size[1], &tpath)?;
            let (position, axes) = f.axes(i, &tpath)?;
            Ok(Pinhole {
                position,
                axes,
                focal,
                centre,
                size,
            })
        })
        .collect()
}
