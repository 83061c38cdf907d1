//! The matrix product of portable arithmetic ([`super::Arithmetic::Portable`]): one order of
//! operations for every output, whatever the CPU, so that its rounding is the same everywhere.
//!
//! **The order.** `c = a·b` (or `c += a·b` when accumulating), `a: m × k`, `b: k × n`: every
//! output is its own chain of `k` fused multiply-adds in increasing `k`,
//!
//! ```text
//! acc = c[i,j] if accumulating, else +0
//! for t in 0..k: acc = fma(a[i,t], b[t,j], acc)     // IEEE fusedMultiplyAdd, one rounding
//! c[i,j] = acc
//! ```
//!
//! with no split of `k` into blocks and no horizontal (across-lane) sum. A SIMD path only
//! computes several such chains at once, one output per lane (lanes hold different columns
//! `j`, or different rows `i` when the problem is computed transposed, which changes no
//! product: `fma(x, y, acc) = fma(y, x, acc)` exactly); register blocking, packing of `b`
//! and padding of the last columns move values, never change which operations each output
//! gets. So the lane width (4, 8 or 16), the instruction set and the thread count cannot
//! change a bit of the result, by construction; `reference` (tests) is the plain loop of the
//! definition, and the tests run every path this CPU offers against it.
//!
//! **The paths**, chosen at run time ([`Kernel::selected`]): AVX-512F (16 lanes) or AVX2+FMA
//! (8 lanes) on x86-64, NEON (4 lanes) on AArch64, else the scalar reference. Each computes
//! 6 rows × 2 vectors of outputs per block from one load of `b`'s row per `k` and one
//! broadcast of each of `a`'s 6 values, walking `k` and `n` in runs of 256 so that the piece
//! of `b` in use stays in cache (a run continues each chain from the partial sum it stored in
//! `c`, which reads back exactly); `b` is read where it lies when its rows are contiguous,
//! else packed. On the callers' shapes it runs at `gemm`'s speed (ignored test
//! `portable_kernel_speed`). `$USN_PORTABLE_KERNEL` (`scalar`, `avx2`, `avx512`,
//! `neon`) or [`force_kernel`] picks one, e.g. to check that a whole training run gives the
//! same bits on the scalar path.

// Without a SIMD path (neither x86-64 nor AArch64) the blocked kernel is unused.
#![cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]

use super::gemm::span;
use std::sync::atomic::{AtomicU8, Ordering};

/// One implementation of the portable product.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Plain loops with `f32::mul_add` (every CPU).
    Scalar,
    /// x86-64 AVX2 + FMA, 8 lanes.
    Avx2,
    /// x86-64 AVX-512F, 16 lanes.
    Avx512,
    /// AArch64 NEON, 4 lanes.
    Neon,
}

impl Kernel {
    const ALL: [Kernel; 4] = [Kernel::Scalar, Kernel::Avx2, Kernel::Avx512, Kernel::Neon];

    /// The name `$USN_PORTABLE_KERNEL` takes.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
            Kernel::Neon => "neon",
        }
    }

    /// Whether this CPU can run it.
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "aarch64")]
            Kernel::Neon => std::arch::is_aarch64_feature_detected!("neon"),
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// Every kernel this CPU can run, the scalar reference first.
    pub fn available() -> Vec<Kernel> {
        Self::ALL.into_iter().filter(|k| k.is_available()).collect()
    }

    /// The kernel products use: the one [`force_kernel`] set, else `$USN_PORTABLE_KERNEL`
    /// (when it names one this CPU runs), else the widest this CPU runs.
    pub fn selected() -> Kernel {
        match FORCED.load(Ordering::Relaxed) {
            0 => *DEFAULT.get_or_init(|| {
                let wanted = std::env::var("USN_PORTABLE_KERNEL").ok();
                let by_name = Self::ALL
                    .into_iter()
                    .find(|k| wanted.as_deref() == Some(k.name()) && k.is_available());
                by_name.unwrap_or_else(|| {
                    [Kernel::Avx512, Kernel::Avx2, Kernel::Neon]
                        .into_iter()
                        .find(|k| k.is_available())
                        .unwrap_or(Kernel::Scalar)
                })
            }),
            i => Self::ALL[usize::from(i - 1)],
        }
    }
}

