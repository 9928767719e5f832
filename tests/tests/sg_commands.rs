//! The spherical-Gaussian backend through `plf-eval`'s commands, which know it only from the
//! backend list: simulate, encode, inspect, render, score, export, matrix and bench.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use plf_eval::commands::{encode, export, inspect, matrix, render, score, simulate};
use plf_eval::input::{CompressArg, DatasetArgs, EncodingArg, LayoutArgs, PointsArg};

fn scenes() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes")).to_path_buf()
}

/// A small sphere scene written as a dataset into `dir`.
fn small_dataset(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenes().join("sphere.toml"))
        .unwrap()
        .replace("points = 4902", "points = 300")
        .replace("count = 144", "count = 48");
    let scene = dir.join("small.toml");
    std::fs::write(&scene, text).unwrap();
    let data = dir.join("data");
    simulate::run(simulate::Args {
        scene,
        output: Some(data.clone()),
        json: true,
        quiet: true,
    })
    .unwrap();
    data
}

#[test]
fn every_command_serves_the_sg_backend_through_the_contract() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let data = small_dataset(dir);
    let field = dir.join("f.plf");
    encode::run(encode::Args {
        input: data.clone(),
        backend: "sg:2".into(),
        options: vec!["lobes=auto:0.02".into()],
        color: None,
        plan: None,
        // The compact-field flags set the backend's options as `-O` does.
        quantize: Some("q8".into()),
        codebook: None,
        budget: Some("auto:0.5dB".into()),
        color_space: EncodingArg::Display,
        output: field.clone(),
        chunk_points: 128,
        quiet: true,
        dataset_args: DatasetArgs::default(),
        // The file's layout is the container's business, whatever the backend: the compact
        // one here, read by every command below.
        layout: LayoutArgs {
            points: PointsArg::Compact,
            compress: CompressArg::Zstd,
            ..LayoutArgs::default()
        },
        shard: None,
    })
    .unwrap();
    let head = plf_io::plf::read_header(&field).unwrap();
    assert_eq!(
        (head.point_form, head.compression),
        (
            plf_io::plf::PointForm::Compact,
            plf_io::plf::Compression::Zstd
        )
    );
    assert!(head.parameters.contains("q8"), "{}", head.parameters);
    assert!(
        head.parameters.contains("budget=auto:0.5dB"),
        "{}",
        head.parameters
    );
    let f = plf_io::read_field(&field, &plf_eval::backends::registry()).unwrap();
    assert_eq!(f.representation.kind(), "sg");
    assert_eq!(f.points.len(), 300);
    // The lobe-count histogram of inspect, from the backend's channel summary.
    let summary = f.representation.channel_summary();
    let hist: f64 = (0..=2)
        .map(|k| {
            let name = [
                "points_with_0_lobes",
                "points_with_1_lobe",
                "points_with_2_lobes",
            ][k];
            summary[0].figure(name).unwrap()
        })
        .sum();
    assert_eq!(hist, 300.0);
    inspect::run(inspect::Args {
        field: field.clone(),
        json: true,
    })
    .unwrap();
    render::run(render::Args {
        field: field.clone(),
        cameras: data.join("transforms_test.json"),
        size: "64x64".into(),
        output: dir.join("render"),
    })
    .unwrap();
    assert!(dir.join("render/r_000.png").is_file());
    score::run(score::Args {
        field: field.clone(),
        input: data.clone(),
        split: "test".into(),
        dataset_args: DatasetArgs::default(),
    })
    .unwrap();
    let splats = dir.join("f.ply");
    export::run(export::Args {
        field: field.clone(),
        format: export::Format::Gs,
        output: splats.clone(),
    })
    .unwrap();
    assert!(std::fs::metadata(&splats).unwrap().len() > 300 * 62 * 4);
    // The matrix with the backend's own rows, and the bench's rows.
    let spec = dir.join("m.toml");
    std::fs::write(
        &spec,
        "[[rows]]\nbackend = \"sg:1\"\n[[rows]]\nbackend = \"sg:2\"\noptions = \"plan=Y:2,I:1,Q:1\"\n",
    )
    .unwrap();
    matrix::run(matrix::Args {
        input: Some(data),
        spec: Some(spec),
        output: dir.join("matrix"),
        quiet: true,
        color_space: EncodingArg::Display,
        dataset_args: DatasetArgs::default(),
        layout: LayoutArgs {
            points: PointsArg::Compact,
            compress: CompressArg::Zstd,
            ..LayoutArgs::default()
        },
    })
    .unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("matrix/matrix.json")).unwrap())
            .unwrap();
    assert_eq!(
        (&v["point_form"], &v["compression"]),
        (&"compact".into(), &"zstd".into())
    );
    let rows = v["rows"].as_array().unwrap();
    assert!(
        rows.iter()
            .any(|r| r["label"] == "sg:1 rgb" && r["backend"] == "sg")
    );
    let (bench, _) = plf_eval::bench::bench(20_000, &["sg:1"]).unwrap();
    assert_eq!(bench[0].points, 20_000);
    assert!(
        bench[0].speedup_vs_paper.is_none(),
        "the paper has no lobes"
    );
}

