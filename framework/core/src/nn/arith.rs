//! Native or portable arithmetic: a scoped mode of the calling thread
//! ([`with_arithmetic`]) that decides how the network arithmetic rounds.
//!
//! - [`Arithmetic::Native`]: the matrix products run on the `gemm` crate, whose
//!   kernels pick their tile sizes and the order in which they add the products by the
//!   instruction set they find at run time (AVX2, AVX-512, NEON, …), and the transcendental
//!   functions are the platform's (`f32::exp` is the C library's `expf`, itself dispatched by
//!   CPU in glibc). Deterministic on one machine; a sum can round differently on another CPU
//!   in its last bit, and a training run amplifies that.
//! - [`Arithmetic::Portable`] (the default of every thread and of recipes): every matrix product of the networks goes through
//!   [`super::portable`]'s kernel, whose every output is one chain of fused multiply-adds in
//!   a fixed order whatever the lane width, and the transcendental functions below are the
//!   `libm` crate's (pure Rust, the same operations on every target). The rest of the
//!   network arithmetic (element-wise operations, reductions, dfdx's loss operations, Adam)
//!   is plain IEEE single operations in program order, which Rust neither reorders nor
//!   fuses, with no choice by CPU: so a training run gives the same bits on every CPU.
//!
//! The mode is read by the network code itself ([`super::Network`]'s passes, the losses,
//! [`super::Adam`], the uncertainty estimators), so it reaches every learner without a
//! parameter. Every thread starts in portable mode, so the same code gives the same bits on
//! every CPU unless a caller asks for native speed; `usn run` computes a recipe's whole
//! pipeline (expert training, demonstration collection, noise models that train a network,
//! every trial's training and evaluation) in its `experiment.arithmetic` mode.

use std::cell::Cell;

/// How the network arithmetic rounds (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Arithmetic {
    /// The fastest kernels of this CPU and the platform's functions: deterministic on one
    /// machine, last bits may differ across instruction sets.
    Native,
    /// One order of operations and `libm`'s functions: the same bits on every CPU (the
    /// default).
    #[default]
    Portable,
}

impl Arithmetic {
    /// Both modes, by their recipe name.
    pub const ALL: [Arithmetic; 2] = [Arithmetic::Native, Arithmetic::Portable];

    /// The name recipes use (`"native"`, `"portable"`).
    pub fn name(self) -> &'static str {
        match self {
            Arithmetic::Native => "native",
            Arithmetic::Portable => "portable",
        }
    }

    /// The mode of a recipe name.
    pub fn from_name(name: &str) -> Option<Arithmetic> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

thread_local! {
    static MODE: Cell<Arithmetic> = const { Cell::new(Arithmetic::Portable) };
}

/// Runs `f` with this thread's network arithmetic in `mode`; the previous mode comes back
/// afterwards, also when `f` panics.
pub fn with_arithmetic<R>(mode: Arithmetic, f: impl FnOnce() -> R) -> R {
    struct Restore(Arithmetic);
    impl Drop for Restore {
        fn drop(&mut self) {
            MODE.with(|m| m.set(self.0));
        }
    }
    let _restore = Restore(MODE.with(|m| m.replace(mode)));
    f()
}

/// This thread's mode.
pub fn arithmetic() -> Arithmetic {
    MODE.with(Cell::get)
}

/// Whether this thread computes in [`Arithmetic::Portable`].
#[inline]
pub(crate) fn portable() -> bool {
    arithmetic() == Arithmetic::Portable
}

/// `eˣ`: `f32::exp`, or `libm::expf` in portable mode.
#[inline]
pub fn expf(x: f32) -> f32 {
    if portable() {
        libm::expf(x)
    } else {
        x.exp()
    }
}

/// `ln x`: `f32::ln`, or `libm::logf` in portable mode.
#[inline]
pub fn lnf(x: f32) -> f32 {
    if portable() {
        libm::logf(x)
    } else {
        x.ln()
    }
}

/// `eˣ`: `f64::exp`, or `libm::exp` in portable mode.
#[inline]
pub fn exp(x: f64) -> f64 {
    if portable() {
        libm::exp(x)
    } else {
        x.exp()
    }
}

/// `ln x`: `f64::ln`, or `libm::log` in portable mode.
#[inline]
pub fn ln(x: f64) -> f64 {
    if portable() {
        libm::log(x)
    } else {
        x.ln()
    }
}

