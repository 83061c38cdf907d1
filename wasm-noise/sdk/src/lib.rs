//! # usn-noise-sdk — write a usn noise model, compile it to WebAssembly
//!
//! A plugin author implements [`NoiseModel`] (their logic only) and calls
//! [`export_noise_model!`]; the macro exports the ABI v1 functions the usn host expects
//! (`wasm-noise/ABI.md`). Build with `cargo build --release --target wasm32-unknown-unknown`.
//!
//! ```ignore
//! use usn_noise_sdk::{export_noise_model, Config, NoiseModel, SampleRng};
//!
//! struct Symmetric { epsilon: f64 }
//!
//! impl NoiseModel for Symmetric {
//!     fn new(cfg: &Config) -> Result<Self, String> {
//!         Ok(Self { epsilon: f64::from(cfg.epsilon) })
//!     }
//!     fn noise(&self, cfg: &Config, _state: &[f32], action: u32, rng: &mut SampleRng) -> u32 {
//!         if rng.next_f64() < self.epsilon { rng.other_than(action, cfg.num_actions) } else { action }
//!     }
//! }
//!
//! export_noise_model!(Symmetric);
//! ```
//!
//! **Determinism independent of batching**: the randomness of sample `g` (its index in the
//! whole demonstration set) comes from a [`SampleRng`] keyed by `(seed, g)` alone, so one
//! batch, chunks or one call per sample give bit-identical results. [`noise_batch`] is the
//! exact loop the exported `usn_noise_batch` runs; called natively it is the plugin's "native
//! reference".

use serde::de::DeserializeOwned;

/// The ABI version this SDK implements (`usn_abi_version`).
pub const ABI_VERSION: i32 = 1;

/// Return codes of `usn_init` and `usn_noise_batch` (negative = error; see `ABI.md`).
pub mod codes {
    /// Success.
    pub const OK: i32 = 0;
    /// `usn_init`: the model rejected its configuration or parameters.
    pub const ERR_CONFIG: i32 = -1;
    /// `usn_noise_batch` before a successful `usn_init`.
    pub const ERR_NOT_INITIALISED: i32 = -2;
    /// Arguments that do not fit (e.g. a state dimension other than at init).
    pub const ERR_ARGUMENT: i32 = -3;
}

