//! The program's edge end to end: capture of a simulated dataset against the simulator's own
//! samples, the 3DGS export against the Gaussian-splatting formula, and the CLI path.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::scenes_dir;

use std::path::Path;
use std::process::Command;

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Reconstructor, encode};
use plf_eval::dataset::write_dataset;
use plf_eval::scene::Scene;
use plf_eval::simulate::simulate;
use plf_io::capture::Dataset;
use plf_sh::splat::{gaussian_splatting_colour, to_splats};
use plf_sh::{ShFitter, ShParams};

fn small(name: &str, points: usize, cameras: usize, size: u32) -> Scene {
    common::reduced(name, points, cameras, |f| {
        f.cameras.width = size;
        f.cameras.height = size;
    })
}

/// Capture options for a dataset edited by hand after it was written.
const HAND_MADE: plf_io::capture::CaptureOptions = plf_io::capture::CaptureOptions {
    require_manifest: false,
    allow_outside: false,
    orient_normals: false,
};

/// Compare a capture with the simulation: the fraction of simulated samples the capture kept,
/// and the mean and 95th-percentile colour difference over the pairs both have.
fn compare(scene: &Scene, dir: &Path) -> (f64, f32, f32, plf_io::capture::CaptureReport) {
    // Both in display values: the simulator's radiance sRGB-encoded as the images were.
    let sim = simulate(scene, true)
        .unwrap()
        .into_encoding(plf_color::ColorEncoding::Display)
        .unwrap();
    // The dataset is edited by hand below (its mesh removed), so it is read as hand-made.
    let d = Dataset::load_with(dir, "train", &HAND_MADE).unwrap();
    let (cap, cap_views, report) = d.capture().unwrap();
    let (mut ks, mut kc) = (0, 0);
    let (mut both, mut diffs) = (0usize, Vec::new());
    for p in 0..scene.len() {
        let (_, sv) = sim.samples.point_samples(p);
        let (_, cv) = cap.point_samples(p);
        let scam = &sim.sample_cameras[ks..ks + sv.len()];
        let ccam = &cap_views[kc..kc + cv.len()];
        ks += sv.len();
        kc += cv.len();
        for (i, c) in scam.iter().enumerate() {
            if let Some(j) = ccam.iter().position(|x| x == c) {
                both += 1;
                let a = sv[i];
                diffs.push(
                    (0..3)
                        .map(|k| (a[k] - cv[j][k]).abs())
                        .fold(0.0f32, f32::max),
                );
            }
        }
    }
    diffs.sort_by(f32::total_cmp);
    let mean = diffs.iter().sum::<f32>() / diffs.len().max(1) as f32;
    let p95 = diffs[(diffs.len() * 95 / 100).min(diffs.len().saturating_sub(1))];
    (
        both as f64 / sim.samples.sample_count().max(1) as f64,
        mean,
        p95,
        report,
    )
}

/// The capture in chunks of several sizes, concatenated, equals the whole capture: samples,
/// views and report.
fn assert_chunks_equal_the_whole(dir: &Path) {
    let d = Dataset::load_with(dir, "train", &HAND_MADE).unwrap();
    let (whole, views, report) = d.capture().unwrap();
    let bits = |s: &plf_core::SampleSet, p: usize| {
        let (dirs, vals) = s.point_samples(p);
        let mut b: Vec<u32> = dirs
            .iter()
            .flat_map(|v| v.to_array())
            .map(f32::to_bits)
            .collect();
        b.extend(vals.iter().flatten().map(|x| x.to_bits()));
        b
    };
    for chunk in [1usize, 97, 1500] {
        let mut chunks = d.capture_chunks(chunk);
        let (mut p, mut cams) = (0, Vec::new());
        for c in chunks.by_ref() {
            let (set, v) = c.unwrap();
            for q in 0..set.point_count() {
                assert_eq!(
                    bits(&set, q),
                    bits(&whole, p + q),
                    "chunk {chunk}, point {}",
                    p + q
                );
                assert_eq!(
                    set.points().positions()[q],
                    whole.points().positions()[p + q]
                );
            }
            p += set.point_count();
            cams.extend(v);
        }
        assert_eq!(p, whole.point_count());
        assert_eq!(cams, views, "chunk {chunk}");
        assert_eq!(chunks.report(), report, "chunk {chunk}");
    }
}

