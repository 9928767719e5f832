//! The .plf file: round trips for every backend and colour plan, and every damage refused by
//! its own error, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;

use plf_color::{ColorEncoding, ColorSpace};
use plf_core::glam::Vec3;
use plf_core::{Fitter, Registry, encode};
use plf_io::plf::{
    Compression, Field, MAGIC, PlfError, PointForm, WriteOptions, from_bytes, header_from_bytes,
    to_bytes, to_bytes_with,
};
use plf_io::{IoError, read_field, write_atomically, write_field};
use plf_sh::{ShField, ShFit, ShFitter, ShParams, ShQuantize};
use plf_svd::{Lookup, SvdFitter, SvdParams};
use plf_tests::sphere_samples;

fn registry() -> Registry {
    // The one backend list every program shares.
    plf_eval::backends::registry()
}

fn colour(i: usize, d: Vec3) -> [f32; 3] {
    [
        0.4 + 0.3 * d.x,
        0.5 + 0.1 * (i % 5) as f32 * d.y,
        (0.2 + d.z * d.z).min(1.0),
    ]
}

fn field_of<F: Fitter>(f: &F) -> Field
where
    F::Output: 'static,
{
    let set = sphere_samples(40, 80, colour);
    let (repr, _) = encode(&set, f, &|_| {}).unwrap();
    Field {
        points: set.points().clone(),
        representation: Box::new(repr),
        source: "test sphere".into(),
        encoding: ColorEncoding::Display,
    }
}

fn fields() -> Vec<Field> {
    let mut out = Vec::new();
    let mut linear = field_of(
        &SvdFitter::new(
            SvdParams::paper(8, 8, 10.0, ColorSpace::Rgb)
                .check()
                .unwrap(),
        )
        .unwrap(),
    );
    linear.encoding = ColorEncoding::Linear;
    out.push(linear);
    for space in [ColorSpace::Rgb, ColorSpace::Yiq] {
        out.push(field_of(
            &SvdFitter::new(SvdParams::paper(20, 20, 10.0, space).check().unwrap()).unwrap(),
        ));
        let mut p = SvdParams::paper(16, 24, 20.0, space);
        p.lookup = Lookup::Bilinear;
        out.push(field_of(&SvdFitter::new(p.check().unwrap()).unwrap()));
        out.push(field_of(
            &ShFitter::new(ShParams::paper(3, 320, space).check().unwrap()).unwrap(),
        ));
        let mut p = ShParams::paper(4, 642, space);
        p.fit = ShFit::LeastSquares { damping: 1e-4 };
        out.push(field_of(&ShFitter::new(p.check().unwrap()).unwrap()));
    }
    out
}

fn colours(f: &Field) -> Vec<u32> {
    let mut out = vec![[0.0f32; 3]; f.points.len()];
    f.representation
        .reconstruct_all(&f.points, Vec3::new(1.0, 2.0, 3.0), &mut out)
        .unwrap();
    out.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn round_trip_is_bit_identical_for_every_backend_and_plan() {
    let dir = tempfile::tempdir().unwrap();
    for (i, f) in fields().iter().enumerate() {
        let path = dir.path().join(format!("f{i}.plf"));
        write_field(&path, f).unwrap();
        let back = read_field(&path, &registry()).unwrap();
        assert_eq!(back.representation.describe(), f.representation.describe());
        assert_eq!(back.points, f.points);
        assert_eq!(back.encoding, f.encoding, "the colour encoding is kept");
        assert_eq!(
            colours(&back),
            colours(f),
            "{}",
            f.representation.describe()
        );
        // The size on disk is the header, the points, the payload and the fixed parts.
        let head = plf_io::read_header(&path).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), head.file_bytes);
        assert!(
            head.payload_bytes >= f.representation.stored_bytes() - 64,
            "payload holds every stored number"
        );
    }
}

