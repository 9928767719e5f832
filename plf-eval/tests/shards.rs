//! Sharded encoding through the binary: `encode --shard I/N` for every I, then `merge`, writes
//! the file the unsharded `encode` writes, byte for byte, for a scene, a captured dataset and
//! a samples file, for every backend and for field-wide steps (8-bit codes, a codebook, an
//! adaptive budget); a part missing, doubled, foreign or damaged is refused by name.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_plf-eval");

fn scene() -> PathBuf {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/sphere.toml"
    ))
    .to_path_buf()
}

fn run(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn ok(args: &[&str], dir: &Path) {
    let o = run(args, dir);
    assert!(
        o.status.success(),
        "plf-eval {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn fails_naming(args: &[&str], dir: &Path, needles: &[&str]) {
    let o = run(args, dir);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "plf-eval {} succeeded", args.join(" "));
    for n in needles {
        assert!(
            err.contains(n),
            "plf-eval {}: {err} lacks {n}",
            args.join(" ")
        );
    }
}

/// Encode `input` whole and in `shards` shards (merged from the parts given in reverse order),
/// with `extra` flags; assert the two files are identical.
fn assert_shards_merge_to_the_whole(input: &str, backend: &[&str], shards: u32, dir: &Path) {
    let mut whole = vec!["encode", input, "--quiet", "-o", "whole.plf"];
    whole.extend_from_slice(backend);
    ok(&whole, dir);
    let mut parts = Vec::new();
    for i in 0..shards {
        let shard = format!("{i}/{shards}");
        let out = format!("part{i}.plfpart");
        let mut a = vec!["encode", input, "--quiet", "--shard", &shard, "-o", &out];
        a.extend_from_slice(backend);
        ok(&a, dir);
        parts.push(out);
    }
    let mut m = vec!["merge", "-o", "merged.plf"];
    m.extend(parts.iter().rev().map(String::as_str));
    ok(&m, dir);
    let (a, b) = (
        std::fs::read(dir.join("whole.plf")).unwrap(),
        std::fs::read(dir.join("merged.plf")).unwrap(),
    );
    assert!(
        a == b,
        "{input} {backend:?} in {shards} shards: the merged file ({} bytes) differs from the whole ({} bytes)",
        b.len(),
        a.len()
    );
    for p in parts {
        std::fs::remove_file(dir.join(p)).unwrap();
    }
}

#[test]
fn shards_of_a_scene_merge_to_the_unsharded_file_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene();
    let s = s.to_str().unwrap();
    for backend in [
        &["--backend", "sh:4:2560"][..],
        &[
            "--backend",
            "sh:3:2560",
            "-O",
            "quantize=q6,budget=auto:0.5",
        ],
        &["--backend", "sh:3:2560", "-O", "codebook=64"],
        &["--backend", "svd:20x20:20%", "--color", "yiq"],
        &["--backend", "svd:20x20:20%", "-O", "budget=auto:0.5"],
        &["--backend", "sg:2", "-O", "quantize=q8"],
    ] {
        assert_shards_merge_to_the_whole(s, backend, 4, dir.path());
    }
    // More shards than chunks, uneven ranges, and a layout chosen at merge.
    assert_shards_merge_to_the_whole(
        s,
        &["--backend", "sh:2:2560", "--chunk-points", "300"],
        7,
        dir.path(),
    );
    ok(
        &[
            "encode",
            s,
            "--backend",
            "sh:2:2560",
            "--quiet",
            "--points",
            "compact",
            "--compress",
            "zstd",
            "-o",
            "whole_c.plf",
        ],
        dir.path(),
    );
    for i in 0..3 {
        ok(
            &[
                "encode",
                s,
                "--backend",
                "sh:2:2560",
                "--quiet",
                "--shard",
                &format!("{i}/3"),
                "-o",
                &format!("c{i}.plfpart"),
            ],
            dir.path(),
        );
    }
    ok(
        &[
            "merge",
            "c0.plfpart",
            "c1.plfpart",
            "c2.plfpart",
            "--points",
            "compact",
            "--compress",
            "zstd",
            "-o",
            "merged_c.plf",
        ],
        dir.path(),
    );
    assert_eq!(
        std::fs::read(dir.path().join("whole_c.plf")).unwrap(),
        std::fs::read(dir.path().join("merged_c.plf")).unwrap()
    );
}