/// A counter-based generator: the stream of sample `index` under `seed` (SplitMix64 seeded by
/// a mix of both). Pure integer arithmetic: the same numbers natively and in WebAssembly.
#[derive(Debug, Clone)]
pub struct SampleRng {
    state: u64,
}

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl SampleRng {
    /// The stream of sample `index` under `seed`.
    pub fn new(seed: u64, index: u64) -> Self {
        Self {
            state: mix(seed ^ mix(index.wrapping_add(GOLDEN).wrapping_mul(GOLDEN))),
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `0..n` (`n ≥ 1`), without modulo bias (Lemire's method with rejection).
    pub fn below(&mut self, n: u32) -> u32 {
        assert!(n > 0, "below(0)");
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u64::from((self.next_u64() >> 32) as u32) * u64::from(n);
            if (m as u32) >= threshold {
                return (m >> 32) as u32;
            }
        }
    }

    /// Uniform among `0..num_actions` except `action`.
    pub fn other_than(&mut self, action: u32, num_actions: u32) -> u32 {
        let r = self.below(num_actions - 1);
        if r >= action {
            r + 1
        } else {
            r
        }
    }
}

/// What a noise instance is configured with (from `usn_init`).
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// |A|.
    pub num_actions: u32,
    /// |S|.
    pub state_dim: u32,
    /// The noise rate ε.
    pub epsilon: f32,
    /// The seed of this noise instance.
    pub seed: u64,
    /// The recipe's `params` table as JSON bytes (`{}` when absent).
    pub params: Vec<u8>,
}

impl Config {
    /// Deserialise the recipe's `params` (JSON) into `T`.
    pub fn params<T: DeserializeOwned>(&self) -> Result<T, String> {
        let bytes: &[u8] = if self.params.is_empty() {
            b"{}"
        } else {
            &self.params
        };
        serde_json::from_slice(bytes).map_err(|e| format!("invalid params: {e}"))
    }
}

/// A noise model: its logic, nothing else.
pub trait NoiseModel: Sized {
    /// Build the model for a noise instance (reject bad parameters with a message).
    fn new(cfg: &Config) -> Result<Self, String>;
    /// The noisy action for one sample; use only `rng` for randomness.
    fn noise(&self, cfg: &Config, state: &[f32], action: u32, rng: &mut SampleRng) -> u32;
}

/// Noisy actions for samples `first_index..first_index + actions.len()`, exactly as the
/// exported `usn_noise_batch` computes them.
pub fn noise_batch<M: NoiseModel>(
    model: &M,
    cfg: &Config,
    states: &[f32],
    actions: &[u32],
    out: &mut [u32],
    first_index: u64,
) {
    let d = cfg.state_dim as usize;
    for (j, (&a, o)) in actions.iter().zip(out.iter_mut()).enumerate() {
        let mut rng = SampleRng::new(cfg.seed, first_index + j as u64);
        *o = model.noise(cfg, &states[j * d..(j + 1) * d], a, &mut rng);
    }
}

#[doc(hidden)]
pub mod __export {
    //! The machinery behind [`crate::export_noise_model!`]: the instance's state, the
    //! allocator the host uses to pass data, and the last error message.
    use super::{codes, noise_batch, Config, NoiseModel};
    use std::any::Any;
    use std::cell::RefCell;

    thread_local! {
        static MODEL: RefCell<Option<(Box<dyn Any>, Config)>> = const { RefCell::new(None) };
        static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
    }

    fn set_error(message: String) {
        LAST_ERROR.with(|e| *e.borrow_mut() = message);
    }

    /// Allocate `len` bytes (8-byte aligned) that the host may write; never freed (a plugin
    /// instance lives for one noise instance).
    pub fn alloc(len: i32) -> i32 {
        let words = (len.max(0) as usize).div_ceil(8);
        let mut v = vec![0u64; words.max(1)];
        let ptr = v.as_mut_ptr();
        std::mem::forget(v);
        ptr as usize as i32
    }

    /// `usn_init`.
    pub fn init<M: NoiseModel + 'static>(
        num_actions: i32,
        state_dim: i32,
        epsilon: f32,
        seed: i64,
        cfg_ptr: i32,
        cfg_len: i32,
    ) -> i32 {
        std::panic::set_hook(Box::new(|info| {
            set_error(format!("the plugin panicked: {info}"))
        }));
        let params = if cfg_len > 0 {
            // SAFETY: the host wrote `cfg_len` bytes at `cfg_ptr`, a block from `alloc`.
            unsafe { std::slice::from_raw_parts(cfg_ptr as usize as *const u8, cfg_len as usize) }
                .to_vec()
        } else {
            Vec::new()
        };
        if num_actions < 2 || state_dim < 0 {
            set_error(format!(
                "bad configuration: {num_actions} actions, state dimension {state_dim}"
            ));
            return codes::ERR_ARGUMENT;
        }
        let cfg = Config {
            num_actions: num_actions as u32,
            state_dim: state_dim as u32,
            epsilon,
            seed: seed as u64,
            params,
        };
        match M::new(&cfg) {
            Ok(model) => {
                MODEL.with(|m| *m.borrow_mut() = Some((Box::new(model), cfg)));
                codes::OK
            }
            Err(message) => {
                set_error(message);
                codes::ERR_CONFIG
            }
        }
    }

    /// `usn_noise_batch`.
    pub fn batch<M: NoiseModel + 'static>(
        states_ptr: i32,
        n: i32,
        state_dim: i32,
        actions_ptr: i32,
        out_ptr: i32,
        first_index: i64,
    ) -> i32 {
        MODEL.with(|m| {
            let guard = m.borrow();
            let Some((model, cfg)) = guard.as_ref() else {
                set_error("usn_noise_batch called before a successful usn_init".into());
                return codes::ERR_NOT_INITIALISED;
            };
            if state_dim as u32 != cfg.state_dim || n < 0 {
                set_error(format!(
                    "batch of {n} states of dimension {state_dim}, initialised with {}",
                    cfg.state_dim
                ));
                return codes::ERR_ARGUMENT;
            }
            let model = model.downcast_ref::<M>().expect("the exported model type");
            let (n, d) = (n as usize, state_dim as usize);
            // SAFETY: the host wrote n·d states and n actions into blocks from `alloc`, and
            // reserved n outputs.
            let (states, actions, out) = unsafe {
                (
                    std::slice::from_raw_parts(states_ptr as usize as *const f32, n * d),
                    std::slice::from_raw_parts(actions_ptr as usize as *const u32, n),
                    std::slice::from_raw_parts_mut(out_ptr as usize as *mut u32, n),
                )
            };
            noise_batch(model, cfg, states, actions, out, first_index as u64);
            codes::OK
        })
    }

    /// `usn_last_error`: `ptr << 32 | len` of the last message (UTF-8), 0 when none.
    pub fn last_error() -> i64 {
        LAST_ERROR.with(|e| {
            let e = e.borrow();
            if e.is_empty() {
                0
            } else {
                ((e.as_ptr() as usize as i64) << 32) | e.len() as i64
            }
        })
    }
}