#[test]
fn a_reader_with_one_backend_refuses_the_other_kind_by_name() {
    let svd_only = Registry::with(&[plf_svd::REGISTRATION]).unwrap();
    let sh = field_of(
        &ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap(),
    );
    let bytes = to_bytes(&sh, "sh.plf".as_ref()).unwrap();
    let err = from_bytes(&bytes, &svd_only).unwrap_err();
    assert!(
        matches!(err, PlfError::UnknownKind(ref k, _) if k == "sh"),
        "{err}"
    );
    assert!(
        err.to_string().contains("svd"),
        "names what it knows: {err}"
    );
}

#[test]
fn every_truncation_is_an_error() {
    let f = field_of(
        &SvdFitter::new(
            SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb)
                .check()
                .unwrap(),
        )
        .unwrap(),
    );
    let bytes = to_bytes(&f, "x.plf".as_ref()).unwrap();
    assert!(bytes.len() > 4096);
    let cuts = (0..4096).chain((4096..bytes.len()).step_by(37));
    for cut in cuts {
        let err = from_bytes(&bytes[..cut], &registry()).unwrap_err();
        assert!(
            matches!(err, PlfError::Truncated { .. } | PlfError::BadMagic),
            "cut {cut}: {err}"
        );
    }
}

#[test]
fn flipped_bits_are_errors() {
    let f = field_of(
        &ShFitter::new(ShParams::paper(3, 320, ColorSpace::Yiq).check().unwrap()).unwrap(),
    );
    let bytes = to_bytes(&f, "x.plf".as_ref()).unwrap();
    let n = bytes.len();
    for k in 0..1000 {
        let pos = (k * 7919) % n;
        let mut b = bytes.clone();
        b[pos] ^= 1 << (k % 8);
        assert!(
            from_bytes(&b, &registry()).is_err(),
            "bit {} of byte {pos}",
            k % 8
        );
    }
}

#[test]
fn each_damage_has_its_own_error() {
    let f = field_of(
        &SvdFitter::new(
            SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb)
                .check()
                .unwrap(),
        )
        .unwrap(),
    );
    let good = to_bytes(&f, "x.plf".as_ref()).unwrap();
    let mut b = good.clone();
    b[0] = b'Q';
    assert_eq!(from_bytes(&b, &registry()).unwrap_err(), PlfError::BadMagic);
    let mut b = good.clone();
    b[8..12].copy_from_slice(&99u32.to_le_bytes());
    assert_eq!(
        from_bytes(&b, &registry()).unwrap_err(),
        PlfError::UnsupportedVersion(99)
    );
    // An absurd point count: the check happens before anything is allocated.
    let mut b = good.clone();
    b[16..24].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    let e = from_bytes(&b, &registry()).unwrap_err();
    assert!(
        matches!(e, PlfError::Header(_) | PlfError::Truncated { .. }),
        "{e}"
    );
    let mut b = good.clone();
    b.push(0);
    assert_eq!(
        from_bytes(&b, &registry()).unwrap_err(),
        PlfError::TrailingBytes(1)
    );
    let mut b = good.clone();
    let mid = b.len() / 2;
    b[mid] ^= 0x10;
    assert!(matches!(
        from_bytes(&b, &registry()).unwrap_err(),
        PlfError::Checksum { .. }
    ));
    assert_eq!(&good[..8], &MAGIC);
    assert_eq!(header_from_bytes(&good).unwrap().kind, "svd");
}

/// A writer that fails after `limit` bytes, as a crash or a full disk would.
struct FailAfter<'a> {
    inner: &'a mut dyn Write,
    limit: usize,
}

impl Write for FailAfter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.limit == 0 {
            return Err(std::io::Error::other("simulated failure"));
        }
        let n = buf.len().min(self.limit);
        self.limit -= n;
        self.inner.write(&buf[..n])
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

