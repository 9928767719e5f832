//! The simulator: effect gating, consistency with the radiance function, determinism, the
//! sphere's analytic sample count, Blinn-Phong by hand, and scene-file errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::scenes_dir;

use std::path::Path;

use plf_core::glam::Vec3;
use plf_eval::scene::{Effect, Scene, SceneFile, blinn_phong};
use plf_eval::simulate::simulate;

/// A reference scene with fewer points and cameras, and optionally other effects.
fn small(name: &str, points: usize, cameras: usize, effects: Option<&[Effect]>) -> Scene {
    common::reduced(name, points, cameras, |f| {
        if let Some(e) = effects {
            f.effects = e.to_vec();
        }
    })
}

#[test]
fn unlisted_effects_make_zero_evaluations_on_the_sphere() {
    let s = small("sphere", 600, 48, None);
    let sim = simulate(&s, true).unwrap();
    for e in [Effect::Occlusion, Effect::Shadows] {
        let st = sim.report.effect(e);
        assert!(!st.listed);
        assert_eq!(st.evaluations, 0, "{e:?}");
    }
    for e in [
        Effect::Ambient,
        Effect::Diffuse,
        Effect::Specular,
        Effect::SpotCone,
        Effect::DistanceFalloff,
    ] {
        assert!(sim.report.effect(e).evaluations > 0, "{e:?}");
    }
    assert!(sim.report.warnings.is_empty(), "{:?}", sim.report.warnings);
    // The bunny lists both, and they run.
    let b = small("bunny", 800, 24, None);
    let sim = simulate(&b, true).unwrap();
    assert!(sim.report.effect(Effect::Occlusion).evaluations > 0);
    assert!(sim.report.effect(Effect::Shadows).evaluations > 0);
}

#[test]
fn sample_values_are_the_radiance_function() {
    for name in ["sphere", "bunny"] {
        let s = small(name, 300, 24, None);
        let sim = simulate(&s, true).unwrap();
        let mut k = 0;
        for p in 0..s.len() {
            let (dirs, vals) = sim.samples.point_samples(p);
            for (d, v) in dirs.iter().zip(vals) {
                let want = s.radiance(s.positions[p], s.normals[p], s.offset_normals[p], *d);
                for c in 0..3 {
                    assert!(
                        (v[c] - want[c]).abs() <= 1e-5 * want[c].abs().max(1.0),
                        "{name} point {p}: {v:?} vs {want:?}"
                    );
                }
                k += 1;
            }
        }
        assert!(k > 0);
    }
}

#[test]
fn shadows_change_only_points_some_light_cannot_see() {
    let all = [
        Effect::Ambient,
        Effect::Diffuse,
        Effect::Specular,
        Effect::SpotCone,
        Effect::DistanceFalloff,
        Effect::Occlusion,
    ];
    let with: Vec<Effect> = all.iter().copied().chain([Effect::Shadows]).collect();
    let a = small("bunny", 1500, 24, Some(&all));
    let b = small("bunny", 1500, 24, Some(&with));
    let (sa, sb) = (simulate(&a, true).unwrap(), simulate(&b, true).unwrap());
    assert_eq!(
        sa.samples.sample_count(),
        sb.samples.sample_count(),
        "shadows do not change visibility"
    );
    let (mut changed, mut shadowed) = (0, 0);
    for p in 0..a.len() {
        let blocked = a.lights.iter().any(|l| {
            let ls = l.sample(a.positions[p]);
            a.normals[p].dot(ls.dir) > 0.0
                && !a.visible_along(a.positions[p], a.offset_normals[p], ls.dir, ls.dist)
        });
        let (va, vb) = (sa.samples.point_samples(p).1, sb.samples.point_samples(p).1);
        let differs = va != vb;
        if differs {
            changed += 1;
            assert!(blocked, "point {p} changed but every light sees it");
        }
        shadowed += usize::from(blocked);
    }
    assert!(
        changed > 0 && shadowed > 0,
        "the bunny shadows itself ({changed} changed, {shadowed} shadowed)"
    );
}

