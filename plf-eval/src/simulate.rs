//! The simulator: for each point and camera, the sample (direction, colour) when the point is
//! seen, computing the effects the scene lists and no others.
//!
//! It runs in stages, one per effect, each over every point in parallel (rayon) and timed on
//! its own; a stage whose effect is not listed does not run, so it makes zero evaluations. The
//! light terms that do not depend on the view (cone, falloff, shadows, ambient, diffuse) are
//! computed once per point and light; only visibility, occlusion and specular are per sample.
//! Colours are linear radiance ([`SIMULATION_ENCODING`]).

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use plf_color::ColorEncoding;
use plf_core::glam::{Quat, Vec3};
use plf_core::{SampleSet, SampleSetBuilder};
use rayon::prelude::*;
use serde::Serialize;

use crate::scene::{Effect, Scene, SplitMix64, blinn_phong, fibonacci};

/// Evaluations and time of one effect's stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EffectStat {
    /// The effect.
    pub effect: Effect,
    /// Whether the scene lists it.
    pub listed: bool,
    /// Evaluations made (zero when not listed).
    pub evaluations: u64,
    /// Wall time of the stage, seconds.
    pub seconds: f64,
}

/// What a simulation did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationReport {
    /// Scene name.
    pub scene: String,
    /// Points.
    pub points: usize,
    /// Training cameras.
    pub cameras: usize,
    /// (point, camera) pairs considered.
    pub pairs: u64,
    /// Pairs where the point faces away from the camera (z <= 0: never a sample).
    pub back_facing: u64,
    /// Pairs where the point projects outside the image.
    pub out_of_frame: u64,
    /// Pairs removed by `occlusion`.
    pub occluded: u64,
    /// Samples kept.
    pub samples: u64,
    /// Points that no camera sampled.
    pub points_without_samples: u64,
    /// Held-out directions with ground truth, over all points.
    pub heldout_directions: u64,
    /// Per effect, in [`Effect::ALL`] order.
    pub effects: Vec<EffectStat>,
    /// Wall time of the whole simulation, seconds.
    pub seconds: f64,
    /// Warnings about effects the scene probably needs but does not list, and about points no
    /// camera sees (above [`plf_io::capture::UNSEEN_WARNING_SHARE`] of them).
    pub warnings: Vec<String>,
}

impl SimulationReport {
    /// The stat of one effect.
    pub fn effect(&self, e: Effect) -> &EffectStat {
        &self.effects[Effect::ALL.iter().position(|x| *x == e).unwrap_or(0)]
    }

    /// A Markdown table of the per-effect counts and times.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "scene `{}`: {} points, {} cameras, {} samples ({} back-facing, {} out of frame, {} occluded), {} held-out directions, {:.3} s\n\n",
            self.scene,
            self.points,
            self.cameras,
            self.samples,
            self.back_facing,
            self.out_of_frame,
            self.occluded,
            self.heldout_directions,
            self.seconds
        );
        s.push_str("| effect | listed | evaluations | seconds |\n|---|---|---:|---:|\n");
        for e in &self.effects {
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} |\n",
                e.effect.name(),
                if e.listed { "yes" } else { "no" },
                e.evaluations,
                e.seconds
            ));
        }
        s
    }
}

/// Ground truth at held-out directions: per point, directions where it is seen (distinct from the
/// cameras) and the exact colour toward each.
#[derive(Debug, Clone, Default)]
pub struct HeldOut {
    /// Start of each point's directions (points + 1 entries).
    pub offsets: Vec<usize>,
    /// Unit world directions (point to eye).
    pub directions: Vec<Vec3>,
    /// Exact colours.
    pub values: Vec<[f32; 3]>,
    /// Per direction, the held-out view it was seen from, when the ground truth comes from
    /// views (a dataset's test split); empty for the simulator's per-point directions.
    pub views: Vec<u32>,
}

/// The encoding of every colour the simulator computes: linear radiance. A scene becomes
/// display values through the sRGB encoding exactly where its images would be written
/// ([`crate::dataset::radiance_to_u8`]); [`Simulation::into_encoding`] applies the same
/// encoding (without the 8-bit rounding), so that a scene encoded directly and its written
/// dataset agree.
pub const SIMULATION_ENCODING: ColorEncoding = ColorEncoding::Linear;

impl HeldOut {
    /// The same ground truth with every colour converted from `from` to `to`.
    pub fn into_encoding(mut self, from: ColorEncoding, to: ColorEncoding) -> Self {
        for v in &mut self.values {
            *v = from.convert(to, *v);
        }
        self
    }