#[test]
fn a_failed_write_leaves_the_earlier_file_intact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("field.plf");
    let old = field_of(
        &SvdFitter::new(
            SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb)
                .check()
                .unwrap(),
        )
        .unwrap(),
    );
    write_field(&path, &old).unwrap();
    let before = std::fs::read(&path).unwrap();
    let new = field_of(
        &ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap(),
    );
    let bytes = to_bytes(&new, &path).unwrap();
    for limit in (0..bytes.len()).step_by(bytes.len() / 50 + 1) {
        let r = write_atomically(&path, |w: &mut dyn Write| {
            let mut f = FailAfter { inner: w, limit };
            f.write_all(&bytes).map_err(|e| IoError::io(&path, e))
        });
        assert!(r.is_err(), "limit {limit}");
        assert_eq!(
            std::fs::read(&path).unwrap(),
            before,
            "earlier file intact after failing at byte {limit}"
        );
    }
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "no temporary file left behind: {names:?}");
    write_field(&path, &new).unwrap();
    assert_eq!(
        read_field(&path, &registry())
            .unwrap()
            .representation
            .kind(),
        "sh"
    );
}

/// The bytes of `f` as format version 1 wrote them: no colour encoding in the header.
/// `f` (an SH field) as a version 1 file wrote it: no colour encoding in the header, and the
/// payload of versions 1 and 2 (f32 coefficients, with no stored-form tag).
fn as_version_1(f: &Field) -> Vec<u8> {
    let now = to_bytes(f, "x.plf".as_ref()).unwrap();
    let hlen = u32::from_le_bytes(now[12..16].try_into().unwrap()) as usize;
    let enc = f.encoding.to_string();
    // The encoding, the point form, the compression (version 3) and the point order (version
    // 4) end the header: each a u32 length and its bytes.
    let cut = 4 + enc.len() + 4 + "f32".len() + 4 + "none".len() + 4 + "input".len();
    let any: &dyn std::any::Any = f.representation.as_ref();
    let sh = any.downcast_ref::<ShField>().expect("an SH field");
    let payload = postcard::to_allocvec(&(
        sh.plan(),
        sh.fit(),
        sh.window(),
        sh.layout(),
        sh.level(),
        sh.coefficients(),
    ))
    .unwrap();
    let points = 16 + hlen;
    let n = f.points.len();
    let mut out = Vec::new();
    out.extend_from_slice(&now[..8]);
    out.extend_from_slice(&1u32.to_le_bytes());
    out.extend_from_slice(&((hlen - cut) as u32).to_le_bytes());
    out.extend_from_slice(&now[16..16 + hlen - cut]);
    out.extend_from_slice(&now[points..points + 24 * n]);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

#[test]
fn version_1_files_still_read_and_mean_linear_light() {
    let f = field_of(
        &ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap(),
    );
    let old = as_version_1(&f);
    let head = header_from_bytes(&old).unwrap();
    assert_eq!((head.version, head.encoding), (1, ColorEncoding::Linear));
    let back = from_bytes(&old, &registry()).unwrap();
    assert_eq!(back.encoding, ColorEncoding::Linear);
    assert_eq!(
        colours(&back),
        colours(&f),
        "the same field, only its encoding read as linear"
    );
    let now = header_from_bytes(&to_bytes(&f, "x.plf".as_ref()).unwrap()).unwrap();
    assert_eq!(
        (now.version, now.encoding),
        (plf_io::plf::VERSION, ColorEncoding::Display)
    );
}

#[test]
fn a_field_whose_points_and_payload_disagree_is_not_written() {
    let mut f = fields().remove(0);
    let n = f.points.len();
    f.points = f.points.reordered(&[0, 1, 2]);
    for order in plf_core::PointOrder::ALL {
        let options = WriteOptions {
            order,
            ..WriteOptions::default()
        };
        let e = to_bytes_with(&f, "x.plf".as_ref(), &options)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("3 points but its representation {n}")),
            "{e}"
        );
    }
}

