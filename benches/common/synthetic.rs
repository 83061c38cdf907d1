//! The synthetic BC data set of `bc_run` and `portable_cost`.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use usn_core::rng::rng_from;

/// `n` states of `d` standard-normal values and labels `argmax(s·W)` of a random teacher `W`,
/// each flipped to another action with probability `flip`; the same for every call.
pub fn synthetic(n: usize, d: usize, k: usize, flip: f64) -> (Vec<f32>, Vec<u32>) {
    let mut rng = rng_from(7);
    let w: Vec<f32> = (0..d * k)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let states: Vec<f32> = (0..n * d)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let labels = states
        .chunks(d)
        .map(|s| {
            let scores: Vec<f32> = (0..k)
                .map(|a| s.iter().zip(&w[a * d..]).map(|(x, v)| x * v).sum())
                .collect();
            let best = usn_core::nn::argmax(&scores) as u32;
            if rng.gen_bool(flip) {
                (best + rng.gen_range(1..k as u32)) % k as u32
            } else {
                best
            }
        })
        .collect();
    (states, labels)
}