    /// The held-out directions and colours of point `p`.
    pub fn point(&self, p: usize) -> (&[Vec3], &[[f32; 3]]) {
        let r = self.offsets[p]..self.offsets[p + 1];
        (&self.directions[r.clone()], &self.values[r])
    }

    /// The held-out views of point `p`'s directions (empty when not grouped in views).
    pub fn point_views(&self, p: usize) -> &[u32] {
        if self.views.is_empty() {
            &[]
        } else {
            &self.views[self.offsets[p]..self.offsets[p + 1]]
        }
    }

    /// The number of held-out views (0 when not grouped in views).
    pub fn view_count(&self) -> usize {
        self.views.iter().max().map_or(0, |&v| v as usize + 1)
    }
}

/// The result of a simulation.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// Samples at the training cameras.
    pub samples: SampleSet,
    /// Per point, the training cameras that saw it (parallel to the samples).
    pub sample_cameras: Vec<u32>,
    /// Ground truth at held-out directions.
    pub heldout: HeldOut,
    /// What was done.
    pub report: SimulationReport,
}

impl Simulation {
    /// The samples and ground truth in `encoding` (they are computed in
    /// [`SIMULATION_ENCODING`]).
    ///
    /// # Errors
    /// Cannot fail for the encodings of this crate (the conversion keeps values finite and in
    /// range); the error of [`SampleSet::map_values`] is passed on.
    pub fn into_encoding(self, encoding: ColorEncoding) -> plf_core::Result<Self> {
        let from = SIMULATION_ENCODING;
        Ok(Self {
            samples: self.samples.map_values(|v| from.convert(encoding, v))?,
            heldout: self.heldout.into_encoding(from, encoding),
            ..self
        })
    }
}

#[derive(Clone, Copy)]
struct LightTerm {
    dir: Vec3,
    dist: f32,
    weight: Vec3,
    ndl: f32,
}

#[derive(Default)]
struct PointWork {
    lights: Vec<LightTerm>,
    base: Vec3,
    cams: Vec<u32>,
    values: Vec<Vec3>,
}

/// Warnings for effects a scene's geometry and lights call for but it does not list.
pub fn warnings(scene: &Scene) -> Vec<String> {
    let mut w = Vec::new();
    let name = &scene.file.name;
    if !scene.convex && !scene.effects.has(Effect::Occlusion) {
        w.push(format!("scene `{name}`: the geometry is not convex but `occlusion` is not listed; samples hidden from a camera will be used as if seen"));
    }
    if !scene.convex && !scene.lights.is_empty() && !scene.effects.has(Effect::Shadows) {
        w.push(format!("scene `{name}`: the geometry can shadow its lights but `shadows` is not listed; shadowed points will be lit"));
    }
    if scene.lights.iter().any(|l| l.is_spot()) && !scene.effects.has(Effect::SpotCone) {
        w.push(format!(
            "scene `{name}`: spot lights shine in every direction because `spot_cone` is not listed"
        ));
    }
    if !scene.lights.is_empty()
        && !scene.effects.has(Effect::Diffuse)
        && !scene.effects.has(Effect::Specular)
    {
        w.push(format!("scene `{name}`: lights are given but neither `diffuse` nor `specular` is listed; they light nothing"));
    }
    w
}

