//! The hostile and careless cases of the hardening issue, replayed through the `plf-eval`
//! binary from a temporary folder, so that none comes back: outputs that alias inputs, special
//! files as outputs, half-written datasets, silent garbage, absurd sizes, unhelpful errors and
//! lax readers. Each case checks the exit status, the message and that nothing was destroyed.
//! Absurd sizes run under an address-space limit (`ulimit -v`, 1 GiB), so an allocation that
//! grows instead of refusing fails the test instead of the machine.
#![allow(clippy::unwrap_used)]

use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_plf-eval");

/// Generous bound for a refusal that must come at once (an error, not work or a hang).
const PROMPT: Duration = Duration::from_secs(10);

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes")
}

/// The reference sphere, reduced to `points` points and 24 cameras, written into `dir`.
fn small_scene(dir: &Path, name: &str, points: usize, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(scenes().join("sphere.toml"))
        .unwrap()
        .replace("points = 4902", &format!("points = {points}"))
        .replace("count = 144", "count = 24");
    let p = dir.join(name);
    std::fs::write(&p, edit(text)).unwrap();
    p
}

/// Run the binary in `dir` with `args` under a 1 GiB address-space limit and a watchdog;
/// returns the output and the wall time.
fn run_in(dir: &Path, args: &[&str]) -> (Output, Duration) {
    run_limited(dir, args, "ulimit -v 1048576; ")
}

fn run_limited(dir: &Path, args: &[&str], prefix: &str) -> (Output, Duration) {
    let mut script = format!("{prefix}exec \"$0\"");
    for i in 1..=args.len() {
        script.push_str(&format!(" \"${{{i}}}\""));
    }
    let t = Instant::now();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(&script)
        .arg(BIN)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Watchdog: a hang is a failure, not a stuck suite.
    let deadline = Instant::now() + Duration::from_secs(120);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("plf-eval {args:?} hung");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    (out, t.elapsed())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `plf-eval encode INPUT --backend BACKEND -o OUT -q` and any `extra` flags.
fn encode<'a>(input: &'a str, backend: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["encode", input, "--backend", backend, "-o", out, "-q"];
    args.extend_from_slice(extra);
    args
}

/// The command fails promptly with a message containing every one of `needles`, no panic, and
/// the exit code of an error's category (2 usage, 3 input, 4 I/O).
#[track_caller]
fn refused(dir: &Path, args: &[&str], needles: &[&str]) -> String {
    let (o, t) = run_in(dir, args);
    let e = stderr(&o);
    assert!(
        matches!(o.status.code(), Some(2..=4)),
        "{args:?} should fail with exit 2, 3 or 4: {:?} {e}",
        o.status.code()
    );
    assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    for n in needles {
        assert!(e.contains(n), "{args:?}: `{n}` not in: {e}");
    }
    assert!(t < PROMPT, "{args:?} took {t:?} to refuse");
    e
}

#[track_caller]
fn ok(dir: &Path, args: &[&str]) -> Output {
    let (o, _) = run_in(dir, args);
    assert!(o.status.success(), "{args:?} failed: {}", stderr(&o));
    o
}

/// A dataset written by `simulate` (24 views of a 300-point sphere), and its folder.
fn dataset(dir: &Path) -> PathBuf {
    let scene = small_scene(dir, "ds.toml", 300, |t| t);
    ok(
        dir,
        &["simulate", scene.to_str().unwrap(), "-o", "ds", "-q"],
    );
    dir.join("ds")
}

