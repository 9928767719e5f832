//! Golden files: `.plf` files written by the code of every format version, with the colours
//! that code reconstructed from them, and samples files (`.plfs`) of every version with their
//! contents as that code read them (`tests/golden/README.md` says which commit wrote each and
//! with which command). Today's readers must read every one of them to the same colours and
//! samples, and today's writers must write the current versions' goldens again byte for byte,
//! so that a change to the stored form without a new format version fails here.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use plf_core::glam::Vec3;
use plf_io::plf::{Field, WriteOptions, from_bytes, header_from_bytes, to_bytes_with};
use plf_io::samples::{SAMPLES_VERSION, read_samples, write_samples};
use serde::Deserialize;

/// `tests/golden/golden.json`.
#[derive(Deserialize)]
struct Manifest {
    /// The eyes every file's colours were reconstructed for, in world coordinates.
    eyes: Vec<[f32; 3]>,
    files: Vec<Golden>,
    samples: Vec<GoldenSamples>,
}

#[derive(Deserialize)]
struct GoldenSamples {
    /// The `.plfs` file, in `tests/golden`.
    file: String,
    /// The samples format version it was written at.
    version: u32,
    /// The commit whose `plf-eval` wrote it and printed its contents.
    written_by: String,
    /// How (run in `tests/golden` with that commit's binary).
    command: String,
    /// What its values mean, as the reader reports it (`linear` or `display`).
    encoding: String,
    /// Its contents: per point a row `point,x,y,z,nx,ny,nz`, then one row
    /// `sample,dx,dy,dz,r,g,b` per sample of it.
    contents: String,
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

/// How far a colour may move between the kernel that recorded it and today's: one rounding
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
    for v in 1..=SAMPLES_VERSION {
        assert!(
            m.samples.iter().any(|g| g.version == v),
            "no golden samples file of version {v} (tests/golden/README.md)"
        );
    }
    let mut listed: Vec<&str> = m
        .files
        .iter()
        .flat_map(|g| [g.file.as_str(), g.colours.as_str()])
        .chain(
            m.samples
                .iter()
                .flat_map(|g| [g.file.as_str(), g.contents.as_str()]),
        )
        .collect();
    listed.sort_unstable();
    let mut present: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| [".plf", ".plfs", ".csv"].iter().any(|e| n.ends_with(e)))
        .collect();
    present.sort_unstable();
    assert_eq!(listed, present, "tests/golden/golden.json lists every file");
    let made = m
        .files
        .iter()
        .map(|g| (&g.file, &g.written_by, &g.command))
        .chain(
            m.samples
                .iter()
                .map(|g| (&g.file, &g.written_by, &g.command)),
        );
    for (file, commit, command) in made {
        assert!(
            commit.len() >= 7 && commit.chars().all(|c| c.is_ascii_hexdigit()),
            "{file}: written_by names a commit"
        );
        assert!(command.starts_with("plf-eval "), "{file}");
    }
}

/// The contents of the golden samples file whose CSV is `name`: per point its position and
/// normal, and its samples' directions and values.
type Contents = Vec<([f32; 6], Vec<[f32; 6]>)>;

fn contents(name: &str) -> Contents {
    let text = std::fs::read_to_string(dir().join(name)).unwrap();
    let mut out: Contents = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let mut parts = line.split(',');
        let kind = parts.next().unwrap();
        let v: Vec<f32> = parts
            .map(|x| {
                x.parse()
                    .unwrap_or_else(|e| panic!("{name}:{}: {x:?}: {e}", i + 1))
            })
            .collect();
        let row: [f32; 6] = v
            .try_into()
            .unwrap_or_else(|_| panic!("{name}:{}: six numbers", i + 1));
        match kind {
            "point" => out.push((row, Vec::new())),
            "sample" => out
                .last_mut()
                .expect("a point before its samples")
                .1
                .push(row),
            other => panic!("{name}:{}: {other:?}", i + 1),
        }
    }
    out
}

/// Bit patterns, so that -0 and 0 differ and nothing is compared within a tolerance: a reader
/// does no arithmetic on the samples.
fn bits(rows: &[f32; 6]) -> [u32; 6] {
    rows.map(f32::to_bits)
}

#[test]
fn every_golden_samples_file_reads_to_the_samples_its_own_version_wrote() {
    let m = manifest();
    for g in &m.samples {
        let path = dir().join(&g.file);
        let bytes = std::fs::read(&path).unwrap();
        let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        assert_eq!(
            version, g.version,
            "{}: the version it was listed at",
            g.file
        );
        let file = read_samples(&path).unwrap_or_else(|e| panic!("{}: {e}", g.file));
        assert_eq!(file.encoding.to_string(), g.encoding, "{}", g.file);
        let want = contents(&g.contents);
        let set = &file.set;
        assert_eq!(set.point_count(), want.len(), "{}: points", g.file);
        for (p, (point, samples)) in want.iter().enumerate() {
            let (pos, n) = (set.points().positions()[p], set.points().normals()[p]);
            let got = [pos.x, pos.y, pos.z, n.x, n.y, n.z];
            assert_eq!(bits(&got), bits(point), "{}: point {p}", g.file);
            let (dirs, values) = set.point_samples(p);
            assert_eq!(dirs.len(), samples.len(), "{}: point {p}'s samples", g.file);
            for (s, ((d, v), want)) in dirs.iter().zip(values).zip(samples).enumerate() {
                let got = [d.x, d.y, d.z, v[0], v[1], v[2]];
                assert_eq!(
                    bits(&got),
                    bits(want),
                    "{} (written by {} with `{}`): point {p}, sample {s}",
                    g.file,
                    g.written_by,
                    g.command
                );
            }
        }
        // Written again by today's writer (at today's version), it reads back to the same
        // samples: the values bit for bit, the directions within a few roundings (a samples
        // file may hold directions of any length, which the reader normalises, so reading
        // normalises the read ones once more; hence also no byte-for-byte comparison here).
        let dir = tempfile::tempdir().unwrap();
        let again = dir.path().join(&g.file);
        write_samples(&again, set, &file.source, file.encoding).unwrap();
        let back = read_samples(&again).unwrap();
        assert_eq!(back.encoding, file.encoding, "{}: written again", g.file);
        assert_eq!(back.source, file.source, "{}: written again", g.file);
        for p in 0..set.point_count() {
            let ((d0, v0), (d1, v1)) = (set.point_samples(p), back.set.point_samples(p));
            assert!(v0 == v1, "{}: written again, point {p}'s values", g.file);
            assert_eq!(d0.len(), d1.len(), "{}: written again, point {p}", g.file);
            for (a, b) in d0.iter().zip(d1) {
                assert!(
                    (*a - *b).abs().max_element() <= 4.0 * f32::EPSILON,
                    "{}: written again, point {p}: direction {a} read back as {b}",
                    g.file
                );
            }
        }
    }
}
