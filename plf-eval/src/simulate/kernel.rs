//! One chunk of points simulated: the stages, one per listed effect, and the held-out truth.

use std::time::Instant;

use indicatif::ProgressBar;
use plf_core::SampleSetBuilder;
use plf_core::glam::{Quat, Vec3};
use rayon::prelude::*;

use super::{Counts, EffectStat, HeldOut, SimulationChunk};
use crate::scene::{Effect, Scene, SplitMix64, blinn_phong, fibonacci};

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

/// Simulate points `range` of the scene, adding to the effect statistics and the counts.
pub(super) fn simulate_range(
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