#[test]
fn capture_of_a_simulated_dataset_gives_back_the_simulated_samples() {
    let s = small("bunny", 1500, 24, 128);
    let dir = tempfile::tempdir().unwrap();
    write_dataset(&s, dir.path()).unwrap();
    let (kept, mean, p95, r) = compare(&s, dir.path());
    println!(
        "mesh depth: kept {kept:.3} of the simulated samples, mean diff {mean:.4}, p95 {p95:.4}; {r:?}"
    );
    assert!(r.mesh_depth && r.depth > 0 && r.alpha > 0 && r.facing > 0);
    assert!(kept > 0.9, "kept {kept}");
    assert!(mean < 0.02 && p95 < 0.1, "mean {mean}, p95 {p95}");
    assert_chunks_equal_the_whole(dir.path());
    // Without the mesh, the depth test uses a depth map splatted from the points.
    std::fs::remove_file(dir.path().join("mesh.ply")).unwrap();
    let (kept, mean, p95, r) = compare(&s, dir.path());
    println!("splatted depth: kept {kept:.3}, mean diff {mean:.4}, p95 {p95:.4}; {r:?}");
    assert!(!r.mesh_depth);
    assert!(kept > 0.8, "kept {kept}");
    assert!(mean < 0.02 && p95 < 0.1, "mean {mean}, p95 {p95}");
    assert_chunks_equal_the_whole(dir.path());
}

#[test]
fn a_scene_encoded_directly_and_its_written_dataset_agree_in_display_values() {
    // CONVENTIONS 5: a simulated scene becomes display values through the sRGB encoding exactly
    // where its images are written, so the two paths fit the same values up to 8-bit rounding
    // and the pixel footprint of the capture's bilinear sample.
    use plf_color::ColorEncoding;
    let s = small("sphere", 600, 48, 128);
    let dir = tempfile::tempdir().unwrap();
    write_dataset(&s, dir.path()).unwrap();
    let direct = simulate(&s, true)
        .unwrap()
        .into_encoding(ColorEncoding::Display)
        .unwrap();
    let d = Dataset::load(dir.path(), "train").unwrap();
    let (captured, _, _) = d.capture().unwrap();
    let f = ShFitter::new(ShParams::paper(2, 642, ColorSpace::Rgb).check().unwrap()).unwrap();
    let (a, _) = encode(&direct.samples, &f, &|_| {}).unwrap();
    let (b, _) = encode(&captured, &f, &|_| {}).unwrap();
    let cloud = direct.samples.points();
    // PSNR between two fields' colours (display values) seen from `eyes`.
    let agreement =
        |x: &dyn plf_core::Representation, y: &dyn plf_core::Representation, eyes: &[Vec3]| {
            let mut sums = plf_eval::metrics::ErrorSums::new(ColorEncoding::Display);
            let (mut cx, mut cy) = (
                vec![[0.0f32; 3]; cloud.len()],
                vec![[0.0f32; 3]; cloud.len()],
            );
            for eye in eyes {
                x.reconstruct_all(cloud, *eye, &mut cx).unwrap();
                y.reconstruct_all(cloud, *eye, &mut cy).unwrap();
                for (p, q) in cx.iter().zip(&cy) {
                    sums.add(*p, *q);
                }
            }
            sums
        };
    let eyes: Vec<Vec3> = s.test_cameras.iter().map(|c| c.position).collect();
    let sums = agreement(&a, &b, &eyes);
    // Linear samples fitted directly disagree with the display-valued capture by far more:
    // the check can tell the two encodings apart.
    let (lin, _) = encode(&simulate(&s, true).unwrap().samples, &f, &|_| {}).unwrap();
    let wrong = agreement(&lin, &b, &eyes[..1]);
    println!(
        "direct vs dataset: {:.2} dB; linear direct vs dataset: {:.2} dB",
        sums.psnr_db(),
        wrong.psnr_db()
    );
    assert!(sums.psnr_db() > 38.0, "{}", sums.psnr_db());
    assert!(
        wrong.psnr_db() < sums.psnr_db() - 10.0,
        "{}",
        wrong.psnr_db()
    );
}