/// Rewrite a dataset's train transforms with `edit` (the manifest then disagrees, so these
/// cases read it with --no-manifest, as a hand-made dataset).
fn edit_transforms(ds: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = ds.join("transforms_train.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn outputs_equal_to_an_input_are_refused_and_the_input_is_unchanged() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let scene = small_scene(dir, "s.toml", 200, |t| t);
    let before = std::fs::read(&scene).unwrap();
    std::os::unix::fs::symlink("s.toml", dir.join("link.toml")).unwrap();
    std::fs::hard_link(&scene, dir.join("hard.toml")).unwrap();
    for out in ["s.toml", "./s.toml", "link.toml", "hard.toml"] {
        refused(
            dir,
            &encode("s.toml", "sh:2:320", out, &[]),
            &["refused as an output", "destroy the input"],
        );
    }
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    ok(dir, &encode("s.toml", "sh:2:320", "f.plf", &[]));
    let field = std::fs::read(dir.join("f.plf")).unwrap();
    std::os::unix::fs::symlink("f.plf", dir.join("f_link.plf")).unwrap();
    for out in ["f.plf", "f_link.plf"] {
        refused(
            dir,
            &["export", "f.plf", "--format", "3dgs", "-o", out],
            &["destroy the input"],
        );
    }
    assert_eq!(std::fs::read(dir.join("f.plf")).unwrap(), field);
    // A dataset's own files, and a dataset folder over its scene's folder.
    let ds = dataset(dir);
    refused(
        dir,
        &encode("ds", "sh:2:320", "ds/points.ply", &[]),
        &["destroy the input"],
    );
    refused(
        dir,
        &["capture", "ds", "-o", "ds/train/r_000.png"],
        &["destroy the input"],
    );
    refused(
        dir,
        &["simulate", "s.toml", "-o", ".", "-q"],
        &["holds the input"],
    );
    assert!(ds.join("points.ply").is_file());
}

#[test]
fn special_files_as_outputs_are_refused_and_stay_what_they_were() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 200, |t| t);
    let fifo = dir.join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let mut outs = vec![fifo.clone()];
    // A twin of /dev/null (needs root, as CI is); /dev/null itself is refused either way.
    let twin = dir.join("null_twin");
    if Command::new("mknod")
        .args([twin.to_str().unwrap(), "c", "1", "3"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
    {
        outs.push(twin.clone());
    }
    outs.push("/dev/null".into());
    for out in &outs {
        refused(
            dir,
            &encode("s.toml", "sh:2:320", out.to_str().unwrap(), &[]),
            &["refused as an output", "only a regular file is replaced"],
        );
        let t = std::fs::metadata(out).unwrap().file_type();
        assert!(
            t.is_fifo() || t.is_char_device(),
            "{} was replaced",
            out.display()
        );
    }
    // Reading a FIFO with no writer, or a device, is refused at once instead of hanging.
    refused(dir, &["inspect", "fifo"], &["FIFO", "not a regular file"]);
    refused(dir, &["inspect", "/dev/zero"], &["character device"]);
    refused(
        dir,
        &encode("/dev/zero", "sh:2:320", "x.plf", &[]),
        &["character device"],
    );
    let mesh = small_scene(dir, "mesh.toml", 200, |_| {
        std::fs::read_to_string(scenes().join("bunny.toml")).unwrap()
    });
    let text = std::fs::read_to_string(&mesh).unwrap();
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("path") {
                "path = \"/dev/zero\""
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&mesh, text).unwrap();
    refused(
        dir,
        &["simulate", "mesh.toml", "-q"],
        &["/dev/zero", "character device"],
    );
}

#[test]
fn a_killed_simulate_leaves_no_dataset_that_capture_accepts() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Large images, so the writer is still busy when it is killed.
    small_scene(dir, "big.toml", 300, |t| {
        t.replace("width = 96", "width = 2048")
            .replace("height = 96", "height = 2048")
    });
    let kill_mid_write = |out: &str| {
        let mut child = Command::new(BIN)
            .args(["simulate", "big.toml", "-o", out, "-q"])
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(600));
        assert!(
            child.try_wait().unwrap().is_none(),
            "the writer finished before the kill"
        );
        child.kill().unwrap();
        child.wait().unwrap();
    };
    // A fresh dataset: nothing at the path, so capture refuses.
    kill_mid_write("fresh");
    refused(dir, &["capture", "fresh", "-o", "f.plfs"], &["fresh"]);
    assert!(!dir.join("fresh/points.ply").exists());
    // Over an earlier dataset: the earlier one stays whole and captures as before.
    let ds = dataset(dir);
    ok(dir, &["capture", "ds", "-o", "before.plfs"]);
    kill_mid_write("ds");
    ok(dir, &["capture", "ds", "-o", "after.plfs"]);
    assert_eq!(
        std::fs::read(dir.join("before.plfs")).unwrap(),
        std::fs::read(dir.join("after.plfs")).unwrap()
    );
    // A dataset mixing files of two runs (the old failure mode) disagrees with its manifest.
    let other = small_scene(dir, "other.toml", 300, |t| {
        t.replace("seed = 1", "seed = 2")
            .replace("radius = 1.0", "radius = 0.9")
    });
    ok(
        dir,
        &["simulate", other.to_str().unwrap(), "-o", "other", "-q"],
    );
    std::fs::copy(dir.join("other/points.ply"), ds.join("points.ply")).unwrap();
    refused(
        dir,
        &encode("ds", "sh:2:320", "x.plf", &[]),
        &["points.ply", "manifest"],
    );
    // No manifest at all: refused unless the dataset is declared hand-made.
    std::fs::remove_file(dir.join("other/plf-manifest.json")).unwrap();
    refused(
        dir,
        &["capture", "other", "-o", "o.plfs"],
        &["manifest", "--no-manifest"],
    );
    ok(dir, &["capture", "other", "-o", "o.plfs", "--no-manifest"]);
}