#[test]
fn shards_of_a_capture_and_of_a_samples_file_merge_to_the_unsharded_file() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene();
    ok(
        &["simulate", s.to_str().unwrap(), "-o", "ds", "--quiet"],
        dir.path(),
    );
    for backend in [
        &["--backend", "sh:3:2560"][..],
        &["--backend", "svd:20x20:20%"],
    ] {
        assert_shards_merge_to_the_whole("ds", backend, 4, dir.path());
    }
    ok(&["capture", "ds", "-o", "s.plfs"], dir.path());
    assert_shards_merge_to_the_whole("s.plfs", &["--backend", "sg:1"], 3, dir.path());
}

#[test]
fn a_part_missing_doubled_foreign_or_damaged_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = scene();
    let s = s.to_str().unwrap();
    for i in 0..3 {
        ok(
            &[
                "encode",
                s,
                "--backend",
                "sh:2:2560",
                "--quiet",
                "--shard",
                &format!("{i}/3"),
                "-o",
                &format!("p{i}.plfpart"),
            ],
            d,
        );
    }
    fails_naming(
        &["merge", "p0.plfpart", "p2.plfpart", "-o", "m.plf"],
        d,
        &["shard 1", "missing"],
    );
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "p1.plfpart",
            "p1.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["p1.plfpart", "both shard 1"],
    );
    // Another input: the same scene with another light.
    let text = std::fs::read_to_string(s).unwrap();
    let other = d.join("other.toml");
    let changed = text.replacen(
        "intensity = [14.0, 0.0, 0.0]",
        "intensity = [10.0, 0.0, 0.0]",
        1,
    );
    assert_ne!(
        changed, text,
        "the scene file has a light intensity to change"
    );
    std::fs::write(&other, changed).unwrap();
    ok(
        &[
            "encode",
            "other.toml",
            "--backend",
            "sh:2:2560",
            "--quiet",
            "--shard",
            "1/3",
            "-o",
            "o1.plfpart",
        ],
        d,
    );
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "o1.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["o1.plfpart", "input"],
    );
    // Another backend, another shard count.
    ok(
        &[
            "encode",
            s,
            "--backend",
            "sh:3:2560",
            "--quiet",
            "--shard",
            "1/3",
            "-o",
            "b1.plfpart",
        ],
        d,
    );
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "b1.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["b1.plfpart", "backend"],
    );
    ok(
        &[
            "encode",
            s,
            "--backend",
            "sh:2:2560",
            "--quiet",
            "--shard",
            "1/4",
            "-o",
            "n1.plfpart",
        ],
        d,
    );
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "n1.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["n1.plfpart", "shard count"],
    );
    // Damaged: a bit flipped, truncated, not a part at all.
    let mut bytes = std::fs::read(d.join("p1.plfpart")).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x04;
    std::fs::write(d.join("flip.plfpart"), &bytes).unwrap();
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "flip.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["flip.plfpart", "checksum"],
    );
    std::fs::write(d.join("cut.plfpart"), &bytes[..at]).unwrap();
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "cut.plfpart",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["cut.plfpart"],
    );
    fails_naming(
        &[
            "merge",
            "p0.plfpart",
            "other.toml",
            "p2.plfpart",
            "-o",
            "m.plf",
        ],
        d,
        &["other.toml", "not a part file"],
    );
    assert!(
        !d.join("m.plf").exists(),
        "a refused merge wrote its output"
    );
    // Flags that belong to merge, and malformed shards.
    fails_naming(
        &[
            "encode",
            s,
            "--backend",
            "sh:2:2560",
            "--shard",
            "0/2",
            "--compress",
            "zstd",
            "-o",
            "x.plfpart",
        ],
        d,
        &["merge"],
    );
    for bad in ["2/2", "1", "a/b", "0/0", "-1/3"] {
        fails_naming(
            &[
                "encode",
                s,
                "--backend",
                "sh:2:2560",
                "--shard",
                bad,
                "-o",
                "x.plfpart",
            ],
            d,
            &["--shard"],
        );
    }
}

#[test]
fn the_fuzz_seeds_of_the_merge_are_fits_that_assemble() {
    // fuzz/seeds/assemble_fits: the first byte picks the spec as the fuzz target does.
    let specs = ["svd:20x20:20%", "sh:2:2560", "sg:2"];
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fuzz/seeds/assemble_fits"
    ));
    let mut seen = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let bytes = std::fs::read(entry.unwrap().path()).unwrap();
        let spec = specs[usize::from(bytes[0]) % specs.len()];
        let e = plf_eval::backends::parse_spec(spec, &Default::default()).unwrap();
        let repr = e.assemble(&[&bytes[1..]]).unwrap();
        assert!(repr.point_count() > 0, "{spec}");
        seen |= 1 << bytes[0];
    }
    assert_eq!(seen, 0b111, "a seed for each backend");
}
