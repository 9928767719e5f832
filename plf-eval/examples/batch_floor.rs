//! The floor under any batch reconstruction at `plf-eval bench`'s size: a loop that reads B
//! bytes a point in one stream and writes each point's colour (3 f32, as `reconstruct_all`
//! writes it), with no arithmetic but a vectorised sum, beside the same loop without the
//! writes and the bench's own streaming bandwidth (a plain sum over a larger buffer, measured
//! as the bench measures it).
//!
//! `plf-eval bench`'s rule asks a row to come within 1.5 x of its bytes read over the streaming
//! bandwidth ("of stream" >= 0.67). This shows how much of that the colours a batch must write
//! take before the batch computes anything: a kernel cannot be faster than its floor.
//!
//! `cargo run --release -p plf-eval --example batch_floor [B ...]` (bytes a point, even; by
//! default 54 and 102, the bytes `plf-eval bench` counts for SH l = 2 and l = 4 at `q8`)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use plf_eval::bench::{median_time, probe_bytes, stream_bandwidth};

/// The bench's point count.
const POINTS: usize = 1_000_000;
/// Points per step of the loop: 32 points of an even B are whole 64-byte chunks.
const STEP: usize = 32;

/// Add the 16 floats of `b` to `acc` lane by lane (the compiler vectorises it).
#[inline(always)]
fn add16(acc: &mut [f32; 16], b: &[f32]) {
    let b: &[f32; 16] = b.try_into().expect("16 floats");
    for (a, x) in acc.iter_mut().zip(b) {
        *a += *x;
    }
}

/// The bench's median of timed runs of `f` ([`median_time`]), seconds.
fn median(mut f: impl FnMut()) -> f64 {
    median_time(&mut || {
        f();
        Ok(())
    })
    .expect("a loop that cannot fail")
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("bytes a point, a whole even number"))
        .collect();
    let sizes = if args.is_empty() { vec![54, 102] } else { args };
    println!(
        "| bytes a point | stream GB/s | bytes / stream, ns | read only, ns | of stream | read and write the colours, ns | of stream |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for bytes in sizes {
        assert!(bytes > 0 && bytes % 2 == 0, "bytes a point must be even");
        // Floats a step of STEP points reads: 16 x bytes / 2, whole chunks of 16.
        let floats = STEP * bytes / 4;
        let src = vec![1.0f32; POINTS / STEP * floats];
        let mut out = vec![[0.0f32; 3]; POINTS];
        let (stream, _) = stream_bandwidth(probe_bytes((POINTS * bytes) as f64));
        let read = median(|| {
            let mut acc = [0.0f32; 16];
            for c in src.chunks_exact(floats) {
                for b in c.chunks_exact(16) {
                    add16(&mut acc, b);
                }
            }
            black_box(acc);
        });
        let write = median(|| {
            let mut acc = [0.0f32; 16];
            for (c, o) in src.chunks_exact(floats).zip(out.chunks_exact_mut(STEP)) {
                for b in c.chunks_exact(16) {
                    add16(&mut acc, b);
                }
                for (k, o) in o.iter_mut().enumerate() {
                    *o = [acc[k % 16], acc[(k + 1) % 16], acc[(k + 2) % 16]];
                }
            }
            black_box(&out);
        });
        let ns = |s: f64| s * 1e9 / POINTS as f64;
        let ideal = bytes as f64 / stream;
        println!(
            "| {bytes} | {stream:.1} | {ideal:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            ns(read),
            ideal / ns(read),
            ns(write),
            ideal / ns(write)
        );
    }
}