/// An edit of a transforms file.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn datasets_whose_cameras_see_nothing_or_disagree_with_their_images_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let ds = dataset(dir);
    let pristine = std::fs::read(ds.join("transforms_train.json")).unwrap();
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["camera_angle_x"] = 1e-6.into()),
            "no point was seen by any camera",
        ),
        (
            Box::new(|v| v["frames"] = serde_json::json!([])),
            "`frames` is empty",
        ),
        (Box::new(|v| v["w"] = 0.into()), "w = 0"),
        (Box::new(|v| v["h"] = 0.into()), "h = 0"),
        (
            Box::new(|v| v["cx"] = 1e30.into()),
            "no point was seen by any camera",
        ),
        (Box::new(|v| v["w"] = 10.into()), "says w = 10"),
        (
            Box::new(|v| v["camera_angle_x"] = (-1.0).into()),
            "camera_angle_x",
        ),
        (
            Box::new(|v| v["frames"][0]["file_path"] = "../elsewhere/r_000".into()),
            "leaves the dataset folder",
        ),
        (
            Box::new(|v| v["frames"][0]["file_path"] = "/etc/passwd".into()),
            "leaves the dataset folder",
        ),
    ];
    for (edit, needle) in cases {
        std::fs::write(ds.join("transforms_train.json"), &pristine).unwrap();
        edit_transforms(&ds, edit);
        refused(
            dir,
            &encode("ds", "sh:2:320", "x.plf", &["--no-manifest"]),
            &[needle],
        );
        assert!(!dir.join("x.plf").exists());
    }
    // --allow-outside reads a file_path outside the folder (here: the same image by ../).
    std::fs::write(ds.join("transforms_train.json"), &pristine).unwrap();
    edit_transforms(&ds, |v| {
        v["frames"][0]["file_path"] = "../ds/train/r_000".into()
    });
    ok(
        dir,
        &[
            "capture",
            "ds",
            "-o",
            "a.plfs",
            "--no-manifest",
            "--allow-outside",
        ],
    );
    // Most points unseen: a warning with the count (two cameras on one side).
    std::fs::write(ds.join("transforms_train.json"), &pristine).unwrap();
    edit_transforms(&ds, |v| {
        let f = v["frames"].as_array().unwrap()[..1].to_vec();
        v["frames"] = f.into();
    });
    let o = ok(dir, &["capture", "ds", "-o", "w.plfs", "--no-manifest"]);
    let e = stderr(&o);
    assert!(
        e.contains("warning") && e.contains("were seen by no camera"),
        "{e}"
    );
    // The simulator warns by the same rule: a 1-degree field of view sees few points.
    small_scene(dir, "narrow.toml", 300, |t| {
        t.replace("fov_deg = 30.0", "fov_deg = 1.0")
    });
    let o = ok(dir, &["simulate", "narrow.toml", "-q"]);
    let e = stderr(&o);
    assert!(
        e.contains("warning") && e.contains("are seen by no camera"),
        "{e}"
    );
}