static FORCED: AtomicU8 = AtomicU8::new(0);
static DEFAULT: std::sync::OnceLock<Kernel> = std::sync::OnceLock::new();

/// Makes every portable product of the process use `kernel` (`None`: back to
/// [`Kernel::selected`]'s choice). Since every kernel gives the same bits, this changes only
/// speed; it exists to show that (tests, `$USN_PORTABLE_KERNEL`).
///
/// # Panics
/// If this CPU cannot run `kernel`.
pub fn force_kernel(kernel: Option<Kernel>) {
    let code = match kernel {
        None => 0,
        Some(k) => {
            assert!(
                k.is_available(),
                "this CPU cannot run the {} kernel",
                k.name()
            );
            Kernel::ALL.iter().position(|&x| x == k).expect("listed") as u8 + 1
        }
    };
    FORCED.store(code, Ordering::Relaxed);
}

/// A product's operands: `(m, k, n)`, and each matrix by its `[row, column]` strides.
#[derive(Clone, Copy)]
struct Problem {
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
    a: *const f32,
    a_s: [usize; 2],
    b: *const f32,
    b_s: [usize; 2],
    c: *mut f32,
    c_s: [usize; 2],
}

impl Problem {
    /// The same outputs computed as `cᵀ = bᵀ·aᵀ` (each output's chain is unchanged).
    fn transposed(self) -> Problem {
        Problem {
            m: self.n,
            n: self.m,
            a: self.b,
            a_s: [self.b_s[1], self.b_s[0]],
            b: self.a,
            b_s: [self.a_s[1], self.a_s[0]],
            c_s: [self.c_s[1], self.c_s[0]],
            ..self
        }
    }
}

/// `c = a·b`, or `c += a·b` when `accumulate`, in the order of the module's definition, on
/// [`Kernel::selected`]: `(m, k, n)` with `a: m × k`, `b: k × n`, `c: m × n`, each given by its
/// `[row, column]` strides (as [`super::gemm::matmul`]).
///
/// # Panics
/// If a slice is too short for its shape and strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    dims: (usize, usize, usize),
    accumulate: bool,
    a: &[f32],
    a_strides: [usize; 2],
    b: &[f32],
    b_strides: [usize; 2],
    c: &mut [f32],
    c_strides: [usize; 2],
) {
    matmul_with(
        Kernel::selected(),
        dims,
        accumulate,
        (a, a_strides),
        (b, b_strides),
        (c, c_strides),
    );
}

/// [`matmul`] on `kernel`.
///
/// # Panics
/// If a slice is too short for its shape and strides, or this CPU cannot run `kernel`.
fn matmul_with(
    kernel: Kernel,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
    (a, a_s): (&[f32], [usize; 2]),
    (b, b_s): (&[f32], [usize; 2]),
    (c, c_s): (&mut [f32], [usize; 2]),
) {
    assert!(a.len() >= span(m, k, a_s) && b.len() >= span(k, n, b_s));
    assert!(c.len() >= span(m, n, c_s));
    assert!(
        kernel.is_available(),
        "the {} kernel on this CPU",
        kernel.name()
    );
    if m == 0 || n == 0 {
        return;
    }
    // No products: c stays or is zeroed, the same on every path.
    let kernel = if k == 0 { Kernel::Scalar } else { kernel };
    let p = Problem {
        m,
        k,
        n,
        accumulate,
        a: a.as_ptr(),
        a_s,
        b: b.as_ptr(),
        b_s,
        c: c.as_mut_ptr(),
        c_s,
    };
    // SAFETY: the asserts keep every index read (a, b) and written (c) inside the slices; c
    // does not alias a or b (it is borrowed mutably); the kernel runs on this CPU.
    unsafe {
        match kernel {
            Kernel::Scalar => scalar(p),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => x86::avx2(p),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => x86::avx512(p),
            #[cfg(target_arch = "aarch64")]
            Kernel::Neon => arm::neon(p),
            #[allow(unreachable_patterns)]
            _ => unreachable!("checked available"),
        }
    }
}