#[test]
fn version_3_files_still_read_in_input_order() {
    // A version 3 header is a version 4 one without the point order; its `svd` payload had
    // f32 factors only, with no stored-form tag (its `sh` payload is today's).
    for f in fields() {
        let now = to_bytes(&f, "x.plf".as_ref()).unwrap();
        let hlen = u32::from_le_bytes(now[12..16].try_into().unwrap()) as usize;
        let cut = 4 + "input".len();
        let mut old = now[..8].to_vec();
        old.extend_from_slice(&3u32.to_le_bytes());
        old.extend_from_slice(&((hlen - cut) as u32).to_le_bytes());
        old.extend_from_slice(&now[16..16 + hlen - cut]);
        let n = f.points.len();
        let any: &dyn std::any::Any = f.representation.as_ref();
        if let Some(svd) = any.downcast_ref::<plf_svd::SvdField>() {
            let payload = postcard::to_allocvec(&(
                svd.rows() as u32,
                svd.cols() as u32,
                svd.truncation(),
                svd.lookup(),
                svd.plan(),
                svd.fallbacks(),
                svd.means(),
                svd.ranks(),
                svd.data(),
            ))
            .unwrap();
            old.extend_from_slice(&now[16 + hlen..16 + hlen + 24 * n]);
            old.extend_from_slice(&(payload.len() as u64).to_le_bytes());
            old.extend_from_slice(&payload);
        } else {
            old.extend_from_slice(&now[16 + hlen..now.len() - 4]);
        }
        let old = reseal([old, vec![0; 4]].concat());
        let head = header_from_bytes(&old).unwrap();
        assert_eq!((head.version, head.order), (3, plf_core::PointOrder::Input));
        let back = from_bytes(&old, &registry()).unwrap();
        assert_eq!(
            colours(&back),
            colours(&f),
            "{}",
            f.representation.describe()
        );
    }
}

/// The SH field of `params` with its coefficients in `form`, as a file field.
fn sh_field(order: u32, form: ShQuantize) -> Field {
    let mut p = ShParams::paper(order, 320, ColorSpace::Rgb);
    p.quantize = form;
    field_of(&ShFitter::new(p.check().unwrap()).unwrap())
}

#[test]
fn compact_sh_fields_round_trip_to_the_bit_and_cost_what_they_store() {
    let full = sh_field(3, ShQuantize::F32);
    let full_bytes = to_bytes(&full, "x.plf".as_ref()).unwrap().len();
    let mut last = full_bytes;
    for form in ShQuantize::ALL.into_iter().skip(1) {
        let f = sh_field(3, form);
        let bytes = to_bytes(&f, "x.plf".as_ref()).unwrap();
        let back = from_bytes(&bytes, &registry()).unwrap();
        assert_eq!(colours(&back), colours(&f), "{form:?}");
        assert_eq!(back.representation.describe(), f.representation.describe());
        assert!(
            bytes.len() < last,
            "{form:?}: {} bytes, not fewer than the previous form's {last}",
            bytes.len()
        );
        last = bytes.len();
        // Within half a step of the f32 field's colours (three channels' worth of steps,
        // summed over the basis): a loose bound that still catches a wrong decoding.
        let err = colours(&f)
            .iter()
            .zip(colours(&full))
            .map(|(&a, b)| (f32::from_bits(a) - f32::from_bits(b)).abs())
            .fold(0.0f32, f32::max);
        let bound = match form {
            ShQuantize::F16 => 2e-3,
            ShQuantize::Q8 => 0.05,
            ShQuantize::Q6 => 0.2,
            _ => 0.5,
        };
        assert!(err < bound, "{form:?}: colour error {err} >= {bound}");
    }
}

#[test]
fn damaged_compact_sh_payloads_are_refused_by_name() {
    let f = sh_field(2, ShQuantize::Q4);
    let good = to_bytes(&f, "x.plf".as_ref()).unwrap();
    payload_damage_is_refused(&good, f.points.len(), 7, 0x5a);
}