#[test]
fn scene_numbers_are_checked_for_finiteness_and_range_with_field_and_line() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let first = |t: String, from: &str, to: &str| t.replacen(from, to, 1);
    let cases: Vec<(String, &[&str])> = vec![
        (
            first(
                std::fs::read_to_string(scenes().join("sphere.toml")).unwrap(),
                "position = [3.76, 0.0, 1.37]",
                "position = [nan, 0.0, 1.37]",
            ),
            &[
                "bad.toml:20",
                "lights[0].position[0]",
                "not a finite number",
            ],
        ),
        (
            first(
                std::fs::read_to_string(scenes().join("sphere.toml")).unwrap(),
                "albedo = [0.8, 0.8, 0.8]",
                "albedo = [-0.2, 0.8, 0.8]",
            ),
            &["bad.toml:14", "material.albedo", "[0, 1]"],
        ),
        (
            first(
                std::fs::read_to_string(scenes().join("sphere.toml")).unwrap(),
                "target = [0.0, 0.0, 0.0]",
                "target = [0.0, inf, 0.0]",
            ),
            &["lights[0].target[1]", "not a finite number"],
        ),
        (
            first(
                std::fs::read_to_string(scenes().join("sphere.toml")).unwrap(),
                "exponent = 50.0",
                "exponent = 1e39",
            ),
            &["material.exponent", "f32"],
        ),
    ];
    for (text, needles) in cases {
        std::fs::write(dir.join("bad.toml"), text).unwrap();
        refused(dir, &["simulate", "bad.toml", "-q"], needles);
        refused(dir, &encode("bad.toml", "sh:2:320", "x.plf", &[]), needles);
    }
}

#[test]
fn absurd_sizes_are_refused_with_the_estimate_promptly_and_in_little_memory() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    for n in ["18446744073709551615", "1000000000000"] {
        refused(
            dir,
            &["bench", "--points", n],
            &["--points", "would need about", "of memory"],
        );
    }
    let counts = [
        ("count = 24", "count = 1000000000", "cameras.count"),
        ("cameras = 8", "cameras = 1000000000", "heldout.cameras"),
        (
            "directions = 16",
            "directions = 1000000000",
            "heldout.directions",
        ),
    ];
    for (from, to, field) in counts {
        small_scene(dir, "huge.toml", 4902, |t| t.replacen(from, to, 1));
        refused(
            dir,
            &["simulate", "huge.toml", "-q"],
            &[field, "would need about"],
        );
        refused(
            dir,
            &encode("huge.toml", "sh:2:320", "x.plf", &[]),
            &[field, "would need about"],
        );
    }
    let cup = std::fs::read_to_string(scenes().join("cup.toml"))
        .unwrap()
        .replace("segments = 96", "segments = 1000000000");
    std::fs::write(dir.join("cup.toml"), cup).unwrap();
    refused(
        dir,
        &["simulate", "cup.toml", "-q"],
        &["geometry.segments", "would need about"],
    );
    // A PLY header announcing more vertices than the file holds.
    std::fs::write(
        dir.join("huge.ply"),
        "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .unwrap();
    let mesh_scene = std::fs::read_to_string(scenes().join("bunny.toml"))
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("path") {
                "path = \"huge.ply\""
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("mesh.toml"), mesh_scene).unwrap();
    refused(
        dir,
        &["simulate", "mesh.toml", "-q"],
        &["huge.ply", "4000000000"],
    );
}

/// Rewrite the CRC-32 at the end of a `.plf` after an edit, so that the reader reaches the
/// payload.
fn fix_crc(bytes: &mut [u8]) {
    let end = bytes.len() - 4;
    let crc = crc32fast::hash(&bytes[..end]);
    bytes[end..].copy_from_slice(&crc.to_le_bytes());
}

/// Offset of the payload and its length in a `.plf` (docs/FORMAT.md).
fn payload_range(bytes: &[u8]) -> (usize, usize) {
    let hlen = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let n = u64::from_le_bytes(bytes[16..24].try_into().unwrap()) as usize;
    let at = 16 + hlen + 24 * n;
    let plen = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    (at + 8, plen)
}