/// The definition, as plain loops: every output a chain of `f32::mul_add` in increasing `k`,
/// from `c` when accumulating, else from `+0`.
///
/// # Panics
/// If a slice is too short for its shape and strides.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn reference(
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
    a: &[f32],
    a_s: [usize; 2],
    b: &[f32],
    b_s: [usize; 2],
    c: &mut [f32],
    c_s: [usize; 2],
) {
    for i in 0..m {
        for j in 0..n {
            let at = i * c_s[0] + j * c_s[1];
            let mut acc = if accumulate { c[at] } else { 0.0 };
            for t in 0..k {
                acc = a[i * a_s[0] + t * a_s[1]].mul_add(b[t * b_s[0] + j * b_s[1]], acc);
            }
            c[at] = acc;
        }
    }
}

/// [`reference`] on raw operands.
///
/// # Safety
/// Every index of the problem is inside its buffer; c aliases neither a nor b.
unsafe fn scalar(p: Problem) {
    for i in 0..p.m {
        for j in 0..p.n {
            let at = p.c.add(i * p.c_s[0] + j * p.c_s[1]);
            let mut acc = if p.accumulate { *at } else { 0.0 };
            for t in 0..p.k {
                let x = *p.a.add(i * p.a_s[0] + t * p.a_s[1]);
                acc = x.mul_add(*p.b.add(t * p.b_s[0] + j * p.b_s[1]), acc);
            }
            *at = acc;
        }
    }
}

/// One SIMD instruction set: a vector of `LANES` floats and the four operations the blocks
/// use. Each method is one instruction; `fma` is IEEE fusedMultiplyAdd lane by lane.
trait Simd {
    type V: Copy;
    const LANES: usize;
    unsafe fn zero() -> Self::V;
    unsafe fn splat(x: f32) -> Self::V;
    unsafe fn load(p: *const f32) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V);
    /// `a·b + c`, one rounding per lane.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
}

/// Rows per block.
const MR: usize = 6;
/// The widest vector (floats), for the scratch of a block's partial rows.
const MAX_LANES: usize = 16;
/// Cache blocking: `k` is walked in runs of `KC` and `n` in runs of `NC`, so that a packed
/// piece of `b` (`KC × NC`, 256 KiB) stays in cache while every row block uses it. A run of
/// `k` continues each output's chain where the last one stopped (the partial sum is stored
/// in `c` and read back exactly), so the blocking changes no operation.
const KC: usize = 256;
const NC: usize = 256;