#[test]
fn an_unknown_colour_encoding_is_refused_by_name() {
    let f = field_of(
        &ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap(),
    );
    let mut b = to_bytes(&f, "x.plf".as_ref()).unwrap();
    let hlen = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    // "display" ends 24 bytes before the header's end (the point form `f32`, the compression
    // `none` and the order `input` follow it, each after a u32 length): make it "dispxay".
    b[16 + hlen - 24 - 3] = b'x';
    let e = from_bytes(&reseal(b), &registry()).unwrap_err();
    assert!(matches!(e, PlfError::Header(_)), "{e}");
    assert!(e.to_string().contains("dispxay"), "{e}");
}

#[test]
fn damaged_compact_svd_payloads_are_refused_by_name() {
    for quantize in [plf_svd::SvdQuantize::Q8, plf_svd::SvdQuantize::Q5] {
        let mut p = SvdParams::paper(6, 5, 10.0, ColorSpace::Rgb);
        p.quantize = quantize;
        let f = field_of(&SvdFitter::new(p.check().unwrap()).unwrap());
        let good = to_bytes(&f, "x.plf".as_ref()).unwrap();
        payload_damage_is_refused(&good, f.points.len(), 7, 0x5a);
    }
}

#[test]
fn the_fuzz_seeds_are_valid_payloads_of_the_backend_they_pick() {
    // A seed that no longer decodes (a stored form changed under it) would leave the fuzzer
    // starting from garbage: each must read as today's payload of its backend.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds/read_payload");
    let backends = plf_eval::backends::BACKENDS;
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let (&pick, payload) = data.split_first().unwrap();
        let kind = backends[usize::from(pick) % backends.len()].kind();
        let mut de = postcard::Deserializer::from_bytes(payload);
        let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
        let repr = registry()
            .deserialize(kind, &mut erased)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(de.finalize().unwrap().is_empty(), "{}", path.display());
        assert!(repr.point_count() > 0, "{}", path.display());
        seen += 1;
    }
    assert!(seen >= 8, "{seen} seeds in {}", dir.display());
}

#[test]
fn the_fuzz_seeds_of_the_ply_reader_are_files_it_reads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds/read_ply");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let ply = plf_io::ply::ply_from_bytes(&std::fs::read(&path).unwrap(), &path)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!ply.positions.is_empty(), "{}", path.display());
        seen += 1;
    }
    assert!(seen >= 3, "{seen} seeds in {}", dir.display());
}

#[test]
fn every_matrix_row_encodes_the_awkward_fuzz_inputs_to_finite_colours_the_same_in_batch_and_file() {
    // fuzz/seeds/encode_samples (and any crash input the target found, kept there): the first
    // byte picks a matrix row as the target does, the rest is `awkward_samples`, valid sets
    // every row must encode. Every row of every backend runs on every seed, not only the one
    // its byte picks.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("../fuzz/seeds/encode_samples");
    let rows: Vec<_> = plf_eval::backends::BACKENDS
        .iter()
        .flat_map(|b| (b.matrix_rows)())
        .collect();
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let set = plf_tests::awkward_samples(&data[1..])
            .unwrap_or_else(|| panic!("{}: not a sample set", path.display()));
        for row in &rows {
            let encoder = plf_eval::backends::parse_spec(&row.spec, &row.options).unwrap();
            let at = format!("{}: {} {:?}", path.display(), row.spec, row.options);
            let (field, _) = encoder
                .encode(&set, &|_| {})
                .unwrap_or_else(|e| panic!("{at}: {e}"));
            let eyes = &plf_tests::AWKWARD_EYES;
            plf_tests::check_batch_against_single_points(&*field, set.points(), eyes)
                .unwrap_or_else(|e| panic!("{at}: {e}"));
            plf_tests::check_file_round_trip(field, set.points(), &registry(), eyes)
                .unwrap_or_else(|e| panic!("{at}: {e}"));
        }
        seen += 1;
    }
    assert!(seen >= 2, "{seen} seeds in {}", dir.display());
}