#[test]
fn the_default_matrix_and_bench_hold_the_sg_rows() {
    let rows = plf_eval::matrix::default_rows();
    let sg: Vec<String> = rows
        .iter()
        .filter(|r| r.backend.starts_with("sg:"))
        .map(|r| r.label())
        .collect();
    for want in [
        "sg:1 rgb",
        "sg:4 rgb",
        "sg:2 yiq",
        "sg:3 Y:3,I:1,Q:1",
        "sg:4 rgb lobes=auto",
    ] {
        assert!(sg.iter().any(|l| l == want), "{want} not in {sg:?}");
    }
    assert!(plf_eval::bench::default_specs().contains(&"sg:2"));
}

/// `plf-eval encode` of `backend` with `options` (as `-O`) into `out`; the file's bytes.
fn encode_bytes(data: &Path, backend: &str, options: &[&str], out: &Path) -> Vec<u8> {
    encode::run(encode::Args {
        input: data.to_path_buf(),
        backend: backend.into(),
        options: options.iter().map(|o| (*o).to_owned()).collect(),
        color: None,
        plan: None,
        quantize: None,
        codebook: None,
        budget: None,
        color_space: EncodingArg::Display,
        output: out.to_path_buf(),
        chunk_points: 128,
        quiet: true,
        dataset_args: DatasetArgs::default(),
        layout: LayoutArgs::default(),
        shard: None,
    })
    .unwrap_or_else(|e| panic!("encode --backend `{backend}` -O {options:?}: {e}"));
    std::fs::read(out).unwrap()
}

#[test]
fn a_matrix_rows_spec_given_to_encode_writes_that_rows_file() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let data = small_dataset(dir);
    let rows = plf_eval::matrix::default_rows();
    // Per backend, its first row that stores its field in a compact form.
    for kind in ["svd", "sh", "sg"] {
        let row = rows
            .iter()
            .find(|r| r.backend.starts_with(kind) && r.options.contains("quantize="))
            .unwrap_or_else(|| panic!("a compact {kind} row in the default matrix"));
        let full = row.full_spec();
        assert!(full.contains("quantize="), "{full}");
        let whole = encode_bytes(&data, &full, &[], &dir.join("whole.plf"));
        let split = encode_bytes(&data, &row.backend, &[&row.options], &dir.join("split.plf"));
        assert!(
            whole == split,
            "`{full}` and `{}` -O `{}`",
            row.backend,
            row.options
        );
    }
    // -O overrides what the specification carries.
    let over = encode_bytes(
        &data,
        "sg:2 quantize=q8",
        &["quantize=f32"],
        &dir.join("o.plf"),
    );
    let plain = encode_bytes(&data, "sg:2", &[], &dir.join("p.plf"));
    assert!(over == plain, "-O quantize=f32 over `sg:2 quantize=q8`");
    assert!(plain != encode_bytes(&data, "sg:2 quantize=q8", &[], &dir.join("q.plf")));
}
