//! This machine's single-core matrix-multiply peak: `C = A·B` for 512 × 512 f32 matrices with
//! `gemm` 0.15 (the kernel behind dfdx's CPU matmul) and no parallelism, 2·512³ = 268 M
//! floating-point operations per call. GFLOP/s = 0.268 / seconds per call. The other
//! benches' workloads are stated as fractions of it in the README's Performance table; the
//! Nature-CNN step's group in `training_step` times the same product next to itself.
//!
//!     cargo bench --bench gemm_peak

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

#[path = "common/gemm_512.rs"]
mod gemm_512;

fn peak(c: &mut Criterion) {
    let mut group = c.benchmark_group("gemm_f32");
    group.throughput(Throughput::Elements(gemm_512::FLOP));
    gemm_512::bench(&mut group, "512x512x512_one_thread");
    group.finish();
}

criterion_group!(benches, peak);
criterion_main!(benches);
