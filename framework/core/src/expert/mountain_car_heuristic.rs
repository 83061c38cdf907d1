//! The MountainCar heuristic expert: accelerate in the direction of motion, pumping energy into
//! the swing, but start pushing the other way a little before the car stops on either slope:
//! `action = 2 if ẋ ≥ 0.03·(x + 0.4) else 0` (the velocity threshold tilts with the position;
//! slope and offset were picked from a sweep for the best worst case). The plain "push with the
//! velocity" rule (`ẋ ≥ 0`) returns −120.06 ± 3.71 on the same seeds.
//!
//! Measured on the native MountainCar-v0 over seeds 0..49 (`cargo test --release -p
//! usn-framework mountain_car_heuristic -- --nocapture`): mean return −112.32 ± 1.02 (sample
//! std), worst −114; every episode reaches the goal. Over seeds 0..999: −112.30 ± 1.07, worst
//! −114. gymnasium's `reward_threshold` (−110) is not met: sharper thresholds average about −106
//! but fail badly (≈ −175) from some starts.

use crate::policy::Policy;

/// `action = 2 if ẋ ≥ 0.03·(x + 0.4) else 0` on MountainCar's `[x, ẋ]` observation (in `f32`).
#[derive(Debug, Clone, Copy, Default)]
pub struct MountainCarHeuristic;

impl Policy for MountainCarHeuristic {
    fn act(&mut self, obs: &[f32]) -> u32 {
        if obs[1] >= 0.03 * (obs[0] + 0.4) {
            2
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::MountainCar;
    use crate::eval::{evaluate, mean_std};

    #[test]
    fn reaches_the_goal_on_every_seed() {
        let returns = evaluate(
            &mut MountainCar::new(),
            &mut MountainCarHeuristic,
            &(0..50).collect::<Vec<_>>(),
        )
        .unwrap();
        let (mean, std) = mean_std(&returns);
        let worst = returns.iter().copied().fold(f64::INFINITY, f64::min);
        println!("MountainCar heuristic over seeds 0..49: {mean:.2} ± {std:.2}, worst {worst}");
        // −200 would be a truncation; the goal is reached well before.
        assert!(worst > -125.0, "{returns:?}");
        assert!(mean > -116.0, "{mean}");
    }
}