/// Export the ABI v1 functions for the noise model type `$t`.
#[macro_export]
macro_rules! export_noise_model {
    ($t:ty) => {
        #[no_mangle]
        pub extern "C" fn usn_abi_version() -> i32 {
            $crate::ABI_VERSION
        }
        #[no_mangle]
        pub extern "C" fn usn_alloc(len: i32) -> i32 {
            $crate::__export::alloc(len)
        }
        #[no_mangle]
        pub extern "C" fn usn_init(
            num_actions: i32,
            state_dim: i32,
            epsilon: f32,
            seed: i64,
            cfg_ptr: i32,
            cfg_len: i32,
        ) -> i32 {
            $crate::__export::init::<$t>(num_actions, state_dim, epsilon, seed, cfg_ptr, cfg_len)
        }
        #[no_mangle]
        pub extern "C" fn usn_noise_batch(
            states_ptr: i32,
            n: i32,
            state_dim: i32,
            actions_ptr: i32,
            out_ptr: i32,
            first_index: i64,
        ) -> i32 {
            $crate::__export::batch::<$t>(
                states_ptr,
                n,
                state_dim,
                actions_ptr,
                out_ptr,
                first_index,
            )
        }
        #[no_mangle]
        pub extern "C" fn usn_last_error() -> i64 {
            $crate::__export::last_error()
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Flip;
    impl NoiseModel for Flip {
        fn new(_: &Config) -> Result<Self, String> {
            Ok(Flip)
        }
        fn noise(&self, cfg: &Config, _: &[f32], a: u32, rng: &mut SampleRng) -> u32 {
            if rng.next_f64() < f64::from(cfg.epsilon) {
                rng.other_than(a, cfg.num_actions)
            } else {
                a
            }
        }
    }

    #[test]
    fn batching_does_not_change_the_result() {
        let cfg = Config {
            num_actions: 4,
            state_dim: 2,
            epsilon: 0.4,
            seed: 9,
            params: vec![],
        };
        let n = 1000;
        let states: Vec<f32> = (0..2 * n).map(|i| i as f32).collect();
        let actions: Vec<u32> = (0..n as u32).map(|i| i % 4).collect();
        let mut whole = vec![0; n];
        noise_batch(&Flip, &cfg, &states, &actions, &mut whole, 0);
        let mut pieces = vec![0; n];
        for start in (0..n).step_by(37) {
            let end = (start + 37).min(n);
            noise_batch(
                &Flip,
                &cfg,
                &states[2 * start..2 * end],
                &actions[start..end],
                &mut pieces[start..end],
                start as u64,
            );
        }
        assert_eq!(whole, pieces);
        let flips = whole.iter().zip(&actions).filter(|(a, b)| a != b).count() as f64 / n as f64;
        assert!(
            (flips - 0.4).abs() < 3.0 * (0.24f64 / n as f64).sqrt(),
            "{flips}"
        );
    }

    #[test]
    fn generator_is_uniform_and_keyed_by_seed_and_index() {
        assert_ne!(
            SampleRng::new(1, 0).next_u64(),
            SampleRng::new(1, 1).next_u64()
        );
        assert_ne!(
            SampleRng::new(1, 0).next_u64(),
            SampleRng::new(2, 0).next_u64()
        );
        assert_eq!(
            SampleRng::new(5, 7).next_u64(),
            SampleRng::new(5, 7).next_u64()
        );
        let mut counts = [0usize; 3];
        let mut r = SampleRng::new(0, 0);
        for _ in 0..30_000 {
            counts[r.below(3) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (9_700..10_300).contains(&c)),
            "{counts:?}"
        );
        let mut r = SampleRng::new(3, 3);
        assert!((0..10_000).all(|_| r.other_than(1, 3) != 1));
    }

    #[test]
    fn params_parse_from_json() {
        #[derive(serde::Deserialize)]
        struct P {
            width: f64,
        }
        let cfg = Config {
            num_actions: 2,
            state_dim: 1,
            epsilon: 0.1,
            seed: 0,
            params: br#"{"width": 0.5}"#.to_vec(),
        };
        assert_eq!(cfg.params::<P>().unwrap().width, 0.5);
        assert!(cfg.params::<Vec<u8>>().is_err());
    }
}
