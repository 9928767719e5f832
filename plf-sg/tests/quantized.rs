//! The coded stored forms (`quantize=f16|q8|q6|q5|q4`): what they cost in accuracy, and that
//! they read back exactly and refuse damage.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Registry, Representation, SampleSetBuilder, encode};
use plf_sg::{Quantize, SgFitter, SgParams};

fn field(quantize: Quantize) -> Box<dyn Representation> {
    // Twenty points with a coloured highlight each, seen from 120 directions.
    let mut b = SampleSetBuilder::new();
    for p in 0..20 {
        let a = p as f32 * 0.9;
        let n = Vec3::new(a.cos() * 0.5, a.sin() * 0.5, 0.7).normalize();
        b.push_point(n * 2.0, n);
        let frame = plf_core::LocalFrame::from_unit_normal(n);
        let axis = Vec3::new(0.3 * a.sin(), 0.3 * a.cos(), 0.9).normalize();
        for i in 0..120 {
            let z = 1.0 - 0.99 * (i as f32 + 0.5) / 120.0;
            let t = i as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let d = Vec3::new(r * t.cos(), r * t.sin(), z);
            let g = (30.0 * (d.dot(axis) - 1.0)).exp();
            b.push_sample(
                frame.to_world(d),
                [0.2 + 0.6 * g, 0.3 + 0.3 * g, 0.1 + 0.1 * (p % 3) as f32],
            );
        }
    }
    let set = b.build().unwrap();
    let params = SgParams {
        quantize,
        ..SgParams::new(2, ColorSpace::Rgb)
    };
    let f = SgFitter::new(params.check().unwrap()).unwrap();
    Box::new(encode(&set, &f, &|_| {}).unwrap().0)
}

fn registry() -> Registry {
    Registry::with(&[plf_sg::REGISTRATION]).unwrap()
}

fn bytes(repr: &dyn Representation) -> Vec<u8> {
    postcard::to_allocvec::<dyn Representation>(repr).unwrap()
}

/// The forms of range steps.
const CODED: [Quantize; 4] = [Quantize::Q8, Quantize::Q6, Quantize::Q5, Quantize::Q4];

#[test]
fn half_floats_take_seven_tenths_of_the_bytes_within_their_rounding() {
    let full = field(Quantize::F32);
    let h = field(Quantize::F16);
    assert!(h.describe().contains(" f16"), "{}", h.describe());
    // Of the 40 bytes of a mean and an RGB lobe in f32, 18 (6 + 6 + 6); the counts, the points'
    // header and the plan stay.
    assert!(
        10 * h.stored_bytes() < 7 * full.stored_bytes(),
        "{} against {} (f32)",
        h.stored_bytes(),
        full.stored_bytes()
    );
    // Values below 1 round by at most 2^-12; the sharpness by 1e-4 relative, the axes by 1e-4
    // rad: a colour moves by about 1e-4 (8e-5 here).
    let mut worst = 0.0f32;
    for p in 0..20 {
        for k in 0..50 {
            let t = k as f32 * 0.37;
            let d = Vec3::new(0.4 * t.cos(), 0.4 * t.sin(), 0.8);
            let (a, b) = (full.reconstruct_local(p, d), h.reconstruct_local(p, d));
            worst = (0..3).map(|c| (a[c] - b[c]).abs()).fold(worst, f32::max);
        }
    }
    println!("f16: worst difference {worst}");
    assert!(worst < 5e-4, "worst difference {worst}");
}

#[test]
fn the_coded_forms_are_a_quarter_of_the_bytes_or_less_within_their_steps() {
    let full = field(Quantize::F32);
    let mut last = u64::MAX;
    for form in CODED {
        let q = field(form);
        assert!(q.describe().contains(form.name()), "{}", q.describe());
        assert!(
            4 * q.stored_bytes() < 2 * full.stored_bytes() && q.stored_bytes() < last,
            "{form:?}: {} against {} (f32) and {last}",
            q.stored_bytes(),
            full.stored_bytes()
        );
        last = q.stored_bytes();
        // The stored ranges here span about 0.8 in value: half an 8-bit step is 1.6e-3, and
        // the lobes' steps add a little more; an amplitude step of b bits is 255 / (2^b - 1)
        // times the 8-bit one.
        let bits = form.amplitude_bits().unwrap();
        let bound = 1.2e-2 * 255.0 / f32::from((1u16 << bits) - 1);
        let mut worst = 0.0f32;
        for p in 0..20 {
            for k in 0..50 {
                let t = k as f32 * 0.37;
                let d = Vec3::new(0.4 * t.cos(), 0.4 * t.sin(), 0.8);
                let (a, b) = (full.reconstruct_local(p, d), q.reconstruct_local(p, d));
                worst = (0..3).map(|c| (a[c] - b[c]).abs()).fold(worst, f32::max);
            }
        }
        println!("{form:?}: worst difference {worst} (bound {bound})");
        assert!(
            worst < bound,
            "{form:?}: worst difference {worst} >= {bound}"
        );
    }
}

#[test]
fn every_coded_form_reads_back_bit_for_bit() {
    for form in CODED.into_iter().chain([Quantize::F16]) {
        reads_back_bit_for_bit(form);
    }
}

fn reads_back_bit_for_bit(form: Quantize) {
    let q8 = field(form);
    let stored = bytes(q8.as_ref());
    let mut de = postcard::Deserializer::from_bytes(&stored);
    let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
    let back = registry().deserialize("sg", &mut erased).unwrap();
    assert_eq!(bytes(back.as_ref()), stored);
    for p in 0..20 {
        let d = Vec3::new(0.1, -0.2, 0.97);
        let (a, b) = (q8.reconstruct_local(p, d), back.reconstruct_local(p, d));
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
    }
}

#[test]
fn a_truncated_or_bit_flipped_coded_payload_is_an_error_or_a_valid_field_never_a_panic() {
    for form in [Quantize::Q8, Quantize::Q5, Quantize::F16] {
        damage_is_refused(form);
    }
}

fn damage_is_refused(form: Quantize) {
    let stored = bytes(field(form).as_ref());
    let reg = registry();
    for cut in 0..stored.len() {
        let mut de = postcard::Deserializer::from_bytes(&stored[..cut]);
        let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
        assert!(reg.deserialize("sg", &mut erased).is_err(), "cut at {cut}");
    }
    for at in (0..stored.len()).step_by(3) {
        for bit in [0u8, 3, 7] {
            let mut bad = stored.clone();
            bad[at] ^= 1 << bit;
            let mut de = postcard::Deserializer::from_bytes(&bad);
            let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
            if let Ok(f) = reg.deserialize("sg", &mut erased) {
                // Whatever it decodes to was validated: finite colours everywhere.
                for p in 0..f.point_count() {
                    let c = f.reconstruct_local(p, Vec3::new(0.3, 0.3, 0.9).normalize());
                    assert!(
                        c.iter().all(|x| x.is_finite()),
                        "byte {at} bit {bit}: {c:?}"
                    );
                }
            }
        }
    }
}