#[test]
fn capture_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = Dataset::load(dir.path(), "train").unwrap_err().to_string();
    assert!(e.contains("transforms_train.json"), "{e}");
    let s = small("sphere", 200, 4, 16);
    write_dataset(&s, dir.path()).unwrap();
    let e = Dataset::load(dir.path(), "val").unwrap_err().to_string();
    assert!(e.contains("transforms_val.json"), "{e}");
    // Points without normals are refused by name.
    let ply = plf_io::ply::PlyData {
        positions: s.positions.clone(),
        normals: None,
        faces: vec![],
    };
    plf_io::ply::write_ply(
        &dir.path().join("points.ply"),
        &ply,
        plf_io::ply::PlyEncoding::Ascii,
    )
    .unwrap();
    // The manifest notices the rewritten points first; read as hand-made, the missing
    // normals are named.
    let e = Dataset::load(dir.path(), "train").unwrap_err().to_string();
    assert!(e.contains("points.ply") && e.contains("manifest"), "{e}");
    let e = Dataset::load_with(dir.path(), "train", &HAND_MADE)
        .unwrap_err()
        .to_string();
    assert!(e.contains("points.ply") && e.contains("normals"), "{e}");
}

#[test]
fn orienting_normals_turns_back_the_ones_turned_by_hand() {
    let s = small("bunny", 1500, 24, 96);
    let dir = tempfile::tempdir().unwrap();
    write_dataset(&s, dir.path()).unwrap();
    // The held-out truth's pairs and PSNR `score` gives a field of the dataset as written.
    let ds = dir.path().to_str().unwrap();
    let score = |extra: &[&str]| {
        let f = dir.path().join("f.plf");
        let f = f.to_str().unwrap();
        let mut enc = vec![
            "encode",
            ds,
            "--backend",
            "sh:2:642",
            "--quiet",
            "--no-manifest",
        ];
        enc.extend(extra);
        enc.extend(["-o", f]);
        let mut sc = vec!["score", f, ds, "--no-manifest"];
        sc.extend(extra);
        let mut out = String::new();
        for args in [enc, sc] {
            let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
                .args(&args)
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            out = String::from_utf8_lossy(&o.stdout).into_owned();
        }
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        (v["pairs"].as_u64().unwrap(), v["psnr_db"].as_f64().unwrap())
    };
    let written = score(&[]);
    // Every third normal turned around, as an estimate without a sign would leave it.
    let points = dir.path().join("points.ply");
    let mut ply = plf_io::ply::read_ply(&points).unwrap();
    let normals = ply.normals.as_mut().unwrap();
    for n in normals.iter_mut().step_by(3) {
        *n = -*n;
    }
    let turned = normals.len().div_ceil(3);
    plf_io::ply::write_ply(&points, &ply, plf_io::ply::PlyEncoding::BinaryLittleEndian).unwrap();
    let given = Dataset::load_with(dir.path(), "train", &HAND_MADE).unwrap();
    assert!(given.orientation.is_none());
    // Turned, the truth loses the pairs of the points that now face away; oriented (the
    // field and its held-out truth alike), it has every pair and score back.
    let turned_score = score(&[]);
    assert!(
        turned_score.0 < written.0,
        "{turned_score:?} against {written:?}"
    );
    assert_eq!(score(&["--orient-normals"]), written);
    let orient = plf_io::capture::CaptureOptions {
        orient_normals: true,
        ..HAND_MADE
    };
    for with_mesh in [true, false] {
        if !with_mesh {
            std::fs::remove_file(dir.path().join("mesh.ply")).unwrap();
        }
        let d = Dataset::load_with(dir.path(), "train", &orient).unwrap();
        let o = d.orientation.unwrap();
        let wrong = (0..s.len())
            .filter(|&k| d.normals[k].dot(s.normals[k]) < 0.0)
            .count();
        println!(
            "mesh {with_mesh}: {o}; {wrong} of {} against the scene",
            s.len()
        );
        assert_eq!(o.points, s.len());
        // The turned normals come back, and almost no other turns: a point no camera sees
        // keeps its normal as given; a grazing one may be lost either way.
        assert!(
            wrong <= o.unseen + s.len() / 100,
            "mesh {with_mesh}: {wrong} wrong, {o:?}"
        );
        assert!(
            o.flipped.abs_diff(turned) <= o.unseen + s.len() / 100,
            "mesh {with_mesh}: {o:?}, {turned} turned"
        );
        // Another split is oriented by the same training cameras.
        let test = Dataset::load_with(dir.path(), "test", &orient).unwrap();
        assert_eq!(test.normals, d.normals, "mesh {with_mesh}");
        assert_eq!(test.orientation, Some(o));
    }
}

