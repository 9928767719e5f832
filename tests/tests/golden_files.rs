//! Golden files: `.plf` files written by the code of every format version, with the colours
//! that code reconstructed from them (`tests/golden/README.md` says which commit wrote each and
//! with which command). Today's reader must read every one of them to the same colours, and
//! today's writer must write the current version's goldens again byte for byte, so that a
//! change to the stored form without a new format version fails here.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use plf_core::glam::Vec3;
use plf_io::plf::{Field, WriteOptions, from_bytes, header_from_bytes, to_bytes_with};
use serde::Deserialize;

/// `tests/golden/golden.json`.
#[derive(Deserialize)]
struct Manifest {
    /// The eyes every file's colours were reconstructed for, in world coordinates.
    eyes: Vec<[f32; 3]>,
    files: Vec<Golden>,
}

#[derive(Deserialize)]
struct Golden {
    /// The `.plf` file, in `tests/golden`.
    file: String,
    /// The format version it was written at.
    version: u32,
    /// The commit whose `plf-eval` wrote it and reconstructed its colours.
    written_by: String,
    /// How (run in `tests/golden` with that commit's binary).
    command: String,
    /// Its colours: for each eye in turn, one `r,g,b` row per point in the file's order.
    colours: String,
}

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("golden")
}

fn manifest() -> Manifest {
    let text = std::fs::read_to_string(dir().join("golden.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn read(name: &str) -> (Vec<u8>, Field) {
    let bytes = std::fs::read(dir().join(name)).unwrap();
    let field = from_bytes(&bytes, &plf_eval::backends::registry())
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    (bytes, field)
}

/// The colours of the CSV `name`: rows of three decimals (shortest round trip, so they read
/// back to the bits that were printed).
fn expected(name: &str) -> Vec<[f32; 3]> {
    let text = std::fs::read_to_string(dir().join(name)).unwrap();
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let v: Vec<f32> = line
                .split(',')
                .map(|x| {
                    x.parse()
                        .unwrap_or_else(|e| panic!("{name}:{}: {x:?}: {e}", i + 1))
                })
                .collect();
            assert_eq!(v.len(), 3, "{name}:{}", i + 1);
            [v[0], v[1], v[2]]
        })
        .collect()
}

/// The stack of the thread the colours are reconstructed on: a renderer's worker thread may
/// have no more, and a batch kernel must fit in it in every build. (Unoptimised builds give
/// every value of a function's inlined code its own stack slot: the SH batch's frame had grown
/// to 11 MB there, and overflowed even a main thread's 8 MB; `tools/test` runs this test
/// unoptimised too.)
const STACK: usize = 1 << 20;

/// Every point's colour for each eye, by the batch kernel, on a thread of [`STACK`] bytes.
fn colours(field: &Field, eyes: &[[f32; 3]]) -> Vec<[f32; 3]> {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(STACK)
            .spawn_scoped(s, || {
                let mut all = Vec::new();
                for &eye in eyes {
                    let mut out = vec![[0.0f32; 3]; field.points.len()];
                    field
                        .representation
                        .reconstruct_all(&field.points, Vec3::from_array(eye), &mut out)
                        .unwrap();
                    all.extend(out);
                }
                all
            })
            .unwrap()
            .join()
            .unwrap()
    })
}

/// How far a colour may move between the kernel that recorded it and today's: a few roundings
/// of each of the at most `TERMS` products a colour sums (the kernels have been rewritten since
/// version 1, with the same arithmetic in another order), relative to the colour's own size.
/// The recorded display values are about 1 or below, and every golden's largest difference is
/// printed by the test when it runs with `--nocapture`.
const TERMS: f32 = 64.0;

fn tolerance(expected: f32) -> f32 {
    TERMS * f32::EPSILON * expected.abs().max(1.0)
}

#[test]
fn every_golden_file_reads_to_the_colours_its_own_version_reconstructed() {
    let m = manifest();
    assert!(
        m.eyes.len() >= 2,
        "the goldens are checked from several eyes"
    );
    for g in &m.files {
        let (bytes, field) = read(&g.file);
        let head = header_from_bytes(&bytes).unwrap();
        assert_eq!(
            head.version, g.version,
            "{}: the version it was listed at",
            g.file
        );
        let want = expected(&g.colours);
        let got = colours(&field, &m.eyes);
        assert_eq!(
            got.len(),
            want.len(),
            "{}: {} points for {} eyes against {} rows in {}",
            g.file,
            field.points.len(),
            m.eyes.len(),
            want.len(),
            g.colours
        );
        let mut worst = 0.0f32;
        for (row, (a, b)) in got.iter().zip(&want).enumerate() {
            for (x, y) in a.iter().zip(b) {
                let d = (x - y).abs();
                worst = worst.max(d);
                assert!(
                    d <= tolerance(*y),
                    "{} (written by {} with `{}`): eye {}, point {}: {a:?} read today, {b:?} \
                     reconstructed by the version that wrote it",
                    g.file,
                    g.written_by,
                    g.command,
                    row / field.points.len(),
                    row % field.points.len()
                );
            }
        }
        println!("{}: largest difference {worst:e}", g.file);
        // Written again by today's writer (at today's version), it reads back bit for bit.
        let options = WriteOptions {
            points: head.point_form,
            compression: head.compression,
            order: head.order,
        };
        let again = to_bytes_with(&field, g.file.as_ref(), &options).unwrap();
        let back = from_bytes(&again, &plf_eval::backends::registry()).unwrap();
        assert_eq!(colours(&back, &m.eyes), got, "{}: written again", g.file);
    }
}

#[test]
fn the_current_versions_golden_files_are_written_again_byte_for_byte() {
    let current: Vec<Golden> = manifest()
        .files
        .into_iter()
        .filter(|g| g.version == plf_io::plf::VERSION)
        .collect();
    assert!(!current.is_empty());
    for g in current {
        let (bytes, field) = read(&g.file);
        let head = header_from_bytes(&bytes).unwrap();
        let options = WriteOptions {
            points: head.point_form,
            compression: head.compression,
            order: head.order,
        };
        let again = to_bytes_with(&field, g.file.as_ref(), &options).unwrap();
        assert!(
            again == bytes,
            "{}: today's writer no longer writes the bytes of format version {} (written by {} \
             with `{}`): a change to what a file stores needs a new format version, a reader \
             of the old one and a golden file of the new one (tests/golden/README.md)",
            g.file,
            g.version,
            g.written_by,
            g.command
        );
    }
}

#[test]
fn every_format_version_has_golden_files_and_every_golden_file_is_listed() {
    let m = manifest();
    for v in 1..=plf_io::plf::VERSION {
        assert!(
            m.files.iter().any(|g| g.version == v),
            "no golden file of format version {v}: a new version adds the files its code \
             writes (tests/golden/README.md)"
        );
    }
    let mut listed: Vec<&str> = m
        .files
        .iter()
        .flat_map(|g| [g.file.as_str(), g.colours.as_str()])
        .collect();
    listed.sort_unstable();
    let mut present: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".plf") || n.ends_with(".csv"))
        .collect();
    present.sort_unstable();
    assert_eq!(listed, present, "tests/golden/golden.json lists every file");
    for g in &m.files {
        assert!(
            g.written_by.len() >= 7 && g.written_by.chars().all(|c| c.is_ascii_hexdigit()),
            "{}: written_by names a commit",
            g.file
        );
        assert!(g.command.starts_with("plf-eval "), "{}", g.file);
    }
}
