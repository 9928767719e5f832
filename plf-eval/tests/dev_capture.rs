//! The development capture (`data/mitsuba-teapot`: path-traced, noisy, self-shadowing), run
//! through the matrix as a user runs it: the baselines reproduce the capture's reference
//! figures, and the sample-faithful fits earn their bytes against them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

fn capture_dir() -> &'static Path {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/mitsuba-teapot"
    ))
}

#[test]
fn the_development_capture_matrix_reproduces_the_reference_figures_and_ranks_the_fits() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("m.toml");
    std::fs::write(
        &spec,
        r#"
        [[rows]]
        backend = "sh:4:2560"
        options = "fit=projection"
        [[rows]]
        backend = "sh:4:2560"
        [[rows]]
        backend = "sh:6:2560"
        options = "plan=Y:6,I:2,Q:2"
        [[rows]]
        backend = "svd:20x20:20%"
        options = "fill=delaunay"
        [[rows]]
        backend = "svd:20x20:20%"
        options = "color=rgb"
        "#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_plf-eval"))
        .args(["matrix"])
        .arg(capture_dir())
        .args(["--no-manifest", "--spec"])
        .arg(&spec)
        .arg("-o")
        .arg(&out)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    // The comparison sheet against the first held-out photograph (200 x 200): it and the best
    // row of each backend the spec runs (SH and SVD), their error images below.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("against the held-out photograph"),
        "{stderr}"
    );
    // Each render covers the photograph's foreground but for the inside of the body seen
    // through the lid's gap (98.5 % at this view; one radius for every point covered 96.4 %
    // of the held-out views' foreground on average).
    let covered: Vec<f64> = stderr
        .split("covers ")
        .skip(1)
        .map(|t| t.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(covered.len(), 2, "{stderr}");
    assert!(covered.iter().all(|&c| c >= 98.0), "{covered:?}");
    let sheet = image::open(out.join("comparison.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (3 * 200, 2 * 200));
    assert!(out.join("best_sh_error.png").exists() && out.join("truth.png").exists());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("matrix.json")).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let row = |label: &str| {
        rows.iter()
            .find(|r| r["label"] == label)
            .unwrap_or_else(|| panic!("no row {label}"))
    };
    let psnr = |label: &str| row(label)["psnr_heldout_db"].as_f64().unwrap();
    let bytes = |label: &str| row(label)["bytes_per_point"].as_f64().unwrap();
    assert_eq!(
        row("sh:4:2560 rgb")["heldout_views"],
        24,
        "averaged over the 24 views"
    );
    // The capture's README gives 23.4 dB for the mean colour and 25.3 dB for least squares of
    // order 2 on the samples (display values, mean over the held-out views): the matrix's
    // scoring reproduces them.
    let mean = psnr("baseline: mean colour");
    assert!((mean - 23.4).abs() < 0.3, "mean colour {mean}");
    let l2 = psnr("baseline: least-squares SH l=2 on the samples");
    assert!((l2 - 25.3).abs() < 0.3, "least squares l=2 {l2}");
    let l4 = psnr("baseline: least-squares SH l=4 on the samples");
    // The sample fit beats the paper's projection at the same bytes, and is not below the
    // plain least-squares baseline.
    let (paper, samples) = (psnr("sh:4:2560 rgb paper"), psnr("sh:4:2560 rgb"));
    assert!(
        samples > paper + 0.2,
        "sample fit {samples} vs paper {paper}"
    );
    assert!(samples > l4 - 0.05, "sample fit {samples} vs baseline {l4}");
    // YIQ with chroma budgets beats the best baseline at fewer bytes.
    let yiq = "sh:6:2560 Y:6,I:2,Q:2";
    assert!(
        psnr(yiq) > l4 + 0.3 && bytes(yiq) < bytes("sh:4:2560 rgb"),
        "{}",
        psnr(yiq)
    );
    // The least-squares grid fill: more accurate than the Delaunay fill, and no larger.
    let (delaunay, lsq) = (psnr("svd:20x20:20% rgb paper"), psnr("svd:20x20:20% rgb"));
    assert!(
        lsq > delaunay + 0.1,
        "least-squares fill {lsq} vs Delaunay {delaunay}"
    );
    assert!(bytes("svd:20x20:20% rgb") < 1.05 * bytes("svd:20x20:20% rgb paper"));
}