fn progress(len: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    // Draws on stderr only when it is a terminal; hidden when piped.
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Run the simulation of a scene, every point at once. `quiet` hides the progress bar (it is
/// hidden anyway when stderr is not a terminal). For large scenes, [`simulate_chunks`] holds
/// one chunk of points' samples at a time instead.
///
/// # Errors
/// [`plf_core::Error`] naming the point and sample when a computed colour is not finite (for
/// example, a light intensity that overflows `f32`).
pub fn simulate(scene: &Scene, quiet: bool) -> plf_core::Result<Simulation> {
    let mut chunks = simulate_chunks(scene, scene.len().max(1), quiet);
    let chunk = match chunks.next() {
        Some(c) => c?,
        None => SimulationChunk::empty(),
    };
    Ok(Simulation {
        samples: chunk.samples,
        sample_cameras: chunk.sample_cameras,
        heldout: chunk.heldout,
        report: chunks.report(),
    })
}

/// The simulation of one chunk of consecutive points.
#[derive(Debug, Clone)]
pub struct SimulationChunk {
    /// Index of the chunk's first point in the scene.
    pub first: usize,
    /// Samples of the chunk's points (indexed from 0 within the chunk).
    pub samples: SampleSet,
    /// Per sample, the training camera that took it.
    pub sample_cameras: Vec<u32>,
    /// Ground truth at held-out directions of the chunk's points.
    pub heldout: HeldOut,
}

impl SimulationChunk {
    fn empty() -> Self {
        Self {
            first: 0,
            samples: SampleSet::default(),
            sample_cameras: Vec::new(),
            heldout: HeldOut {
                offsets: vec![0],
                ..HeldOut::default()
            },
        }
    }
}

/// The simulation of a scene as an iterator of chunks of `chunk` consecutive points (the last
/// may be shorter), so that memory holds one chunk's samples, not every point's times every
/// camera's. Chunks are computed when the iterator is advanced; [`SimulationChunks::report`]
/// sums the chunks computed so far. The samples of the chunks, concatenated, equal
/// [`simulate`]'s.
///
/// # Panics
/// When `chunk` is 0.
pub fn simulate_chunks(scene: &Scene, chunk: usize, quiet: bool) -> SimulationChunks<'_> {
    assert!(
        chunk > 0,
        "simulate_chunks: the chunk size must be at least 1"
    );
    let e = scene.effects;
    let stages = 3 + Effect::ALL.iter().filter(|x| e.has(**x)).count() as u64;
    SimulationChunks {
        scene,
        chunk,
        next: 0,
        stats: Effect::ALL
            .iter()
            .map(|&effect| EffectStat {
                effect,
                listed: e.has(effect),
                evaluations: 0,
                seconds: 0.0,
            })
            .collect(),
        counts: Counts::default(),
        bar: progress(stages * scene.len() as u64, quiet),
        t0: Instant::now(),
    }
}

/// The iterator of [`simulate_chunks`].
pub struct SimulationChunks<'a> {
    scene: &'a Scene,
    chunk: usize,
    next: usize,
    stats: Vec<EffectStat>,
    counts: Counts,
    bar: ProgressBar,
    t0: Instant,
}

#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    back_facing: u64,
    out_of_frame: u64,
    occluded: u64,
    samples: u64,
    unseen: u64,
    heldout: u64,
}

impl SimulationChunks<'_> {
    /// The report of the chunks computed so far (all of them once the iterator is done).
    pub fn report(&self) -> SimulationReport {
        let scene = self.scene;
        let n = self.next;
        SimulationReport {
            scene: scene.file.name.clone(),
            points: n,
            cameras: scene.cameras.len(),
            pairs: (n * scene.cameras.len()) as u64,
            back_facing: self.counts.back_facing,
            out_of_frame: self.counts.out_of_frame,
            occluded: self.counts.occluded,
            samples: self.counts.samples,
            points_without_samples: self.counts.unseen,
            heldout_directions: self.counts.heldout,
            effects: self.stats.clone(),
            seconds: self.t0.elapsed().as_secs_f64(),
            warnings: {
                let mut w = warnings(scene);
                if n > 0
                    && self.counts.unseen as f64 > plf_io::capture::UNSEEN_WARNING_SHARE * n as f64
                {
                    w.push(format!(
                        "scene `{}`: {} of {n} points ({:.0} %) are seen by no camera and get no colour: check the camera layout, distance and field of view",
                        scene.file.name,
                        self.counts.unseen,
                        100.0 * self.counts.unseen as f64 / n as f64
                    ));
                }
                w
            },
        }
    }
}

impl Iterator for SimulationChunks<'_> {
    type Item = plf_core::Result<SimulationChunk>;

    fn next(&mut self) -> Option<Self::Item> {
        let n = self.scene.len();
        if self.next >= n {
            self.bar.finish_and_clear();
            return None;
        }
        let range = self.next..(self.next + self.chunk).min(n);
        self.next = range.end;
        let first = range.start;
        let out = simulate_range(
            self.scene,
            range,
            &mut self.stats,
            &mut self.counts,
            &self.bar,
        )
        .map_err(|e| e.offset_points(first));
        if self.next >= n {
            self.bar.finish_and_clear();
        }
        Some(out)
    }
}