#[test]
fn occlusion_removes_only_hidden_samples() {
    let base = [Effect::Ambient, Effect::Diffuse, Effect::Specular];
    let with: Vec<Effect> = base.iter().copied().chain([Effect::Occlusion]).collect();
    let a = small("cup", 1200, 48, Some(&base));
    let b = small("cup", 1200, 48, Some(&with));
    let (sa, sb) = (simulate(&a, true).unwrap(), simulate(&b, true).unwrap());
    assert!(sb.samples.sample_count() < sa.samples.sample_count());
    assert!(
        sa.report.warnings.iter().any(|w| w.contains("occlusion")),
        "non-convex without occlusion warns"
    );
    let mut ka = 0;
    let mut kb = 0;
    for p in 0..a.len() {
        let ca = &sa.sample_cameras[ka..ka + sa.samples.point_samples(p).0.len()];
        let cb = &sb.sample_cameras[kb..kb + sb.samples.point_samples(p).0.len()];
        ka += ca.len();
        kb += cb.len();
        for &c in ca {
            let d = a.cameras[c as usize].position - a.positions[p];
            let seen = a.visible_along(
                a.positions[p],
                a.offset_normals[p],
                d.normalize(),
                d.length(),
            );
            assert_eq!(cb.contains(&c), seen, "point {p} camera {c}");
        }
        assert!(cb.iter().all(|c| ca.contains(c)), "occlusion only removes");
    }
}

#[test]
fn sphere_sample_count_is_the_analytic_count_of_facing_points() {
    let s = small("sphere", 1000, 144, None);
    let sim = simulate(&s, true).unwrap();
    // A point n on the unit sphere faces a camera at c iff n . (c - n) > 0, i.e. n . c > 1.
    let analytic: usize = s
        .cameras
        .iter()
        .map(|c| {
            s.normals
                .iter()
                .filter(|n| f64::from(n.dot(c.position)) > 1.0)
                .count()
        })
        .sum();
    assert_eq!(sim.samples.sample_count(), analytic);
    assert_eq!(
        sim.report.out_of_frame, 0,
        "the field of view holds the whole sphere"
    );
}

#[test]
fn blinn_phong_matches_a_hand_computed_value() {
    // n = z, light at 45 degrees in x-z, view along z: h = normalize((sin45, 0, 1 + cos45)).
    let n = Vec3::Z;
    let l = Vec3::new(1.0, 0.0, 1.0).normalize();
    let v = Vec3::Z;
    // h . n = cos(22.5 deg) = 0.92387953; cos(22.5 deg)^10 = 0.45305764 (by hand).
    let want = 0.453_057_64f32;
    assert!(
        (blinn_phong(n, l, v, 10.0) - want).abs() < 1e-6,
        "{}",
        blinn_phong(n, l, v, 10.0)
    );
    assert_eq!(blinn_phong(n, -l, v, 10.0), 0.0, "light below the surface");
    // Through the scene: one point light, diffuse + specular only.
    let text = r#"
        name = "hand"
        effects = ["diffuse", "specular"]
        [geometry]
        kind = "sphere"
        points = 10
        [material]
        albedo = [0.5, 0.5, 0.5]
        specular = [1.0, 1.0, 1.0]
        exponent = 10.0
        [[lights]]
        kind = "point"
        position = [2.0, 0.0, 3.0]
        intensity = [2.0, 2.0, 2.0]
        [cameras]
        layout = "sphere"
        count = 4
        distance = 4.0
        fov_deg = 40.0
        width = 8
        height = 8
    "#;
    let f = SceneFile::parse(text, Path::new("hand.toml")).unwrap();
    let s = Scene::build(f, Path::new("."), Path::new("hand.toml")).unwrap();
    let p = Vec3::new(0.0, 0.0, 1.0);
    let c = s.radiance(p, Vec3::Z, Vec3::Z, Vec3::Z);
    // Light direction from p: (2, 0, 2)/|.| = 45 degrees; no falloff listed.
    let hand = 0.5 * 2.0 * std::f32::consts::FRAC_1_SQRT_2 + 1.0 * 2.0 * want;
    assert!((c[0] - hand).abs() < 1e-5, "{c:?} vs {hand}");
}

#[test]
fn simulation_and_dataset_are_deterministic() {
    let s = small("bunny", 600, 12, None);
    let (a, b) = (
        simulate(&s, true).unwrap(),
        simulate(&small("bunny", 600, 12, None), true).unwrap(),
    );
    let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(a.samples.sample_count(), b.samples.sample_count());
    for p in 0..s.len() {
        assert_eq!(
            bits(a.samples.point_samples(p).1),
            bits(b.samples.point_samples(p).1)
        );
    }
    let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    plf_eval::dataset::write_dataset(&s, d1.path()).unwrap();
    plf_eval::dataset::write_dataset(&small("bunny", 600, 12, None), d2.path()).unwrap();
    for f in [
        "points.ply",
        "mesh.ply",
        "transforms_train.json",
        "transforms_test.json",
        "train/r_005.png",
        "test/r_003.png",
    ] {
        let x = std::fs::read(d1.path().join(f)).unwrap();
        let y = std::fs::read(d2.path().join(f)).unwrap();
        assert!(x == y, "{f} differs");
    }
}