#[test]
fn errors_name_what_is_wrong_and_where_in_the_users_terms() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 200, |t| t);
    ok(dir, &encode("s.toml", "svd:8x8:20%", "f.plf", &[]));
    let good = std::fs::read(dir.join("f.plf")).unwrap();
    // A payload that does not decode: the message gives the byte offset, not a bare
    // "Serde Deserialization Error".
    let (at, len) = payload_range(&good);
    let mut bad = good.clone();
    bad.truncate(at + len / 2);
    bad.extend_from_slice(&[0xff; 4]);
    let plen = (bad.len() - at - 4) as u64;
    bad[at - 8..at].copy_from_slice(&plen.to_le_bytes());
    fix_crc(&mut bad);
    std::fs::write(dir.join("bad.plf"), &bad).unwrap();
    let e = refused(
        dir,
        &["inspect", "bad.plf"],
        &["bad.plf", "does not decode as `svd`", "payload byte"],
    );
    assert!(!e.contains("Serde Deserialization Error"), "{e}");
    // Trailing bytes inside the payload.
    let mut trail = good.clone();
    trail.splice(at + len..at + len, [0u8; 3]);
    trail[at - 8..at].copy_from_slice(&((len + 3) as u64).to_le_bytes());
    fix_crc(&mut trail);
    std::fs::write(dir.join("trail.plf"), &trail).unwrap();
    refused(
        dir,
        &["inspect", "trail.plf"],
        &["3 unexpected bytes after the `svd` data"],
    );
    // Version 0 is not "newer".
    let mut v0 = good.clone();
    v0[8..12].copy_from_slice(&0u32.to_le_bytes());
    std::fs::write(dir.join("v0.plf"), &v0).unwrap();
    let e = refused(dir, &["inspect", "v0.plf"], &["version 0 does not exist"]);
    assert!(!e.contains("newer"), "{e}");
    // A least-squares damping that overflows names the damping, not a sentinel point.
    let e = refused(
        dir,
        &encode(
            "s.toml",
            "sh:2:320",
            "x.plf",
            &["-O", "fit=least-squares,damping=1e308"],
        ),
        &["damping", "too large"],
    );
    assert!(!e.contains("18446744073709551615"), "{e}");
    // A missing output folder names the user's path, not the temporary file.
    let e = refused(
        dir,
        &encode("s.toml", "sh:2:320", "no/such/x.plf", &[]),
        &["no/such/x.plf"],
    );
    assert!(!e.contains(".plf-tmp-"), "{e}");
}

#[test]
fn readers_refuse_non_finite_stored_parameters_and_commands_validate_their_inputs() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 200, |t| t);
    ok(
        dir,
        &encode(
            "s.toml",
            "sh:2:320",
            "ls.plf",
            &["-O", "fit=least-squares,damping=0.125"],
        ),
    );
    // The stored damping (0.125 as f64) replaced by NaN, the checksum made right.
    let mut b = std::fs::read(dir.join("ls.plf")).unwrap();
    let needle = 0.125f64.to_le_bytes();
    let (at, len) = payload_range(&b);
    let k = b[at..at + len]
        .windows(8)
        .position(|w| w == needle)
        .unwrap()
        + at;
    b[k..k + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    fix_crc(&mut b);
    std::fs::write(dir.join("nan.plf"), &b).unwrap();
    refused(
        dir,
        &["inspect", "nan.plf"],
        &["damping", "not a finite value"],
    );
    // render validates its cameras as capture does.
    let ds = dataset(dir);
    let pristine = std::fs::read(ds.join("transforms_test.json")).unwrap();
    for a in [0.0, -1.0, 100.0] {
        let mut v: serde_json::Value = serde_json::from_slice(&pristine).unwrap();
        v["camera_angle_x"] = a.into();
        std::fs::write(dir.join("cams.json"), v.to_string()).unwrap();
        refused(
            dir,
            &["render", "ls.plf", "--cameras", "cams.json", "-o", "views"],
            &["camera_angle_x"],
        );
    }
    // score of a field with no points is an error, not "psnr_db": "inf".
    let empty = plf_io::Field {
        points: plf_core::PointCloud::default(),
        representation: Box::new(
            plf_sh::ShField::from_parts(
                plf_color::ChannelPlan::rgb(2),
                plf_sh::ShFit::Projection,
                plf_sh::BandWindow::None,
                plf_sh::SphereLayout::FaceCentres,
                2,
                Vec::new(),
            )
            .unwrap(),
        ),
        source: "empty".into(),
        encoding: plf_color::ColorEncoding::Display,
    };
    plf_io::write_field(&dir.join("empty.plf"), &empty).unwrap();
    refused(dir, &["score", "empty.plf", "s.toml"], &["no points"]);
}