/// Simulate points `range` of the scene, adding to the effect statistics and the counts.
fn simulate_range(
    scene: &Scene,
    range: std::ops::Range<usize>,
    stats: &mut Vec<EffectStat>,
    counts: &mut Counts,
    bar: &ProgressBar,
) -> plf_core::Result<SimulationChunk> {
    let first = range.start;
    let e = scene.effects;
    let mat = *scene.material();
    let albedo = Vec3::from_array(mat.albedo);
    let spec = Vec3::from_array(mat.specular);
    let mut work: Vec<PointWork> = range.clone().map(|_| PointWork::default()).collect();

    // A stage: run `f` on every point in parallel, sum its evaluation counts, time it.
    let stage = |stats: &mut Vec<EffectStat>,
                 effect: Option<Effect>,
                 label: &str,
                 work: &mut Vec<PointWork>,
                 f: &(dyn Fn(usize, &mut PointWork) -> u64 + Sync)| {
        if let Some(eff) = effect
            && !e.has(eff)
        {
            return;
        }
        bar.set_message(label.to_owned());
        let t = Instant::now();
        let count: u64 = work
            .par_iter_mut()
            .enumerate()
            .map(|(k, w)| {
                let c = f(first + k, w);
                bar.inc(1);
                c
            })
            .sum();
        if let Some(eff) = effect {
            let s = &mut stats[Effect::ALL.iter().position(|x| *x == eff).unwrap_or(0)];
            s.evaluations += count;
            s.seconds += t.elapsed().as_secs_f64();
        }
    };

    // Light geometry (not an effect): direction, distance, intensity, n . l.
    stage(stats, None, "lights", &mut work, &|p, w| {
        let (pos, nrm) = (scene.positions[p], scene.normals[p]);
        w.lights = scene
            .lights
            .iter()
            .map(|l| {
                let s = l.sample(pos);
                LightTerm {
                    dir: s.dir,
                    dist: s.dist,
                    weight: s.intensity,
                    ndl: nrm.dot(s.dir),
                }
            })
            .collect();
        0
    });
    stage(
        stats,
        Some(Effect::SpotCone),
        "spot_cone",
        &mut work,
        &|p, w| {
            let mut c = 0;
            for (t, l) in w.lights.iter_mut().zip(&scene.lights) {
                if l.is_spot() {
                    t.weight *= l.cone_factor(scene.positions[p]);
                    c += 1;
                }
            }
            c
        },
    );
    stage(
        stats,
        Some(Effect::DistanceFalloff),
        "falloff",
        &mut work,
        &|_, w| {
            let mut c = 0;
            for (t, l) in w.lights.iter_mut().zip(&scene.lights) {
                if l.has_distance() {
                    t.weight /= (t.dist * t.dist).max(f32::MIN_POSITIVE);
                    c += 1;
                }
            }
            c
        },
    );
    stage(
        stats,
        Some(Effect::Shadows),
        "shadows",
        &mut work,
        &|p, w| {
            let mut c = 0;
            for t in &mut w.lights {
                if t.ndl > 0.0 && t.weight != Vec3::ZERO {
                    c += 1;
                    if !scene.visible_along(
                        scene.positions[p],
                        scene.offset_normals[p],
                        t.dir,
                        t.dist,
                    ) {
                        t.weight = Vec3::ZERO;
                    }
                }
            }
            c
        },
    );
    stage(
        stats,
        Some(Effect::Ambient),
        "ambient",
        &mut work,
        &|_, w| {
            w.base += albedo * Vec3::from_array(scene.file.ambient);
            1
        },
    );
    stage(
        stats,
        Some(Effect::Diffuse),
        "diffuse",
        &mut work,
        &|_, w| {
            let mut c = 0;
            for t in &w.lights {
                if t.ndl > 0.0 {
                    w.base += albedo * t.weight * t.ndl;
                    c += 1;
                }
            }
            c
        },
    );
    // Visibility (always): facing and in frame. Back-facing is never a sample.
    let back = std::sync::atomic::AtomicU64::new(0);
    let out = std::sync::atomic::AtomicU64::new(0);
    stage(stats, None, "visibility", &mut work, &|p, w| {
        let (pos, nrm) = (scene.positions[p], scene.normals[p]);
        let (mut b, mut o) = (0, 0);
        w.cams = (0..scene.cameras.len() as u32)
            .filter(|&c| {
                let cam = &scene.cameras[c as usize];
                let d = cam.position - pos;
                if d.length_squared() == 0.0
                    || nrm.dot(d) <= 0.0
                    || scene.offset_normals[p].dot(d) <= 0.0
                {
                    b += 1;
                    return false;
                }
                if !cam.sees_in_frame(pos) {
                    o += 1;
                    return false;
                }
                true
            })
            .collect();
        back.fetch_add(b, std::sync::atomic::Ordering::Relaxed);
        out.fetch_add(o, std::sync::atomic::Ordering::Relaxed);
        0
    });
    let before_occlusion: u64 = work.iter().map(|w| w.cams.len() as u64).sum();
    stage(
        stats,
        Some(Effect::Occlusion),
        "occlusion",
        &mut work,
        &|p, w| {
            let (pos, off) = (scene.positions[p], scene.offset_normals[p]);
            let c = w.cams.len() as u64;
            w.cams.retain(|&ci| {
                let d = scene.cameras[ci as usize].position - pos;
                let len = d.length();
                scene.visible_along(pos, off, d / len, len)
            });
            c
        },
    );
    let occluded = before_occlusion - work.iter().map(|w| w.cams.len() as u64).sum::<u64>();
    stage(stats, None, "values", &mut work, &|_, w| {
        w.values = vec![w.base; w.cams.len()];
        0
    });
    stage(
        stats,
        Some(Effect::Specular),
        "specular",
        &mut work,
        &|p, w| {
            let (pos, nrm) = (scene.positions[p], scene.normals[p]);
            let mut c = 0;
            for (v, &ci) in w.values.iter_mut().zip(&w.cams) {
                let view = (scene.cameras[ci as usize].position - pos).normalize();
                for t in &w.lights {
                    if t.ndl > 0.0 {
                        *v += spec * t.weight * blinn_phong(nrm, t.dir, view, mat.exponent);
                        c += 1;
                    }
                }
            }
            c
        },
    );
    let mut b = SampleSetBuilder::new();
    let mut sample_cameras = Vec::new();
    for (k, w) in work.iter().enumerate() {
        let p = first + k;
        b.push_point(scene.positions[p], scene.normals[p]);
        for (v, &ci) in w.values.iter().zip(&w.cams) {
            b.push_sample(
                scene.cameras[ci as usize].position - scene.positions[p],
                v.to_array(),
            );
            sample_cameras.push(ci);
        }
    }
    drop(work);
    let samples = b.build()?;
    let heldout = heldout(scene, range);
    counts.back_facing += back.into_inner();
    counts.out_of_frame += out.into_inner();
    counts.occluded += occluded;
    counts.samples += samples.sample_count() as u64;
    counts.unseen += (0..samples.point_count())
        .filter(|&p| samples.point_samples(p).0.is_empty())
        .count() as u64;
    counts.heldout += heldout.directions.len() as u64;
    Ok(SimulationChunk {
        first,
        samples,
        sample_cameras,
        heldout,
    })
}