/// `b` with its checksum made right again, so that a reader gets past it to the damage.
fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    let end = b.len() - 4;
    let crc = crc32fast::hash(&b[..end]);
    b[end..].copy_from_slice(&crc.to_le_bytes());
    b
}

/// Truncations of the payload of `good` (a file of `points` f32 points, every `step`-th
/// length) are errors, and every payload byte xor `flip` is an error or a field whose colours
/// are finite: resealed each time, so that the reader meets the damage, not the checksum.
fn payload_damage_is_refused(good: &[u8], points: usize, step: usize, flip: u8) {
    let hlen = u32::from_le_bytes(good[12..16].try_into().unwrap()) as usize;
    let at = 16 + hlen + 24 * points + 8;
    for cut in (at..good.len() - 4).step_by(step) {
        let mut b = good[..cut].to_vec();
        b[at - 8..at].copy_from_slice(&((cut - at) as u64).to_le_bytes());
        b.extend_from_slice(&[0; 4]);
        assert!(from_bytes(&reseal(b), &registry()).is_err(), "cut at {cut}");
    }
    for i in at..good.len() - 4 {
        let mut b = good.to_vec();
        b[i] ^= flip;
        if let Ok(back) = from_bytes(&reseal(b), &registry()) {
            assert!(
                colours(&back)
                    .iter()
                    .all(|&c| f32::from_bits(c).is_finite()),
                "byte {i}"
            );
        }
    }
}

/// Every layout a writer offers.
fn layouts() -> Vec<WriteOptions> {
    PointForm::ALL
        .into_iter()
        .flat_map(|points| {
            Compression::ALL.map(|compression| WriteOptions {
                points,
                compression,
                ..WriteOptions::default()
            })
        })
        .collect()
}

#[test]
fn every_layout_reads_back_the_points_it_promises_and_the_same_colours() {
    for f in fields() {
        let plain = to_bytes(&f, "x.plf".as_ref()).unwrap().len();
        for layout in layouts() {
            let bytes = to_bytes_with(&f, "x.plf".as_ref(), &layout).unwrap();
            let head = header_from_bytes(&bytes).unwrap();
            assert_eq!(
                (head.point_form, head.compression),
                (layout.points, layout.compression)
            );
            let back = from_bytes(&bytes, &registry()).unwrap();
            // The points are exactly what `apply` says a file of this form reads back as.
            let want = layout.points.apply(&f.points).unwrap();
            assert_eq!(back.points.positions(), want.positions(), "{layout:?}");
            assert_eq!(back.points.normals(), want.normals(), "{layout:?}");
            // And the payload is untouched: the same colours on the same points.
            let on_want = Field {
                points: want,
                representation: back.representation,
                source: String::new(),
                encoding: back.encoding,
            };
            let again = from_bytes(&bytes, &registry()).unwrap();
            assert_eq!(colours(&on_want), colours(&again), "{layout:?}");
            if layout != WriteOptions::default() {
                assert!(
                    bytes.len() < plain,
                    "{layout:?}: {} >= {plain}",
                    bytes.len()
                );
            }
        }
    }
}

/// The colours of every point of `f` from a few eyes, per point.
fn colours_from_eyes(f: &Field) -> Vec<Vec<[u32; 3]>> {
    let eyes = [
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(-3.0, 0.5, -1.0),
        Vec3::new(0.0, -4.0, 0.2),
    ];
    let mut per_point = vec![Vec::new(); f.points.len()];
    for eye in eyes {
        let mut out = vec![[0.0f32; 3]; f.points.len()];
        f.representation
            .reconstruct_all(&f.points, eye, &mut out)
            .unwrap();
        for (p, c) in per_point.iter_mut().zip(out) {
            p.push(c.map(f32::to_bits));
        }
    }
    per_point
}

