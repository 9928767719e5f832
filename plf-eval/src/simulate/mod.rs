//! The simulator: for each point and camera, the sample (direction, colour) when the point is
//! seen, computing the effects the scene lists and no others.
//!
//! It runs in stages, one per effect, each over every point in parallel (rayon) and timed on
//! its own; a stage whose effect is not listed does not run, so it makes zero evaluations. The
//! light terms that do not depend on the view (cone, falloff, shadows, ambient, diffuse) are
//! computed once per point and light; only visibility, occlusion and specular are per sample.
//! Colours are linear radiance ([`SIMULATION_ENCODING`]).

use std::time::Instant;

use indicatif::ProgressBar;
use plf_color::ColorEncoding;
use plf_core::SampleSet;
use plf_core::glam::Vec3;
use serde::Serialize;

mod kernel;

use kernel::simulate_range;

use crate::scene::{Effect, Scene};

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
    simulate_chunks_in(scene, 0..scene.len(), chunk, quiet)
}

/// As [`simulate_chunks`], for the points `range` only (a shard): the chunks, concatenated,
/// equal the points `range` of [`simulate_chunks`]'s, and errors name points in the whole
/// scene.
///
/// # Panics
/// When `chunk` is 0 or `range` passes the end of the scene's points.
pub fn simulate_chunks_in(
    scene: &Scene,
    range: std::ops::Range<usize>,
    chunk: usize,
    quiet: bool,
) -> SimulationChunks<'_> {
    assert!(
        chunk > 0,
        "simulate_chunks: the chunk size must be at least 1"
    );
    assert!(
        range.end <= scene.len(),
        "simulate_chunks_in: {range:?} passes the end"
    );
    let e = scene.effects;
    let stages = 3 + Effect::ALL.iter().filter(|x| e.has(**x)).count() as u64;
    SimulationChunks {
        scene,
        chunk,
        start: range.start,
        next: range.start,
        end: range.end,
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
        bar: crate::progress::bar("simulate", "steps", stages as usize * range.len(), quiet),
        t0: Instant::now(),
    }
}

/// The iterator of [`simulate_chunks`].
pub struct SimulationChunks<'a> {
    scene: &'a Scene,
    chunk: usize,
    start: usize,
    next: usize,
    end: usize,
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
        let n = self.next - self.start;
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
        let n = self.end;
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