/// A deterministic random rotation per point (Shoemake's uniform quaternion).
fn point_rotation(seed: u64, p: usize) -> Quat {
    let mut r = SplitMix64::new(seed ^ (p as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xA11CE);
    let (u1, u2, u3) = (r.next_f64(), r.next_f64(), r.next_f64());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(
        (a * (tau * u2).sin()) as f32,
        (a * (tau * u2).cos()) as f32,
        (b * (tau * u3).sin()) as f32,
        (b * (tau * u3).cos()) as f32,
    )
    .normalize()
}

/// Held-out directions: per point, a randomly rotated Fibonacci set, keeping directions where
/// the point is seen (facing, not grazing, and unoccluded when `occlusion` is listed).
fn heldout(scene: &Scene, range: std::ops::Range<usize>) -> HeldOut {
    let k = scene.file.heldout.directions;
    let base = fibonacci(4 * k.max(1), false);
    let far = scene.file.cameras.distance * 4.0;
    let per_point: Vec<(Vec<Vec3>, Vec<[f32; 3]>)> = range
        .into_par_iter()
        .map(|p| {
            let (pos, nrm, off) = (
                scene.positions[p],
                scene.normals[p],
                scene.offset_normals[p],
            );
            let q = point_rotation(scene.file.seed, p);
            let mut dirs = Vec::with_capacity(k);
            for d in &base {
                if dirs.len() == k {
                    break;
                }
                let d = q * *d;
                if nrm.dot(d) < 0.05 || off.dot(d) <= 0.0 {
                    continue;
                }
                if scene.effects.has(Effect::Occlusion) && !scene.visible_along(pos, off, d, far) {
                    continue;
                }
                dirs.push(d);
            }
            let vals = dirs
                .iter()
                .map(|d| scene.radiance(pos, nrm, off, *d))
                .collect();
            (dirs, vals)
        })
        .collect();
    let mut h = HeldOut {
        offsets: vec![0],
        ..HeldOut::default()
    };
    for (d, v) in per_point {
        h.directions.extend(d);
        h.values.extend(v);
        h.offsets.push(h.directions.len());
    }
    h
}
