//! What reading a compressed `.plf` file may allocate, measured by a counting global allocator
//! (`cap`), in a test binary of its own so that no other test's allocations share the count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::System;
use std::path::Path;

use cap::Cap;
use plf_io::plf::from_bytes;

#[global_allocator]
static ALLOCATOR: Cap<System> = Cap::new(System, usize::MAX);

/// The CRC-32 of `b` made right again after a change to it.
fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    let end = b.len() - 4;
    let crc = crc32fast::hash(&b[..end]);
    b[end..].copy_from_slice(&crc.to_le_bytes());
    b
}

/// A file whose compressed body states 1 GiB (below any machine's limit of half its memory,
/// far above the few kilobytes its frame holds) is refused by name, and reading it allocates
/// no more than a few megabytes: the reader's room grows with what the frame yields, not with
/// what the file states. (A reservation of the stated length, as `zstd::bulk::decompress`
/// makes, exceeds the limit set here and aborts the test.)
#[test]
fn a_compressed_body_stating_a_huge_length_is_refused_without_reserving_it() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/v3-sh3-q4-compact-zstd.plf");
    let good = std::fs::read(&golden).unwrap();
    let registry = plf_eval::backends::registry();
    // The file as written reads.
    from_bytes(&good, &registry).unwrap();
    let hlen = u32::from_le_bytes(good[12..16].try_into().unwrap()) as usize;
    let stated = 16 + hlen..24 + hlen;
    let real = u64::from_le_bytes(good[stated.clone()].try_into().unwrap());
    assert!(real < 1 << 20, "the golden body is {real} bytes");
    for claim in [1u64 << 30, real + 1, real - 1] {
        let mut b = good.clone();
        b[stated.clone()].copy_from_slice(&claim.to_le_bytes());
        let b = reseal(b);
        let room = 16 << 20;
        ALLOCATOR.set_limit(ALLOCATOR.allocated() + room).unwrap();
        let result = from_bytes(&b, &registry);
        ALLOCATOR.set_limit(usize::MAX).unwrap();
        let e = result.expect_err("a false decompressed length is refused");
        let e = e.to_string();
        let named = if claim > real {
            format!("decompresses to {real} bytes, not the {claim} stated")
        } else {
            format!("decompresses to more than the {claim} bytes stated")
        };
        assert!(e.contains(&named), "stated {claim}: {e}");
    }
}