/// `ln(1 + x)`: `f64::ln_1p`, or `libm::log1p` in portable mode.
#[inline]
pub fn ln_1p(x: f64) -> f64 {
    if portable() {
        libm::log1p(x)
    } else {
        x.ln_1p()
    }
}

/// `xʸ`: `f64::powf`, or `libm::pow` in portable mode.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    if portable() {
        libm::pow(x, y)
    } else {
        x.powf(y)
    }
}

/// `xⁿ`: `f32::powi`, or in portable mode the same square-and-multiply written out here
/// (`f32::powi` calls the runtime's `__powisf2`, this loop in compiler-builtins and libgcc
/// alike; written out, it cannot depend on which runtime is linked). The two agree bit for
/// bit (tested).
#[inline]
pub fn powif(x: f32, n: i32) -> f32 {
    if !portable() {
        return x.powi(n);
    }
    let mut e = n.unsigned_abs();
    let (mut base, mut r) = (x, 1.0f32);
    loop {
        if e & 1 != 0 {
            r *= base;
        }
        e >>= 1;
        if e == 0 {
            break;
        }
        base *= base;
    }
    if n < 0 {
        1.0 / r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hint::black_box;

    /// The mode is scoped: nested, restored after a panic, per thread; every thread starts
    /// portable.
    #[test]
    fn the_mode_is_scoped_and_restored() {
        assert_eq!(arithmetic(), Arithmetic::Portable);
        assert_eq!(Arithmetic::default(), Arithmetic::Portable);
        with_arithmetic(Arithmetic::Native, || {
            assert!(!portable());
            with_arithmetic(Arithmetic::Portable, || assert!(portable()));
            assert!(!portable());
            std::thread::spawn(|| assert!(portable())).join().unwrap();
        });
        let caught =
            std::panic::catch_unwind(|| with_arithmetic(Arithmetic::Native, || panic!("inside")));
        assert!(caught.is_err());
        assert_eq!(arithmetic(), Arithmetic::Portable);
        for a in Arithmetic::ALL {
            assert_eq!(Arithmetic::from_name(a.name()), Some(a));
        }
        assert_eq!(Arithmetic::from_name("fast"), None);
    }

    /// The written-out `powi` is `f32::powi` bit for bit (Adam's bias corrections `βᵗ`), on
    /// Adam's betas and others, over exponents up to a long run's step count and negative.
    #[test]
    fn portable_powi_is_the_runtimes() {
        for x in [
            0.9f32,
            0.999,
            0.5,
            1.5,
            -0.7,
            0.0,
            3.0e-3,
            1.0 + f32::EPSILON,
        ] {
            for n in (-40..2000).chain([16_000, 100_000, i32::MAX, i32::MIN + 1]) {
                let native = black_box(x).powi(black_box(n));
                let portable = with_arithmetic(Arithmetic::Portable, || powif(x, n));
                assert_eq!(native.to_bits(), portable.to_bits(), "{x}^{n}");
            }
        }
    }

    /// The functions take `libm`'s values in portable mode and the platform's otherwise; both
    /// are close (the platform's may differ in the last bit).
    #[test]
    fn functions_follow_the_mode() {
        let x = 0.3712f32;
        let p = |f: &dyn Fn() -> f32| with_arithmetic(Arithmetic::Portable, f);
        assert_eq!(p(&|| expf(x)).to_bits(), libm::expf(x).to_bits());
        assert_eq!(p(&|| lnf(x)).to_bits(), libm::logf(x).to_bits());
        let n = |f: &dyn Fn() -> f32| with_arithmetic(Arithmetic::Native, f);
        assert_eq!(n(&|| expf(x)).to_bits(), x.exp().to_bits());
        assert_eq!(n(&|| lnf(x)).to_bits(), x.ln().to_bits());
        assert_eq!(
            expf(x).to_bits(),
            libm::expf(x).to_bits(),
            "portable by default"
        );
        let y = f64::from(x);
        let q = |f: &dyn Fn() -> f64| with_arithmetic(Arithmetic::Portable, f);
        assert_eq!(q(&|| exp(y)), libm::exp(y));
        assert_eq!(q(&|| ln(y)), libm::log(y));
        assert_eq!(q(&|| ln_1p(y)), libm::log1p(y));
        assert_eq!(q(&|| powf(y, 0.7)), libm::pow(y, 0.7));
        assert!((q(&|| powf(y, 0.7)) - y.powf(0.7)).abs() < 1e-15);
        assert!((p(&|| expf(x)) - x.exp()).abs() <= f32::EPSILON);
    }
}
