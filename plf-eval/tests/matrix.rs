//! The matrix end to end on a small scene, its files and fields, and the Figure-3 size rules.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::scenes_dir;

use std::process::Command;

use plf_eval::matrix::{Evaluation, RowSpec, default_rows, run_row};
use plf_eval::scene::Scene;
use plf_eval::simulate::simulate;

fn small_sphere(points: usize) -> Scene {
    common::reduced("sphere", points, 144, |_| {})
}

#[test]
fn the_matrix_runs_end_to_end_and_writes_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small.toml");
    let text = std::fs::read_to_string(scenes_dir().join("sphere.toml"))
        .unwrap()
        .replace("points = 4902", "points = 300");
    std::fs::write(&scene, text).unwrap();
    let spec = dir.path().join("m.toml");
    std::fs::write(
        &spec,
        r#"
        [[rows]]
        backend = "svd:20x20:20%"
        [[rows]]
        backend = "svd:20x20:20%"
        options = "color=yiq,lookup=bilinear"
        [[rows]]
        backend = "sh:2:320"
        options = "color=rgb"
        [[rows]]
        backend = "sh:4:642"
        options = "color=yiq,fit=least-squares,damping=0.001,window=hann"
        "#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
        .args([
            "matrix",
            scene.to_str().unwrap(),
            "--spec",
            spec.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("| svd:20x20:20% rgb |"), "{stdout}");
    for f in [
        "matrix.md",
        "matrix.csv",
        "matrix.json",
        "psnr_vs_time.png",
        "psnr_vs_time.svg",
        "psnr_vs_size.png",
        "psnr_vs_size.svg",
        "comparison.png",
        "truth.png",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("matrix.json")).unwrap()).unwrap();
    assert!(v["threads"].as_u64().unwrap() >= 1);
    let rows = v["rows"].as_array().unwrap();
    // The four baselines come first in every matrix, then the spec's rows.
    assert_eq!(rows.len(), 8);
    let roles: Vec<&str> = rows.iter().map(|r| r["role"].as_str().unwrap()).collect();
    assert_eq!(&roles[..4], &["baseline"; 4]);
    assert_eq!(rows[0]["label"], "baseline: mean colour");
    // 24 bytes of point and 12 of colour, plus the header shared by 300 points.
    let b = rows[0]["bytes_per_point"].as_f64().unwrap();
    assert!((36.0..40.0).contains(&b), "{b}");
    assert!(
        stdout.contains("| baseline: least-squares SH l=4 on the samples |"),
        "{stdout}"
    );
    assert_eq!(v["color_space"], "display");
    for key in [
        "label",
        "backend",
        "spec",
        "parameters",
        "color",
        "resampling_count",
        "file_bytes",
        "file_kib",
        "bytes_per_point",
        "mean_rank",
        "max_rank",
        "encode_s",
        "reconstruct_ns_per_point",
        "reconstruct_ns_per_point_all_threads",
        "psnr_heldout_db",
        "psnr_heldout_pooled_db",
        "psnr_heldout_linear_db",
        "role",
        "rmse_heldout",
        "psnr_train_db",
        "rmse_train",
        "worst_point_rmse_heldout",
        "worst_point",
        "paper_kb",
        "ratio_to_paper",
        "pareto_time",
        "pareto_size",
    ] {
        for r in rows {
            assert!(r.get(key).is_some(), "row {} lacks {key}", r["label"]);
        }
    }
    assert_eq!(rows[6]["resampling_count"], 320);
    assert!(rows.iter().any(|r| r["pareto_time"] == true));
    let csv = std::fs::read_to_string(out.join("matrix.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9);
}

#[test]
fn file_bytes_and_accuracy_are_measured_not_assumed() {
    let s = small_sphere(400);
    let sim = simulate(&s, true).unwrap();
    let eval = Evaluation {
        name: "sphere".into(),
        samples: sim.samples,
        heldout: sim.heldout,
        encoding: plf_eval::simulate::SIMULATION_ENCODING,
        photographs: Vec::new(),
    };
    let eyes = [s.test_cameras[0].position];
    // The default matrix's row, with the paper's size for it.
    let paper = default_rows()
        .into_iter()
        .find(|r| r.label() == "svd:20x20:10% rgb paper")
        .unwrap();
    let layout = plf_io::plf::WriteOptions::default();
    let a = run_row(&paper, &eval, &eyes, &layout, eval.samples.points()).unwrap();
    let file = plf_io::plf::to_bytes(
        &plf_io::plf::Field {
            points: eval.samples.points().clone(),
            representation: a.representation,
            source: "scene sphere".into(),
            encoding: eval.encoding,
        },
        "x.plf".as_ref(),
    )
    .unwrap();
    assert_eq!(a.result.file_bytes, file.len() as u64);
    assert!(a.result.psnr_heldout_db > 30.0 && a.result.psnr_heldout_db.is_finite());
    assert!(a.result.psnr_train_db >= a.result.psnr_heldout_db - 1.0);
    assert_eq!(a.result.paper_kb, Some(6166.0), "the sphere's Figure-3 row");
    // A constant field is reproduced exactly: infinite PSNR.
    let mut s2 = small_sphere(100);
    s2.file.effects = vec![plf_eval::scene::Effect::Ambient];
    s2.effects = plf_eval::scene::Effects::of(&s2.file.effects);
    let sim2 = simulate(&s2, true).unwrap();
    let e2 = Evaluation {
        name: "flat".into(),
        samples: sim2.samples,
        heldout: sim2.heldout,
        encoding: plf_eval::simulate::SIMULATION_ENCODING,
        photographs: Vec::new(),
    };
    let r = run_row(
        &RowSpec::new("sh:2:320", ""),
        &e2,
        &eyes,
        &layout,
        e2.samples.points(),
    )
    .unwrap();
    assert!(
        r.result.psnr_heldout_db > 120.0,
        "{}",
        r.result.psnr_heldout_db
    );
    // Compact, compressed files: smaller, and the row scored on the points they read back.
    let compact = plf_io::plf::WriteOptions {
        points: plf_io::plf::PointForm::Compact,
        compression: plf_io::plf::Compression::Zstd,
        ..Default::default()
    };
    let cloud = compact.points.apply(e2.samples.points()).unwrap();
    let c = run_row(&RowSpec::new("sh:2:320", ""), &e2, &eyes, &compact, &cloud).unwrap();
    assert!(c.result.file_bytes < r.result.file_bytes);
    assert!(
        c.result.psnr_heldout_db > 60.0,
        "{}",
        c.result.psnr_heldout_db
    );
}

#[test]
fn the_default_matrix_holds_every_figure_3_row() {
    let rows = default_rows();
    let paper: Vec<_> = rows.iter().filter(|r| r.paper_kb.is_some()).collect();
    assert_eq!(paper.len(), 18, "14 SVD rows and 4 SH rows");
    for r in &rows {
        r.encoder().unwrap();
    }
    for r in &paper {
        assert!(
            r.is_paper(),
            "{} has the paper's size but is not its pipeline",
            r.label()
        );
    }
    let labels: std::collections::HashSet<String> = rows.iter().map(RowSpec::label).collect();
    assert_eq!(labels.len(), rows.len(), "no duplicate rows");
}

#[test]
fn the_readme_counts_the_default_matrix_rows() {
    // The README's account of the main job names how many rows it runs: a row added to a
    // backend's list must be counted there too.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md");
    let readme = std::fs::read_to_string(path).unwrap();
    let needle = " rows, each backend contributing";
    let at = readme
        .find(needle)
        .unwrap_or_else(|| panic!("README.md no longer says \"N{needle}\""));
    let count: usize = readme[..at]
        .rsplit(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("README.md: no count before \"{needle}\""));
    assert_eq!(
        count,
        default_rows().len(),
        "README.md counts {count} rows of the default matrix"
    );
}

#[test]
fn the_bench_command_reports_every_row_and_field() {
    // A smoke test of the command's output, not a timing test: figures come from benchmarks.
    let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
        .args(["bench", "--points", "6000", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["stream_gb_s_1t"].as_f64().unwrap() > 0.0);
    let rows = v["rows"].as_array().unwrap();
    // Every listed backend's bench configurations (SH l = 2, 3, 4, 8 and SVD 40x40 20 %, ...).
    assert_eq!(rows.len(), plf_eval::bench::default_specs().len());
    for r in rows {
        assert_eq!(r["points"], 6000);
        for k in [
            "ns_per_point_1t",
            "ns_per_point_all",
            "bytes_per_point",
            "stored_bytes_per_point",
            "implied_gb_s_all",
            "ratio_to_stream_all",
            "thread_scaling",
        ] {
            assert!(
                r[k].as_f64().is_some_and(|x| x.is_finite() && x > 0.0),
                "{k} in {r}"
            );
        }
        // The paper's time where it gives one (SVD, SH), null for a backend it does not have.
        assert!(r["speedup_vs_paper"].is_null() || r["speedup_vs_paper"].as_f64().unwrap() > 0.0);
    }
    // --spec picks the rows; a bad spec is an error that names it.
    let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
        .args([
            "bench",
            "--points",
            "3000",
            "--json",
            "--spec",
            "svd:20x20:k=1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert!(rows[0]["row"].as_str().unwrap().contains("svd 20x20 k=1"));
    // A nearest lookup reads one cell's row and column of what a point stores.
    let bytes = |k: &str| rows[0][k].as_f64().unwrap();
    assert!(
        bytes("stored_bytes_per_point") > bytes("bytes_per_point"),
        "{}",
        rows[0]
    );
    let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
        .args(["bench", "--points", "3000", "--spec", "svd:0x20:k=1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("svd") || err.contains("rows"), "{err}");
}

#[test]
fn the_matrix_specs_the_benchmarks_cite_parse_and_name_real_options() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/matrix-specs");
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let spec: plf_eval::matrix::MatrixFile =
            toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!spec.rows.is_empty(), "{}", path.display());
        for row in &spec.rows {
            row.encoder()
                .unwrap_or_else(|e| panic!("{}: {}: {e}", path.display(), row.label()));
        }
        files += 1;
    }
    assert!(files >= 4, "{files} spec files in {}", dir.display());
}