#[test]
fn gaussian_splatting_export_matches_the_reconstructor() {
    let s = small("sphere", 300, 48, 16);
    let sim = simulate(&s, true).unwrap();
    for space in [ColorSpace::Rgb, ColorSpace::Yiq] {
        for order in [1u32, 2, 3] {
            let f = ShFitter::new(ShParams::paper(order, 642, space).check().unwrap()).unwrap();
            let (field, _) = encode(&sim.samples, &f, &|_| {}).unwrap();
            let cloud = sim.samples.points();
            let splats = to_splats(&field, cloud).unwrap();
            let mut worst = 0.0f32;
            for p in (0..cloud.len()).step_by(7) {
                let fr = cloud.frame(p);
                for k in 0..12 {
                    let a = k as f32 * 0.6;
                    let d = fr.to_world(Vec3::new(0.7 * a.cos(), 0.7 * a.sin(), 0.714));
                    let ours = field.reconstruct_direction(cloud, p, d).unwrap();
                    // 3DGS looks from the camera to the point: the opposite direction.
                    let theirs = gaussian_splatting_colour(&splats[p], -d);
                    worst = worst.max(
                        (0..3)
                            .map(|c| (ours[c] - theirs[c]).abs())
                            .fold(0.0, f32::max),
                    );
                }
            }
            assert!(worst < 1e-5, "{space} order {order}: {worst}");
        }
    }
    let f = ShFitter::new(ShParams::paper(4, 642, ColorSpace::Rgb).check().unwrap()).unwrap();
    let (field, _) = encode(&sim.samples, &f, &|_| {}).unwrap();
    assert!(
        to_splats(&field, sim.samples.points())
            .unwrap_err()
            .to_string()
            .contains("order 4")
    );
}

#[test]
fn the_3dgs_export_of_any_field_is_in_display_values() {
    use plf_color::ColorEncoding;
    use plf_io::Field;
    use plf_sh::splat::{ExportMethod, export_3dgs};
    let s = small("sphere", 300, 48, 16);
    let sim = simulate(&s, true)
        .unwrap()
        .into_encoding(ColorEncoding::Display)
        .unwrap();
    let cloud = sim.samples.points().clone();
    let field_of = |repr: Box<dyn plf_core::Representation>, encoding| Field {
        points: cloud.clone(),
        representation: repr,
        source: "test".into(),
        encoding,
    };
    let sh = |order, samples: &plf_core::SampleSet| {
        let f = ShFitter::new(
            ShParams::paper(order, 642, ColorSpace::Rgb)
                .check()
                .unwrap(),
        )
        .unwrap();
        Box::new(encode(samples, &f, &|_| {}).unwrap().0)
    };
    let svd = {
        let p = plf_svd::SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb);
        let f = plf_svd::SvdFitter::new(p.check().unwrap()).unwrap();
        Box::new(encode(&sim.samples, &f, &|_| {}).unwrap().0)
    };
    let linear_samples = simulate(&s, true).unwrap().samples;
    let cases: Vec<(&str, Field, Option<&str>)> = vec![
        (
            "display SH order 3",
            field_of(sh(3, &sim.samples), ColorEncoding::Display),
            None,
        ),
        (
            "display SH order 5",
            field_of(sh(5, &sim.samples), ColorEncoding::Display),
            Some("order 5"),
        ),
        (
            "linear SH order 2",
            field_of(sh(2, &linear_samples), ColorEncoding::Linear),
            Some("linear"),
        ),
        (
            "display SVD",
            field_of(svd, ColorEncoding::Display),
            Some("`svd`"),
        ),
    ];
    for (what, field, refit) in cases {
        let (splats, method) =
            export_3dgs(field.representation.as_ref(), &field.points, field.encoding).unwrap();
        match (&method, refit) {
            (ExportMethod::Exact, None) => {}
            (ExportMethod::Refitted { reason, .. }, Some(word)) => {
                assert!(reason.contains(word), "{what}: {reason}");
            }
            _ => panic!("{what}: {method:?}"),
        }
        // The Gaussians' colour (the 3DGS formula) against the field's display values.
        let mut sums = plf_eval::metrics::ErrorSums::new(ColorEncoding::Display);
        for p in (0..cloud.len()).step_by(5) {
            let fr = cloud.frame(p);
            for k in 0..16 {
                let a = k as f32 * 0.9;
                let d = fr.to_world(Vec3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.8));
                let want = field
                    .representation
                    .reconstruct_direction(&cloud, p, d)
                    .unwrap();
                let got = gaussian_splatting_colour(&splats[p], -d);
                sums.add(got, field.encoding.to_display(want));
            }
        }
        println!("{what}: {method:?}, 3DGS vs field {:.2} dB", sums.psnr_db());
        let floor = if refit.is_none() { 90.0 } else { 30.0 };
        assert!(sums.psnr_db() > floor, "{what}: {} dB", sums.psnr_db());
    }
}