#[test]
fn malformed_scene_files_name_the_field_and_line() {
    let good = std::fs::read_to_string(scenes_dir().join("sphere.toml")).unwrap();
    let bad = good.replace("count = 144", "count = \"many\"");
    let line = bad.lines().position(|l| l.contains("\"many\"")).unwrap() + 1;
    let e = SceneFile::parse(&bad, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml") && e.contains("count") && e.contains(&format!("line {line}")),
        "{e}"
    );
    let typo = good.replace("fov_deg", "fov_degrees");
    let e = SceneFile::parse(&typo, Path::new("typo.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("fov_degrees"), "{e}");
    let zero = good.replace("count = 144", "count = 0");
    let e = SceneFile::parse(&zero, Path::new("zero.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cameras.count"), "{e}");
    let e = SceneFile::parse(
        &good
            .replace("\"occlusion\"", "\"x\"")
            .replace("\"distance_falloff\"]", "\"distance_falloff\", \"glow\"]"),
        Path::new("fx.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("glow"), "{e}");
}

#[test]
fn geometry_convexity_and_reference_scenes_load() {
    for name in ["sphere", "bunny", "cup"] {
        let s = Scene::load(&scenes_dir().join(format!("{name}.toml"))).unwrap();
        assert_eq!(s.convex, name == "sphere", "{name}");
        assert!(s.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
    }
    assert_eq!(
        Scene::load(&scenes_dir().join("sphere.toml"))
            .unwrap()
            .len(),
        4902
    );
}

#[test]
fn degenerate_camera_at_a_point_is_not_a_sample() {
    let text = r#"
        name = "degenerate"
        effects = ["diffuse"]
        [geometry]
        kind = "sphere"
        points = 2
        [material]
        albedo = [0.5, 0.5, 0.5]
        [cameras]
        layout = "sphere"
        count = 1
        distance = 1.0
        fov_deg = 90.0
        width = 4
        height = 4
    "#;
    // One camera at distance 1 sits exactly on the lattice point (0, 0, 1 - 1/1)... on the unit
    // sphere: points facing it are at most grazing, never a sample, and nothing panics.
    let f = SceneFile::parse(text, Path::new("d.toml")).unwrap();
    let s = Scene::build(f, Path::new("."), Path::new("d.toml")).unwrap();
    let sim = simulate(&s, true).unwrap();
    assert_eq!(sim.samples.sample_count(), 0);
}

#[test]
fn non_finite_light_is_refused_by_the_file_and_by_the_simulator() {
    let good = std::fs::read_to_string(scenes_dir().join("sphere.toml")).unwrap();
    let bad = good.replacen(
        "intensity = [14.0, 0.0, 0.0]",
        "intensity = [inf, 0.0, 0.0]",
        1,
    );
    let e = SceneFile::parse(&bad, Path::new("inf.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lights[0].intensity"), "{e}");
    // Built without the file's validation, the simulator still refuses to return NaN samples.
    let mut f = SceneFile::parse(&good, Path::new("s.toml")).unwrap();
    if let plf_eval::scene::GeometrySpec::Sphere { points, .. } = &mut f.geometry {
        *points = 50;
    }
    f.effects = vec![Effect::Diffuse];
    f.lights = vec![plf_eval::scene::LightSpec::Point {
        position: [3.0, 0.0, 0.0],
        intensity: [f32::INFINITY; 3],
    }];
    let s = Scene::build(f, Path::new("."), Path::new("s.toml")).unwrap();
    let whole = simulate(&s, true).unwrap_err();
    let e = whole.to_string();
    assert!(e.contains("point") && e.contains("sample"), "{e}");
    // In chunks, the first failing chunk names the same point of the whole cloud.
    let first_error = plf_eval::simulate::simulate_chunks(&s, 7, true)
        .find_map(Result::err)
        .unwrap();
    assert_eq!(first_error.to_string(), e);
}

/// The bytes of a field's payload and its cloud's coordinates, to compare encodes exactly.
fn field_bits(repr: &dyn plf_core::Representation, cloud: &plf_core::PointCloud) -> Vec<u32> {
    let mut bits: Vec<u32> = postcard::to_allocvec(repr)
        .unwrap()
        .into_iter()
        .map(u32::from)
        .collect();
    for (p, n) in cloud.positions().iter().zip(cloud.normals()) {
        bits.extend(
            p.to_array()
                .iter()
                .chain(&n.to_array())
                .map(|x| x.to_bits()),
        );
    }
    bits
}

#[test]
fn chunked_simulation_and_encode_equal_the_whole_bit_for_bit() {
    use plf_eval::backends::{BACKENDS, parse_spec};
    use plf_eval::simulate::simulate_chunks;
    // The bunny lists occlusion and shadows, so every stage runs on every chunk.
    let s = small("bunny", 300, 12, None);
    let whole = simulate(&s, true).unwrap();
    for spec in ["sh:3:320", "svd:20x20:20%"] {
        let paper = plf_core::backend_of(BACKENDS, spec).unwrap().paper();
        let spec = parse_spec(spec, &paper).unwrap();
        let (repr, report) = spec.encode(&whole.samples, &|_| {}).unwrap();
        let want = field_bits(repr.as_ref(), whole.samples.points());
        for chunk in [1usize, 7, 64, 300, 1000] {
            let mut chunks = simulate_chunks(&s, chunk, true);
            let (r, cloud, rep) = spec
                .encode_chunks(&mut chunks.by_ref().map(|c| c.map(|c| c.samples)), &|_| {})
                .unwrap();
            assert!(field_bits(r.as_ref(), &cloud) == want, "chunk {chunk}");
            assert_eq!(rep, report, "chunk {chunk}");
            let (a, b) = (chunks.report(), &whole.report);
            assert_eq!(
                (
                    a.points,
                    a.samples,
                    a.back_facing,
                    a.out_of_frame,
                    a.occluded
                ),
                (
                    b.points,
                    b.samples,
                    b.back_facing,
                    b.out_of_frame,
                    b.occluded
                ),
                "chunk {chunk}"
            );
            assert_eq!(a.heldout_directions, b.heldout_directions);
            for (x, y) in a.effects.iter().zip(&b.effects) {
                assert_eq!(
                    x.evaluations, y.evaluations,
                    "{:?}, chunk {chunk}",
                    x.effect
                );
            }
        }
    }
    // The chunks' held-out directions and cameras, concatenated, are the whole run's.
    let mut dirs = Vec::new();
    let mut cams = Vec::new();
    for c in simulate_chunks(&s, 37, true) {
        let c = c.unwrap();
        dirs.extend(c.heldout.directions);
        cams.extend(c.sample_cameras);
    }
    assert_eq!(dirs, whole.heldout.directions);
    assert_eq!(cams, whole.sample_cameras);
}

#[test]
fn chunk_errors_pass_through_the_chunked_encode_unchanged() {
    use plf_core::{Error, SampleSetBuilder};
    // A chunk producer names points in the whole cloud (as simulate_chunks and capture_chunks
    // do); the chunked encode stops at the first failing chunk and returns its error as is.
    let chunk = |first: usize| {
        let mut b = SampleSetBuilder::new();
        for p in 0..10 {
            b.push_point(Vec3::new(p as f32, 0.0, 0.0), Vec3::Z);
            let v = if first + p == 23 { f32::NAN } else { 0.5 };
            b.push_sample(Vec3::Z, [v, 0.5, 0.5]);
        }
        b.build().map_err(|e| e.offset_points(first))
    };
    let spec =
        plf_eval::backends::parse_spec("sh:2:320", &"fit=projection".parse().unwrap()).unwrap();
    let err = spec
        .encode_chunks(&mut (0..3).map(|c| chunk(10 * c)), &|_| {})
        .unwrap_err();
    assert!(
        matches!(err, Error::NonFiniteValue { point: 23, .. }),
        "{err}"
    );
}

#[test]
fn the_fuzz_seeds_of_the_scene_simulator_are_scenes_it_simulates() {
    // fuzz/seeds/simulate_scene: the three reference scenes cut down, their mesh paths
    // resolved against fuzz/seeds/read_ply as the target does. A seed the format no longer
    // takes would leave the fuzzer starting from text the parser refuses.
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut seen = 0;
    for entry in std::fs::read_dir(fuzz.join("seeds/simulate_scene")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let file = SceneFile::parse(&text, &path).unwrap_or_else(|e| panic!("{e}"));
        let scene = Scene::build(file, &fuzz.join("seeds/read_ply"), &path)
            .unwrap_or_else(|e| panic!("{e}"));
        let sim = simulate(&scene, true).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(sim.samples.sample_count() > 0, "{}", path.display());
        seen += 1;
    }
    assert_eq!(seen, 3);
}
