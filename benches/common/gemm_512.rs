//! The single-core matrix-multiply peak's workload: `C = A·B` for 512 × 512 row-major f32
//! matrices with `gemm` 0.15 (the kernel behind dfdx's CPU matmul and `usn`'s `nn`) and no
//! parallelism, 2·512³ = 268 M floating-point operations per call.

use criterion::{measurement::WallTime, BenchmarkGroup};

/// Side of the matrices.
const N: usize = 512;

/// Floating-point operations of one product (2·512³).
pub const FLOP: u64 = 2 * (N * N * N) as u64;

/// Adds the 512³ product as `name` to `group`.
pub fn bench(group: &mut BenchmarkGroup<'_, WallTime>, name: &str) {
    let a: Vec<f32> = (0..N * N).map(|i| ((i % 97) as f32) * 0.01).collect();
    let b: Vec<f32> = (0..N * N).map(|i| ((i % 89) as f32) * 0.01).collect();
    let mut out = vec![0.0f32; N * N];
    group.bench_function(name, |bench| {
        // SAFETY: every matrix is N × N and row-major (column stride 1, row stride N), so gemm
        // stays inside the three buffers; `out` aliases neither input.
        bench.iter(|| unsafe {
            gemm::gemm(
                N,
                N,
                N,
                out.as_mut_ptr(),
                1,
                N as isize,
                false,
                a.as_ptr(),
                1,
                N as isize,
                b.as_ptr(),
                1,
                N as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::None,
            )
        })
    });
}