#[test]
fn a_morton_ordered_file_holds_every_point_with_its_colours_bit_for_bit() {
    let mut all = fields();
    for form in [ShQuantize::F16, ShQuantize::Q8, ShQuantize::Q4] {
        all.push(sh_field(3, form));
    }
    let mut p = ShParams::paper(3, 320, ColorSpace::Rgb);
    p.codebook = Some(16);
    all.push(field_of(&ShFitter::new(p.check().unwrap()).unwrap()));
    for (lookup, quantize) in [
        (Lookup::Nearest, plf_svd::SvdQuantize::Q8),
        (Lookup::Bilinear, plf_svd::SvdQuantize::Q8),
        (Lookup::Nearest, plf_svd::SvdQuantize::Q6),
        (Lookup::Nearest, plf_svd::SvdQuantize::Q5),
        (Lookup::Bilinear, plf_svd::SvdQuantize::Q4),
    ] {
        let mut p = SvdParams::paper(12, 10, 10.0, ColorSpace::Yiq);
        p.lookup = lookup;
        p.quantize = quantize;
        all.push(field_of(&SvdFitter::new(p.check().unwrap()).unwrap()));
    }
    for quantize in [
        plf_sg::Quantize::F32,
        plf_sg::Quantize::Q8,
        plf_sg::Quantize::Q5,
    ] {
        let mut p = plf_sg::SgParams::new(2, ColorSpace::Rgb);
        p.quantize = quantize;
        all.push(field_of(
            &plf_sg::SgFitter::new(p.check().unwrap()).unwrap(),
        ));
    }
    for f in all {
        let what = f.representation.describe();
        let order = plf_core::morton_order(f.points.positions());
        assert_ne!(
            order,
            (0..order.len()).collect::<Vec<_>>(),
            "{what}: the sphere is not in Morton order"
        );
        let morton = WriteOptions {
            order: plf_core::PointOrder::Morton,
            ..WriteOptions::default()
        };
        let bytes = to_bytes_with(&f, "x.plf".as_ref(), &morton).unwrap();
        assert_eq!(
            header_from_bytes(&bytes).unwrap().order,
            plf_core::PointOrder::Morton
        );
        let back = from_bytes(&bytes, &registry()).unwrap();
        // Point i of the file is point order[i] of the field: the same position, normal and
        // colours from every eye.
        let (before, after) = (colours_from_eyes(&f), colours_from_eyes(&back));
        for (i, &p) in order.iter().enumerate() {
            assert_eq!(
                back.points.positions()[i],
                f.points.positions()[p],
                "{what}: point {i}"
            );
            assert_eq!(
                back.points.normals()[i],
                f.points.normals()[p],
                "{what}: point {i}"
            );
            assert_eq!(
                after[i], before[p],
                "{what}: colours of point {i} (field point {p})"
            );
        }
        assert_eq!(back.representation.describe(), what);
        assert_eq!(
            back.representation.stored_bytes(),
            f.representation.stored_bytes(),
            "{what}"
        );
        // Sorted points sort to themselves: writing the file's field in Morton order again
        // gives the same bytes.
        assert_eq!(
            to_bytes_with(&back, "x.plf".as_ref(), &morton).unwrap(),
            bytes,
            "{what}"
        );
        let input = header_from_bytes(&to_bytes(&back, "x.plf".as_ref()).unwrap()).unwrap();
        assert_eq!(input.order, plf_core::PointOrder::Input);
        assert_eq!(
            input.payload_bytes,
            header_from_bytes(&bytes).unwrap().payload_bytes,
            "{what}"
        );
    }
}

