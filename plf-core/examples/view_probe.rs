//! The batch driver alone (view directions in, stored as the colour), for reading its code and
//! counting its instructions: `view_probe ROUNDS` runs `10 * ROUNDS` batches of 4,096 points
//! on the lanes `dispatch` picks (`PLF_SIMD=portable` for the portable ones) and prints the
//! fastest round's ns per point. Instructions per point as in plf-sh's `kernel_probe`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use plf_core::glam::Vec3;
use plf_core::lanes::{Lane, LaneTask, dispatch, for_each_view_block_on};
use plf_core::{PointCloud, Result};

struct Views<'a> {
    cloud: &'a PointCloud,
    eye: Vec3,
    out: &'a mut [[f32; 3]],
}

impl Views<'_> {
    #[inline(always)]
    fn run<L: Lane>(self, isa: L::Isa) -> Result<()> {
        let n = self.cloud.len();
        for_each_view_block_on::<L, _>(
            isa,
            self.cloud,
            n,
            self.eye,
            0,
            self.out,
            #[inline(always)]
            |_, v| [v.x, v.y, v.z],
        )
    }
}

impl LaneTask for Views<'_> {
    type Output = Result<()>;
    #[inline(always)]
    fn run_wide(self) -> Result<()> {
        self.run::<plf_core::wide::f32x8>(())
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn run_v3(self, simd: plf_core::pulp::x86::V3) -> Result<()> {
        self.run::<plf_core::lanes::V3Lanes>(simd)
    }
}

#[inline(never)]
fn batch(cloud: &PointCloud, eye: Vec3, out: &mut [[f32; 3]]) {
    dispatch(Views { cloud, eye, out }).unwrap();
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .expect("usage: view_probe ROUNDS");
    let n = 4096;
    let positions = (0..n)
        .map(|p| Vec3::new((p as f32 * 0.7).cos(), (p as f32 * 0.7).sin(), 0.1))
        .collect();
    let normals = (0..n)
        .map(|p| {
            let t = p as f32 * 1.3;
            Vec3::new(t.sin(), 0.5, t.cos()).normalize()
        })
        .collect();
    let cloud = PointCloud::new(positions, normals).unwrap();
    let mut out = vec![[0.0f32; 3]; n];
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = std::time::Instant::now();
        for _ in 0..10 {
            batch(&cloud, black_box(Vec3::new(3.0, 2.0, 1.0)), &mut out);
            black_box(&out);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / (10 * n) as f64);
    }
    if rounds > 0 {
        println!("{best:.2} ns/pt");
    }
}
