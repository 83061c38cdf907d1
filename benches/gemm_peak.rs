//! This machine's single-core matrix-multiply peak: `C = A·B` for 512 × 512 f32 matrices with
//! `gemm` 0.15 (the kernel behind dfdx's CPU matmul) and no parallelism, 2·512³ = 268 M
//! floating-point operations per call. GFLOP/s = 0.268 / seconds per call. The other
//! benches' workloads are stated as fractions of it in the README's Performance table.
//!
//!     cargo bench --bench gemm_peak

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn peak(c: &mut Criterion) {
    let n = 512usize;
    let a: Vec<f32> = (0..n * n).map(|i| ((i % 97) as f32) * 0.01).collect();
    let b: Vec<f32> = (0..n * n).map(|i| ((i % 89) as f32) * 0.01).collect();
    let mut out = vec![0.0f32; n * n];
    let mut group = c.benchmark_group("gemm_f32");
    group.throughput(Throughput::Elements((2 * n * n * n) as u64));
    group.bench_function("512x512x512_one_thread", |bench| {
        bench.iter(|| unsafe {
            // Row-major A, B, C: column stride 1, row stride n.
            gemm::gemm(
                n,
                n,
                n,
                out.as_mut_ptr(),
                1,
                n as isize,
                false,
                a.as_ptr(),
                1,
                n as isize,
                b.as_ptr(),
                1,
                n as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::None,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, peak);
criterion_main!(benches);
