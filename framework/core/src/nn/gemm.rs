//! The one wrapper of `gemm`'s matrix product that `nn` uses: the dense layers' products
//! ([`super::dense`]) and the convolutional torso's ([`super::conv`]). In portable arithmetic
//! ([`super::Arithmetic::Portable`]) it hands every product to [`super::portable`]'s kernel.

/// Which threads a product may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Threads {
    /// As dfdx's matmul kernel: `gemm`'s Rayon parallelism over the current pool, which the
    /// dense layers reproduce bit for bit; the calling thread alone inside
    /// [`super::with_subnormals_flushed`], since other threads run in their own
    /// floating-point mode.
    AsDfdx,
    /// The calling thread alone, so results do not depend on the machine's core count (the
    /// torso).
    Caller,
}

/// The length a slice needs to hold a `rows × cols` matrix with `[row, column]` strides `s`.
pub(crate) fn span(rows: usize, cols: usize, s: [usize; 2]) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * s[0] + (cols - 1) * s[1] + 1
    }
}

/// `c = a·b`, or `c += a·b` when `accumulate`: `(m, k, n)` with `a: m × k`, `b: k × n`,
/// `c: m × n`, each given by its `[row, column]` strides, with the arguments dfdx's CPU matmul
/// kernel passes to `gemm`; in portable arithmetic by [`super::portable`]'s kernel (on the
/// calling thread, whatever `threads` says: its results do not depend on threads anyway).
///
/// # Panics
/// If a slice is too short for its shape and strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
    a: &[f32],
    a_strides: [usize; 2],
    b: &[f32],
    b_strides: [usize; 2],
    c: &mut [f32],
    c_strides: [usize; 2],
    threads: Threads,
) {
    assert!(a.len() >= span(m, k, a_strides) && b.len() >= span(k, n, b_strides));
    assert!(c.len() >= span(m, n, c_strides));
    if super::arith::portable() {
        super::portable::matmul(
            (m, k, n),
            accumulate,
            a,
            a_strides,
            b,
            b_strides,
            c,
            c_strides,
        );
        return;
    }
    let parallelism = match threads {
        Threads::AsDfdx if !super::flush::active() => {
            gemm::Parallelism::Rayon(rayon::current_num_threads())
        }
        _ => gemm::Parallelism::None,
    };
    // SAFETY: the asserts keep every index gemm reads (a, b) and writes (c) inside the
    // slices; c does not alias a or b (it is borrowed mutably).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            c_strides[1] as isize,
            c_strides[0] as isize,
            accumulate,
            a.as_ptr(),
            a_strides[1] as isize,
            a_strides[0] as isize,
            b.as_ptr(),
            b_strides[1] as isize,
            b_strides[0] as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}