#[test]
fn compact_points_are_within_half_a_step_and_1e4_rad() {
    let f = &fields()[1];
    let back = PointForm::Compact.apply(&f.points).unwrap();
    let (lo, hi) = f
        .points
        .positions()
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let half_step = (hi - lo) / 65535.0 / 2.0;
    for (p, q) in f.points.positions().iter().zip(back.positions()) {
        let e = (*p - *q).abs();
        assert!(
            e.cmple(half_step * 1.001 + Vec3::splat(4.0 * f32::EPSILON) * p.abs())
                .all(),
            "{p} read as {q}: {e} > {half_step}"
        );
    }
    for (n, m) in f.points.normals().iter().zip(back.normals()) {
        let angle = 2.0 * ((*n - *m).length() / 2.0).asin();
        assert!(angle < 1e-4, "{n} read as {m}: {angle} rad");
    }
    // Compact normals of compact normals are the same normals (positions may move by a rounding
    // of the recomputed step).
    let twice = PointForm::Compact.apply(&back).unwrap();
    assert_eq!(twice.normals(), back.normals());
}

#[test]
fn damaged_compact_or_compressed_files_are_errors_never_panics() {
    let f = field_of(
        &ShFitter::new(ShParams::paper(2, 320, ColorSpace::Rgb).check().unwrap()).unwrap(),
    );
    for layout in layouts().into_iter().skip(1) {
        let good = to_bytes_with(&f, "x.plf".as_ref(), &layout).unwrap();
        for cut in 0..good.len() {
            assert!(
                from_bytes(&good[..cut], &registry()).is_err(),
                "{layout:?} cut {cut}"
            );
        }
        // Every byte flipped and the checksum made right again: an error or a field whose
        // colours are finite.
        for i in 16..good.len() - 4 {
            let mut b = good.clone();
            b[i] ^= 0x24;
            if let Ok(back) = from_bytes(&reseal(b), &registry()) {
                assert!(
                    colours(&back)
                        .iter()
                        .all(|&c| f32::from_bits(c).is_finite()),
                    "{layout:?} byte {i}"
                );
            }
        }
    }
    // A decompressed length beyond the machine: refused by name before any allocation.
    let z = WriteOptions {
        points: PointForm::F32,
        compression: Compression::Zstd,
        ..WriteOptions::default()
    };
    let mut b = to_bytes_with(&f, "x.plf".as_ref(), &z).unwrap();
    let hlen = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    b[16 + hlen..24 + hlen].copy_from_slice(&u64::MAX.to_le_bytes());
    let e = from_bytes(&reseal(b), &registry()).unwrap_err();
    assert!(e.to_string().contains("decompressed length"), "{e}");
    // A compact step of NaN: refused by name.
    let c = WriteOptions {
        points: PointForm::Compact,
        compression: Compression::None,
        ..WriteOptions::default()
    };
    let mut b = to_bytes_with(&f, "x.plf".as_ref(), &c).unwrap();
    b[16 + hlen + 12..16 + hlen + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = from_bytes(&reseal(b), &registry()).unwrap_err();
    assert!(e.to_string().contains("compact positions"), "{e}");
}

#[test]
fn codebook_sh_fields_round_trip_to_the_bit_and_refuse_damage() {
    let mut p = ShParams::paper(3, 320, ColorSpace::Rgb);
    p.codebook = Some(16);
    let f = field_of(&ShFitter::new(p.check().unwrap()).unwrap());
    assert!(f.representation.describe().contains("codebook=16"));
    let good = to_bytes(&f, "x.plf".as_ref()).unwrap();
    let back = from_bytes(&good, &registry()).unwrap();
    assert_eq!(colours(&back), colours(&f));
    let full = sh_field(3, ShQuantize::F32);
    // 40 points: the 16 entries weigh as much as 16 points, each point 6 + 1 / 2 bytes.
    assert!(good.len() * 2 < to_bytes(&full, "x.plf".as_ref()).unwrap().len());
    payload_damage_is_refused(&good, f.points.len(), 1, 0x81);
    // A codebook with a budget or a compact form is refused by name.
    p.quantize = ShQuantize::Q8;
    let e = p.check().unwrap_err().to_string();
    assert!(e.contains("codebook"), "{e}");
}