#[test]
fn the_readme_path_runs_from_the_command_line() {
    let exe = env!("CARGO_BIN_EXE_plf-eval");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = d.join("s.toml");
    let text = std::fs::read_to_string(scenes_dir().join("bunny.toml"))
        .unwrap()
        .replace("points = 8000", "points = 600")
        .replace("count = 144", "count = 24")
        .replace(
            "../data/bunny.ply",
            &scenes_dir().join("../data/bunny.ply").display().to_string(),
        );
    std::fs::write(&scene, text).unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(exe).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let ds = d.join("b");
    let (ds, plf, plf_sh, gs, samples) = (
        ds.to_str().unwrap(),
        d.join("b.plf"),
        d.join("b_sh.plf"),
        d.join("b.ply"),
        d.join("b.plfs"),
    );
    let report = run(&["simulate", scene.to_str().unwrap(), "-o", ds, "-q"]);
    assert!(report.contains("| occlusion | yes |"), "{report}");
    run(&[
        "encode",
        ds,
        "--backend",
        "svd:40x40:20%",
        "--color",
        "rgb",
        "-o",
        plf.to_str().unwrap(),
        "-q",
    ]);
    let inspect = run(&["inspect", plf.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_str(&inspect).unwrap();
    assert_eq!(v["kind"], "svd");
    assert_eq!(v["points"], 600);
    assert_eq!(
        v["file_bytes"].as_u64().unwrap(),
        std::fs::metadata(&plf).unwrap().len()
    );
    run(&[
        "encode",
        ds,
        "--backend",
        "sh:3:320",
        "--color",
        "yiq",
        "-o",
        plf_sh.to_str().unwrap(),
        "-q",
    ]);
    run(&[
        "export",
        plf_sh.to_str().unwrap(),
        "--format",
        "3dgs",
        "-o",
        gs.to_str().unwrap(),
    ]);
    assert!(
        std::fs::read(&gs)
            .unwrap()
            .starts_with(b"ply\nformat binary_little_endian")
    );
    // Render the test cameras with the point renderer, and score against the photographs.
    let views = d.join("views");
    let test_cams = format!("{ds}/transforms_test.json");
    run(&[
        "render",
        plf.to_str().unwrap(),
        "--cameras",
        &test_cams,
        "--size",
        "64x48",
        "-o",
        views.to_str().unwrap(),
    ]);
    let img = image::open(views.join("r_000.png")).unwrap();
    assert_eq!((img.width(), img.height()), (64, 48));
    let score: serde_json::Value = serde_json::from_str(&run(&[
        "score",
        plf.to_str().unwrap(),
        ds,
        "--split",
        "test",
    ]))
    .unwrap();
    assert!(
        score["psnr_db"].as_f64().unwrap() > 15.0,
        "{}",
        score["psnr_db"]
    );
    assert_eq!(score["points"].as_array().unwrap().len(), 600);
    assert_eq!(score["images"].as_array().unwrap().len(), 8);
    run(&[
        "capture",
        ds,
        "--split",
        "train",
        "-o",
        samples.to_str().unwrap(),
    ]);
    run(&[
        "encode",
        samples.to_str().unwrap(),
        "--backend",
        "svd:20x20:k=2",
        "-o",
        plf.to_str().unwrap(),
        "-q",
    ]);
    // The colour encoding is recorded; a plan sets each channel's budget; scoring and
    // rendering report SSIM beside PSNR.
    let lin = d.join("lin.plf");
    run(&[
        "encode",
        ds,
        "--backend",
        "sh:4:642",
        "--plan",
        "Y:4,I:1,Q:2",
        "--color-space",
        "linear",
        "-o",
        lin.to_str().unwrap(),
        "-q",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&run(&["inspect", lin.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(v["color_space"], "linear");
    let orders: Vec<u64> = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["order"].as_u64().unwrap())
        .collect();
    assert_eq!(orders, [4, 1, 2]);
    assert_eq!(v["channels"][0]["channel"], "Y");
    let s: serde_json::Value =
        serde_json::from_str(&run(&["score", lin.to_str().unwrap(), ds])).unwrap();
    assert_eq!(s["color_space"], "linear");
    let (disp, linear) = (
        s["psnr_db"].as_f64().unwrap(),
        s["psnr_linear_db"].as_f64().unwrap(),
    );
    assert!(
        disp.is_finite() && linear.is_finite() && disp != linear,
        "{disp} {linear}"
    );
    let ssim = s["image_ssim_mean"].as_f64().unwrap();
    assert!(ssim > 0.0 && ssim <= 1.0, "{ssim}");
    // The renders cover the photographs' foreground but for its edges.
    let covered = s["image_coverage_mean"].as_f64().unwrap();
    assert!(covered > 0.9 && covered <= 1.0, "{covered}");
    let table = run(&[
        "render",
        lin.to_str().unwrap(),
        "--cameras",
        &test_cams,
        "--size",
        "96x96",
        "-o",
        d.join("views_lin").to_str().unwrap(),
    ]);
    assert!(
        table.contains("| image | PSNR dB (display) | SSIM | coverage % |")
            && table.contains("| mean |"),
        "{table}"
    );
    // A plan whose largest order is not the specification's is refused by name.
    let out = Command::new(exe)
        .args([
            "encode",
            ds,
            "--backend",
            "sh:3:642",
            "--plan",
            "Y:4,I:1,Q:1",
            "-o",
            "x.plf",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("largest order 4"));
    // Bad input: a clear error, not a panic.
    let out = Command::new(exe)
        .args(["encode", ds, "--backend", "svd:40:20%", "-o", "x.plf"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("svd:40:20%"));
}

#[test]
fn score_puts_a_reordered_field_back_and_refuses_another_inputs() {
    let exe = env!("CARGO_BIN_EXE_plf-eval");
    let s = small("sphere", 400, 12, 48);
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    write_dataset(&s, &ds).unwrap();
    let cli = |args: &[&str]| Command::new(exe).args(args).output().unwrap();
    let ok = |args: &[&str]| {
        let out = cli(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let ds = ds.to_str().unwrap();
    let psnr = |layout: &[&str]| {
        let f = dir.path().join(format!("f{}.plf", layout.join("_")));
        let f = f.to_str().unwrap();
        let mut args = vec!["encode", ds, "--backend", "sh:2:2560", "--quiet", "-o", f];
        args.extend(layout);
        ok(&args);
        let v: serde_json::Value = serde_json::from_str(&ok(&["score", f, ds])).unwrap();
        (f.to_owned(), v["psnr_db"].as_f64().unwrap())
    };
    // Along the Morton curve, the same figures as in the input's order (it was 11 dB against
    // 24 on the teapot, every point scored against another's truth).
    let (plain, want) = psnr(&[]);
    let (_, morton) = psnr(&["--order", "morton"]);
    assert_eq!(morton, want);
    let (_, compact) = psnr(&["--points", "compact"]);
    let (_, both) = psnr(&["--points", "compact", "--order", "morton"]);
    assert_eq!(both, compact);
    assert!((compact - want).abs() < 0.05, "{compact} against {want}");
    // The same number of points elsewhere: refused, naming the point.
    let points = std::path::Path::new(ds).join("points.ply");
    let mut ply = plf_io::ply::read_ply(&points).unwrap();
    ply.positions[7] += Vec3::splat(0.01);
    plf_io::ply::write_ply(&points, &ply, plf_io::ply::PlyEncoding::BinaryLittleEndian).unwrap();
    let out = cli(&["score", &plain, ds, "--no-manifest"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        e.contains("point 7 is at") && e.contains("not encoded from it"),
        "{e}"
    );
}