thread_local! {
    /// The packed piece of `b`, kept between products.
    static PANELS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The product on SIMD set `S` (inlined into a function compiled for it).
///
/// # Safety
/// As [`scalar`], on a CPU with `S`'s instructions.
#[inline(always)]
unsafe fn simd<S: Simd>(mut p: Problem) {
    let lanes = S::LANES;
    let nr = 2 * lanes;
    // Lanes run along c's columns: transposed when c is column-major, or when it has fewer
    // columns than a vector and more rows.
    if (p.c_s[1] != 1 && p.c_s[0] == 1) || (p.n < lanes && p.m > p.n) {
        p = p.transposed();
    }
    // Taken out of the thread's store for the product (a closure would not be compiled
    // with `S`'s instructions), and put back after.
    let mut panels = PANELS.with(|p| std::mem::take(&mut *p.borrow_mut()));
    let size = KC.min(p.k) * NC.min(p.n).next_multiple_of(nr);
    if panels.len() < size {
        panels.resize(size, 0.0);
    }
    for j0 in (0..p.n).step_by(NC) {
        let nc = NC.min(p.n - j0);
        for k0 in (0..p.k).step_by(KC) {
            let kc = KC.min(p.k - k0);
            pack(&p, (k0, kc), (j0, nc), nr, lanes, &mut panels);
            let load_c = p.accumulate || k0 > 0;
            for i in (0..p.m).step_by(MR) {
                for (q, j) in (j0..j0 + nc).step_by(nr).enumerate() {
                    let width = nr.min(j0 + nc - j);
                    let (b, b_row) = if direct(&p, width, nr) {
                        (p.b.add(k0 * p.b_s[0] + j), p.b_s[0])
                    } else {
                        let stride = if width > lanes { nr } else { lanes };
                        (panels.as_ptr().add(q * kc * nr), stride)
                    };
                    let at = Block {
                        i,
                        j,
                        k0,
                        kc,
                        load_c,
                        b,
                        b_row,
                        width,
                    };
                    macro_rules! rows {
                        ($($r:literal)*) => {
                            match (MR.min(p.m - i), width > lanes) {
                                $(($r, true) => block::<S, $r, 2>(&p, &at),
                                  ($r, false) => block::<S, $r, 1>(&p, &at),)*
                                _ => unreachable!("1 to {MR} rows"),
                            }
                        };
                    }
                    rows!(1 2 3 4 5 6);
                }
            }
        }
    }
    PANELS.with(|p| *p.borrow_mut() = panels);
}

/// Whether a block of `width` columns reads `b` where it lies: its rows are contiguous and
/// it has all `nr` columns.
#[inline(always)]
fn direct(p: &Problem, width: usize, nr: usize) -> bool {
    p.b_s[1] == 1 && width == nr
}

/// The panels of `b[k0..k0 + kc, j0..j0 + nc]` that are not read in place ([`direct`])
/// into `panels`: one panel per `nr` columns, `kc` rows of `nr` values each (`lanes` for a
/// last panel of at most `lanes` columns), columns past the matrix zero (their lanes are
/// computed and dropped).
///
/// # Safety
/// As [`scalar`]; `panels` holds `kc · nc` rounded up to panels.
#[inline(always)]
unsafe fn pack(
    p: &Problem,
    (k0, kc): (usize, usize),
    (j0, nc): (usize, usize),
    nr: usize,
    lanes: usize,
    panels: &mut [f32],
) {
    for (q, j) in (j0..j0 + nc).step_by(nr).enumerate() {
        let width = nr.min(j0 + nc - j);
        if direct(p, width, nr) {
            continue;
        }
        let stride = if width > lanes { nr } else { lanes };
        let panel = &mut panels[q * kc * nr..q * kc * nr + kc * stride];
        let src = p.b.add(k0 * p.b_s[0] + j * p.b_s[1]);
        if p.b_s[1] == 1 {
            for (t, row) in panel.chunks_exact_mut(stride).enumerate() {
                let from = src.add(t * p.b_s[0]);
                for (jj, v) in row.iter_mut().enumerate() {
                    *v = if jj < width { *from.add(jj) } else { 0.0 };
                }
            }
        } else {
            // Columns of b contiguous (a transposed operand): read down each column.
            for jj in 0..stride {
                let from = src.add(jj * p.b_s[1]);
                for t in 0..kc {
                    panel[t * stride + jj] = if jj < width {
                        *from.add(t * p.b_s[0])
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// Where one block of outputs lies: rows from `i`, columns from `j` (`width` of them are
/// outputs), the run `k0..k0 + kc` of its chains, whether the chains start from `c` (or from
/// `+0`), and where its rows of `b` start, `b_row` apart.
struct Block {
    i: usize,
    j: usize,
    k0: usize,
    kc: usize,
    load_c: bool,
    b: *const f32,
    b_row: usize,
    width: usize,
}

/// The `R × (NV·LANES)` block of outputs `at`: `R·NV` accumulators, each lane one output's
/// chain over `at`'s run of `k`.
#[inline(always)]
unsafe fn block<S: Simd, const R: usize, const NV: usize>(p: &Problem, at: &Block) {
    let lanes = S::LANES;
    let (i, j, width) = (at.i, at.j, at.width);
    let full = p.c_s[1] == 1 && width == NV * lanes;
    let mut acc = [[S::zero(); NV]; R];
    let mut scratch = [0.0f32; 2 * MAX_LANES];
    if at.load_c {
        for (r, row) in acc.iter_mut().enumerate() {
            let c = p.c.add((i + r) * p.c_s[0] + j * p.c_s[1]);
            if full {
                for (v, a) in row.iter_mut().enumerate() {
                    *a = S::load(c.add(v * lanes));
                }
            } else {
                for (jj, s) in scratch[..width].iter_mut().enumerate() {
                    *s = *c.add(jj * p.c_s[1]);
                }
                for (v, a) in row.iter_mut().enumerate() {
                    *a = S::load(scratch.as_ptr().add(v * lanes));
                }
            }
        }
    }
    let a_rows: [*const f32; R] =
        std::array::from_fn(|r| p.a.add((i + r) * p.a_s[0] + at.k0 * p.a_s[1]));
    for t in 0..at.kc {
        let bt = at.b.add(t * at.b_row);
        let bv: [S::V; NV] = std::array::from_fn(|v| S::load(bt.add(v * lanes)));
        for r in 0..R {
            let x = S::splat(*a_rows[r].add(t * p.a_s[1]));
            for v in 0..NV {
                acc[r][v] = S::fma(x, bv[v], acc[r][v]);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        let c = p.c.add((i + r) * p.c_s[0] + j * p.c_s[1]);
        if full {
            for (v, &a) in row.iter().enumerate() {
                S::store(c.add(v * lanes), a);
            }
        } else {
            for (v, &a) in row.iter().enumerate() {
                S::store(scratch.as_mut_ptr().add(v * lanes), a);
            }
            for (jj, &s) in scratch[..width].iter().enumerate() {
                *c.add(jj * p.c_s[1]) = s;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{simd, Problem, Simd};
    use std::arch::x86_64::*;

    pub(super) struct Avx2;
    impl Simd for Avx2 {
        type V = __m256;
        const LANES: usize = 8;
        #[inline(always)]
        unsafe fn zero() -> __m256 {
            _mm256_setzero_ps()
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            _mm256_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            _mm256_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            _mm256_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            _mm256_fmadd_ps(a, b, c)
        }
    }

    pub(super) struct Avx512;
    impl Simd for Avx512 {
        type V = __m512;
        const LANES: usize = 16;
        #[inline(always)]
        unsafe fn zero() -> __m512 {
            _mm512_setzero_ps()
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            _mm512_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            _mm512_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            _mm512_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            _mm512_fmadd_ps(a, b, c)
        }
    }

    /// # Safety
    /// As [`super::scalar`], on a CPU with AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn avx2(p: Problem) {
        simd::<Avx2>(p)
    }

    /// # Safety
    /// As [`super::scalar`], on a CPU with AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn avx512(p: Problem) {
        simd::<Avx512>(p)
    }
}

#[cfg(target_arch = "aarch64")]
mod arm {
    use super::{simd, Problem, Simd};
    use std::arch::aarch64::*;

    pub(super) struct Neon;
    impl Simd for Neon {
        type V = float32x4_t;
        const LANES: usize = 4;
        #[inline(always)]
        unsafe fn zero() -> float32x4_t {
            vdupq_n_f32(0.0)
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> float32x4_t {
            vdupq_n_f32(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> float32x4_t {
            vld1q_f32(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: float32x4_t) {
            vst1q_f32(p, v)
        }
        #[inline(always)]
        unsafe fn fma(a: float32x4_t, b: float32x4_t, c: float32x4_t) -> float32x4_t {
            // vfmaq_f32(c, a, b) = c + a·b, fused.
            vfmaq_f32(c, a, b)
        }
    }

    /// # Safety
    /// As [`super::scalar`], on a CPU with NEON.
    #[target_feature(enable = "neon")]
    pub(super) unsafe fn neon(p: Problem) {
        simd::<Neon>(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Values spread over many magnitudes and both signs, so that a sum's rounding depends
    /// on its order: an order or a fusion other than the definition's shows.
    fn values(rng: &mut impl Rng, n: usize) -> Vec<f32> {
        (0..n)
            .map(|_| {
                let e = rng.gen_range(-12..12);
                let m: f32 = rng.gen_range(-1.0..1.0);
                m * 2f32.powi(e)
            })
            .collect()
    }

    /// The operand layouts the callers use (`nn/dense.rs`, `nn/conv.rs`), by name: `a` and
    /// `b` row-major or transposed, `c` row- or column-major.
    #[derive(Clone, Copy, Debug)]
    struct Layout {
        a_t: bool,
        b_t: bool,
        c_t: bool,
    }

    fn strides(rows: usize, cols: usize, transposed: bool) -> [usize; 2] {
        if transposed {
            [1, rows]
        } else {
            [cols, 1]
        }
    }

    /// Runs `(m, k, n)` in `layout` on `kernel` and on the reference; the two outputs.
    fn both(
        kernel: Kernel,
        (m, k, n): (usize, usize, usize),
        layout: Layout,
        accumulate: bool,
        rng: &mut impl Rng,
    ) -> (Vec<f32>, Vec<f32>) {
        let a = values(rng, m * k);
        let b = values(rng, k * n);
        let c0 = values(rng, m * n);
        let (a_s, b_s, c_s) = (
            strides(m, k, layout.a_t),
            strides(k, n, layout.b_t),
            strides(m, n, layout.c_t),
        );
        let mut want = c0.clone();
        reference((m, k, n), accumulate, &a, a_s, &b, b_s, &mut want, c_s);
        let mut got = c0;
        matmul_with(
            kernel,
            (m, k, n),
            accumulate,
            (&a, a_s),
            (&b, b_s),
            (&mut got, c_s),
        );
        (want, got)
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Asserts bit equality, naming the first output that differs.
    fn assert_same_bits(got: &[f32], want: &[f32], what: impl std::fmt::Display) {
        assert_eq!(got.len(), want.len());
        if let Some(at) = (0..got.len()).find(|&i| got[i].to_bits() != want[i].to_bits()) {
            panic!(
                "{what}: output {at} of {} is {:e}, the reference's {:e}",
                got.len(),
                got[at],
                want[at]
            );
        }
    }

    /// Every kernel this CPU offers gives the reference's bits on every shape (1, odd sizes,
    /// sizes below, at and past each lane width and block height; `k = 0`), in every operand
    /// layout the callers use, accumulating and not.
    #[test]
    fn every_kernel_this_cpu_offers_gives_the_references_bits() {
        let kernels = Kernel::available();
        eprintln!(
            "kernels on this CPU: {:?}",
            kernels.iter().map(|k| k.name()).collect::<Vec<_>>()
        );
        let sizes = [
            1usize, 2, 3, 4, 5, 6, 7, 8, 9, 13, 16, 17, 31, 32, 33, 47, 64,
        ];
        let mut rng = rand::rngs::StdRng::seed_from_u64(23);
        let mut cases = 0;
        for &kernel in &kernels {
            for (si, &m) in sizes.iter().enumerate() {
                for (sj, &n) in sizes.iter().enumerate() {
                    let k = [0, 1, 3, 8, 29, 64][(si + 2 * sj) % 6];
                    for layout in 0..8u8 {
                        let layout = Layout {
                            a_t: layout & 1 != 0,
                            b_t: layout & 2 != 0,
                            c_t: layout & 4 != 0,
                        };
                        for accumulate in [false, true] {
                            let (want, got) = both(kernel, (m, k, n), layout, accumulate, &mut rng);
                            assert_same_bits(
                                &got,
                                &want,
                                format_args!(
                                    "{kernel:?} ({m}, {k}, {n}) {layout:?} accumulate {accumulate}"
                                ),
                            );
                            cases += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(cases, kernels.len() * sizes.len() * sizes.len() * 16);
    }

    /// The callers' real shapes: the paper's MLP at batch 64 (forward, both gradients), the
    /// Nature-CNN torso's products of one image, and shapes past the cache blocking.
    #[test]
    fn every_kernel_gives_the_references_bits_on_the_callers_shapes() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let row = Layout {
            a_t: false,
            b_t: false,
            c_t: false,
        };
        let shapes = [
            // Dense forward x·W, ∂x = g·Wᵀ, ∂W = xᵀ·g.
            ((64, 8, 32), row, false),
            ((64, 32, 4), row, false),
            ((64, 4, 32), Layout { b_t: true, ..row }, true),
            ((32, 64, 4), Layout { a_t: true, ..row }, true),
            // Conv forward W·cols, ∂Wᵀ = dZ·colsᵀ (column-major c), ∂cols = Wᵀ·dZ.
            ((32, 256, 400), row, true),
            (
                (64, 81, 256),
                Layout {
                    b_t: true,
                    c_t: true,
                    ..row
                },
                true,
            ),
            ((512, 64, 81), Layout { a_t: true, ..row }, false),
            // The 3136 → 512 layer's three products (narrowed): k and n past the cache
            // blocking's runs (256), so chains continue across runs.
            ((32, 3136, 40), row, false),
            ((32, 40, 600), Layout { b_t: true, ..row }, true),
            ((600, 32, 40), Layout { a_t: true, ..row }, true),
            ((13, 517, 300), Layout { a_t: true, ..row }, false),
            (
                (300, 517, 13),
                Layout {
                    b_t: true,
                    c_t: true,
                    ..row
                },
                true,
            ),
        ];
        for kernel in Kernel::available() {
            for &(dims, layout, accumulate) in &shapes {
                let (want, got) = both(kernel, dims, layout, accumulate, &mut rng);
                assert_same_bits(&got, &want, format_args!("{kernel:?} {dims:?} {layout:?}"));
            }
        }
    }

    /// The reference is the definition, checked against an order it is not: summing `k`
    /// backwards, or multiplying and adding with two roundings, gives other bits on these
    /// operands (so a kernel that did either would fail the tests above).
    #[test]
    fn the_reference_order_is_observable() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let (m, k, n) = (8, 64, 8);
        let a = values(&mut rng, m * k);
        let b = values(&mut rng, k * n);
        let mut c = vec![0.0; m * n];
        reference((m, k, n), false, &a, [k, 1], &b, [n, 1], &mut c, [n, 1]);
        let other = |f: &dyn Fn(f32, f32, f32) -> f32, backwards: bool| -> Vec<f32> {
            let mut out = vec![0.0; m * n];
            for i in 0..m {
                for j in 0..n {
                    let mut acc = 0.0;
                    for t in 0..k {
                        let t = if backwards { k - 1 - t } else { t };
                        acc = f(a[i * k + t], b[t * n + j], acc);
                    }
                    out[i * n + j] = acc;
                }
            }
            out
        };
        let fused = |x: f32, y: f32, acc: f32| x.mul_add(y, acc);
        let unfused = |x: f32, y: f32, acc: f32| acc + x * y;
        assert_eq!(bits(&other(&fused, false)), bits(&c));
        assert_ne!(bits(&other(&fused, true)), bits(&c), "backwards");
        assert_ne!(bits(&other(&unfused, false)), bits(&c), "unfused");
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    /// Not a test: GFLOP/s of the callers' shapes, native `gemm` against each kernel
    /// (`cargo test -p usn-core --release -- --ignored --nocapture portable_kernel_speed`).
    #[test]
    #[ignore]
    fn portable_kernel_speed() {
        type Shape = ((usize, usize, usize), [bool; 3], bool);
        let shapes: [Shape; 9] = [
            ((32, 256, 400), [false, false, false], true),
            ((32, 400, 256), [false, true, true], true),
            ((64, 512, 81), [false, false, false], true),
            ((64, 81, 512), [false, true, true], true),
            ((512, 64, 81), [true, false, false], false),
            ((32, 3136, 512), [false, false, false], false),
            ((32, 512, 3136), [false, true, false], true),
            ((3136, 32, 512), [true, false, false], true),
            ((64, 32, 32), [false, false, false], false),
        ];
        let st = |r: usize, c: usize, t: bool| if t { [1, r] } else { [c, 1] };
        for ((m, k, n), [at, bt, ct], acc) in shapes {
            let a = vec![0.5f32; m * k];
            let b = vec![0.25f32; k * n];
            let mut c = vec![0.0f32; m * n];
            let (a_s, b_s, c_s) = (st(m, k, at), st(k, n, bt), st(m, n, ct));
            let reps = (1e9 / (m * k * n) as f64).max(1.0) as usize;
            let flop = 2.0 * (m * k * n * reps) as f64;
            let t = std::time::Instant::now();
            for _ in 0..reps {
                super::super::gemm::matmul(
                    (m, k, n),
                    acc,
                    &a,
                    a_s,
                    &b,
                    b_s,
                    &mut c,
                    c_s,
                    super::super::gemm::Threads::Caller,
                );
            }
            let native = flop / t.elapsed().as_secs_f64() / 1e9;
            let mut line = format!("({m:4}, {k:4}, {n:4}) native {native:6.1}");
            for kernel in Kernel::available() {
                if kernel == Kernel::Scalar {
                    continue;
                }
                let t = std::time::Instant::now();
                for _ in 0..reps {
                    matmul_with(kernel, (m, k, n), acc, (&a, a_s), (&b, b_s), (&mut c, c_s));
                }
                let g = flop / t.elapsed().as_secs_f64() / 1e9;
                line += &format!("  {} {g:6.1}", kernel.name());
            }
            eprintln!("{line} GFLOP/s");
        }
    }
}