#[test]
fn untrusted_text_is_shown_escaped() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 200, |t| {
        t.replace("name = \"sphere\"", "name = \"evil\\u001b[2J\\u009b31m\"")
    });
    ok(dir, &encode("s.toml", "sh:2:320", "f.plf", &[]));
    for args in [vec!["inspect", "f.plf"], vec!["inspect", "f.plf", "--json"]] {
        let o = ok(dir, &args);
        let text = String::from_utf8(o.stdout).unwrap();
        assert!(
            !text.chars().any(|c| c.is_control() && c != '\n'),
            "{args:?}: raw control characters in {text:?}"
        );
        assert!(text.contains("evil"), "{text}");
    }
    // Error messages quoting file contents are escaped too.
    small_scene(dir, "e.toml", 200, |t| {
        t.replace("kind = \"spot\"", "kind = \"sp\\u001b[2Jot\"")
    });
    // The parser quotes the bad kind; it reaches the terminal escaped.
    let e = refused(dir, &["simulate", "e.toml", "-q"], &["sp\\u{1b}[2Jot"]);
    assert!(!e.contains('\u{1b}'), "{e}");
}

#[test]
fn written_files_take_the_umask_and_stale_temporaries_are_removed() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 200, |t| t);
    let stale = dir.join(".plf-tmp-killed");
    std::fs::write(&stale, vec![0u8; 4096]).unwrap();
    let old = std::time::SystemTime::now() - Duration::from_secs(2 * 3600);
    std::fs::File::options()
        .write(true)
        .open(&stale)
        .unwrap()
        .set_modified(old)
        .unwrap();
    let fresh = dir.join(".plf-tmp-running");
    std::fs::write(&fresh, b"x").unwrap();
    for (umask, mode) in [("022", 0o644), ("077", 0o600), ("002", 0o664)] {
        let out = format!("u{umask}.plf");
        let (o, _) = run_limited(
            dir,
            &encode("s.toml", "sh:2:320", &out, &[]),
            &format!("umask {umask}; "),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let m = std::fs::metadata(dir.join(&out))
            .unwrap()
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(m, mode, "umask {umask}");
    }
    assert!(!stale.exists(), "a stale temporary of ours is left");
    assert!(
        fresh.exists(),
        "a fresh temporary (another writer's) was removed"
    );
}

#[test]
fn the_exit_code_says_the_category_of_the_error() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    small_scene(dir, "s.toml", 50, |t| t);
    std::fs::write(dir.join("bad.toml"), "name = 3\n").unwrap();
    let code = |args: &[&str]| run_in(dir, args).0.status.code();
    // Usage: a malformed specification, or an option no backend has.
    assert_eq!(code(&encode("s.toml", "svd:9", "x.plf", &[])), Some(2));
    assert_eq!(
        code(&encode(
            "s.toml",
            "sh:2:320",
            "x.plf",
            &["-O", "lookup=bilinear"]
        )),
        Some(2)
    );
    // Input: a scene file that does not parse.
    assert_eq!(code(&encode("bad.toml", "sh:2:320", "x.plf", &[])), Some(3));
    // I/O: a field that is not there.
    assert_eq!(code(&["inspect", "missing.plf"]), Some(4));
    assert!(!dir.join("x.plf").exists());
}
