//! Fuzz the backends' payload decoders directly (behind the .plf checksum, which the file-level
//! target rarely gets past): the first byte picks the kind, the rest is a postcard payload.
//! Run: `cargo fuzz run read_payload` from this folder.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, payload)) = data.split_first() else {
        return;
    };
    let registry = plf_eval::backends::registry();
    let backends = plf_eval::backends::BACKENDS;
    let kind = backends[usize::from(pick) % backends.len()].kind();
    let mut de = postcard::Deserializer::from_bytes(payload);
    let mut erased = <dyn erased_serde::Deserializer<'_>>::erase(&mut de);
    if let Ok(repr) = registry.deserialize(kind, &mut erased) {
        let n = repr.point_count().min(64);
        for p in 0..n {
            let _ = repr.reconstruct_local(p, plf_core::glam::Vec3::new(0.3, 0.4, 0.866));
        }
    }
});
