//! A renderer links `plf-core` (without `parallel`), one backend and `plf-io` without its
//! `capture` feature: that set must not pull in the image decoder, the ray caster or a thread
//! pool (`.ci/run` also builds and lints it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn tree(package: &str, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--offline", "-e", "normal", "-p", package])
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn a_renderers_dependency_set_has_no_image_decoder_and_no_ray_caster() {
    let lean = tree("plf-io", &["--no-default-features"]);
    for heavy in ["parry3d", "image v", "rayon"] {
        assert!(
            !lean.contains(heavy),
            "plf-io without `capture` depends on {heavy}:\n{lean}"
        );
    }
    for backend in ["plf-svd", "plf-sh"] {
        let t = tree(backend, &[]);
        assert!(!t.contains("rayon"), "{backend} depends on rayon:\n{t}");
    }
    // The check can see them: with the default features they are there.
    let full = tree("plf-io", &[]);
    assert!(
        full.contains("parry3d") && full.contains("image v") && full.contains("rayon"),
        "{full}"
    );
}
