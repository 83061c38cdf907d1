//! The native reference of `examples/noise-plugins/symmetric` (and of `symmetric.wat`): symmetric
//! noise fed by the same counter-based stream (`usn_noise_sdk::SampleRng` keyed by
//! `(seed, sample index)`), so the plugin run in the sandbox must give exactly its output.
//! Tests compare the two; users can too, to trust that the sandbox changes nothing.

use usn_core::noise::{NoiseInput, NoiseModel};
use usn_noise_sdk::SampleRng;

/// Symmetric noise on the SDK's counter-based generator (native).
#[derive(Debug, Clone, Copy, Default)]
pub struct CounterSymmetric;

impl NoiseModel for CounterSymmetric {
    fn name(&self) -> &str {
        "counter-symmetric"
    }

    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        // The plugin receives ε as f32 (ABI v1), so the reference rounds it the same way.
        let epsilon = f64::from(input.epsilon as f32);
        Ok(input
            .samples
            .labels
            .iter()
            .enumerate()
            .map(|(g, &a)| {
                let mut rng = SampleRng::new(input.seed, g as u64);
                if rng.next_f64() < epsilon {
                    rng.other_than(a, input.samples.num_classes as u32)
                } else {
                    a
                }
            })
            .collect())
    }
}
