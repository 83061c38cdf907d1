//! Training with subnormal floats flushed to zero: a scoped CPU mode in which values of
//! magnitude below 2⁻¹²⁶ read and are written as 0 (x86-64: MXCSR `FTZ | DAZ`; AArch64:
//! `FPCR.FZ`), as TensorFlow runs its CPU kernels and `torch.set_flush_denormal(True)` does.
//!
//! Arithmetic on subnormals takes a microcode assist, 50–100× slower than on normal floats
//! (≈ 40 ns against 0.5 ns per value of Adam's update here), and a vector instruction pays it
//! when one lane is subnormal. Training produces them where it converges: Adam's first moment
//! decays geometrically through the subnormal range for every parameter whose gradient
//! vanishes (a dead ReLU unit's), and confident softmax outputs underflow. In issue 14's
//! 20-epoch BC run that was a fifth of the time. Flushing changes a result only where a
//! subnormal arises, and then by less than 2⁻¹²⁶ at that step.
//!
//! The mode is switched on by the network arithmetic itself — the dense layers' forward pass,
//! every back-propagation, the convolutional torso, Adam's update — and only on a thread inside
//! [`with_subnormals_flushed`]. So environments (and Python's, through the gymnasium bridge),
//! noise models and WebAssembly plugins keep IEEE arithmetic in the same trial. `usn run` and
//! `usn study` train every learner inside it (the runner's `TRIAL_FORMAT` says so); expert
//! training and demonstration collection stay outside, so cached experts and demonstrations
//! stay valid. Inside, the dense layers' products run on the calling thread.

/// Runs `f`, in which the network arithmetic of this thread (`nn`: forward and backward passes,
/// Adam) flushes subnormal floats to zero. On a CPU without such a mode (neither x86-64 nor
/// AArch64) it keeps IEEE arithmetic.
pub fn with_subnormals_flushed<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            ACTIVE.with(|a| a.set(self.0));
        }
    }
    let _restore = Restore(ACTIVE.with(|a| a.replace(true)));
    f()
}

/// Whether this thread is inside [`with_subnormals_flushed`].
pub(crate) fn active() -> bool {
    ACTIVE.with(std::cell::Cell::get)
}

thread_local! {
    static ACTIVE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` (a piece of network arithmetic) with subnormals flushed to zero when this thread
/// is inside [`with_subnormals_flushed`], with the mode it found otherwise; the mode is
/// restored afterwards, also when `f` panics.
pub(crate) fn region<R>(f: impl FnOnce() -> R) -> R {
    if !active() {
        return f();
    }
    let Some(previous) = mode::enter() else {
        return f();
    };
    struct Restore(mode::Saved);
    impl Drop for Restore {
        fn drop(&mut self) {
            mode::leave(self.0);
        }
    }
    let _restore = Restore(previous);
    f()
}

#[cfg(target_arch = "x86_64")]
mod mode {
    use std::arch::asm;

    pub(super) type Saved = u32;
    /// MXCSR's flush-to-zero (bit 15) and denormals-are-zero (bit 6).
    const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);

    pub(super) fn enter() -> Option<Saved> {
        let mut saved: u32 = 0;
        // SAFETY: stmxcsr stores the 32-bit MXCSR to the given address; ldmxcsr loads a value
        // that differs from the saved one only in the FTZ and DAZ bits (valid on every x86-64).
        unsafe {
            asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack, preserves_flags));
            let flushing = saved | FTZ_DAZ;
            asm!("ldmxcsr [{}]", in(reg) &flushing, options(nostack, preserves_flags));
        }
        Some(saved)
    }

    pub(super) fn leave(saved: Saved) {
        // SAFETY: restores the value stmxcsr read in `enter`.
        unsafe { asm!("ldmxcsr [{}]", in(reg) &saved, options(nostack, preserves_flags)) };
    }
}

#[cfg(target_arch = "aarch64")]
mod mode {
    use std::arch::asm;

    pub(super) type Saved = u64;
    /// FPCR's flush-to-zero bit.
    const FZ: u64 = 1 << 24;

    pub(super) fn enter() -> Option<Saved> {
        let saved: u64;
        // SAFETY: reads FPCR, then sets its FZ bit, which only changes how subnormals round.
        unsafe {
            asm!("mrs {}, fpcr", out(reg) saved, options(nostack, preserves_flags));
            asm!("msr fpcr, {}", in(reg) saved | FZ, options(nostack, preserves_flags));
        }
        Some(saved)
    }

    pub(super) fn leave(saved: Saved) {
        // SAFETY: restores the value read in `enter`.
        unsafe { asm!("msr fpcr, {}", in(reg) saved, options(nostack, preserves_flags)) };
    }
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
mod mode {
    // No mode switch: `with_subnormals_flushed` runs its closure with IEEE arithmetic.
    pub(super) type Saved = ();

    pub(super) fn enter() -> Option<Saved> {
        None
    }

    pub(super) fn leave(_: Saved) {}
}

#[cfg(test)]
mod tests {
    use super::{active, region, with_subnormals_flushed};
    use std::hint::black_box;

    const FLUSHES: bool = cfg!(any(target_arch = "x86_64", target_arch = "aarch64"));

    fn subnormal(x: f32) -> bool {
        x != 0.0 && !x.is_normal()
    }

    /// Known answers: in a region inside `with_subnormals_flushed`, a subnormal product is 0
    /// and a subnormal input reads as 0; in a region outside it, and outside regions, IEEE
    /// gradual underflow.
    #[test]
    fn subnormals_flush_in_regions_inside_and_only_there() {
        let tiny = black_box(1e-20f32);
        let sub = black_box(1e-40f32);
        let ops = || {
            (
                black_box(tiny) * black_box(tiny),
                black_box(sub) * black_box(1.0),
            )
        };
        assert!(subnormal(sub) && subnormal(ops().0));
        assert!(subnormal(region(ops).0), "a region outside flushed");
        let (inside, plain) = with_subnormals_flushed(|| (region(ops), ops()));
        if FLUSHES {
            assert_eq!(inside, (0.0, 0.0));
        }
        assert!(
            subnormal(plain.0) && plain.1 == sub,
            "code outside a region flushed"
        );
        assert!(subnormal(ops().0) && !active());
    }

    /// The previous mode comes back after nesting and after a panic inside.
    #[test]
    fn the_mode_is_restored_after_nesting_and_panics() {
        let sub = black_box(1e-40f32);
        with_subnormals_flushed(|| {
            with_subnormals_flushed(|| ());
            assert!(active());
            region(|| region(|| ()));
            let after = region(|| black_box(sub) * black_box(1.0));
            if FLUSHES {
                assert_eq!(after, 0.0);
            }
        });
        let caught =
            std::panic::catch_unwind(|| with_subnormals_flushed(|| region(|| panic!("inside"))));
        assert!(caught.is_err());
        assert!(!active());
        assert_eq!(black_box(sub) * black_box(1.0), sub);
    }
}
