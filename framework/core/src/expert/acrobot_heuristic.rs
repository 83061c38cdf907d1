//! The Acrobot heuristic expert: a bang-bang torque with the sign of a combination of the
//! joint velocities, `action = 2 (torque +1) if 0.5·θ̇2 − θ̇1 > 0 else 0 (torque −1)`. Pushing
//! the middle joint along θ̇2 pumps energy into the swing (τ·θ̇2 is the power the torque
//! injects); the −θ̇1 term, found by a sweep over the directions of `a·θ̇1 + b·θ̇2`, times the
//! pumping better with the first link's swing. On the same 50 seeds the sign of
//! −θ̇1 alone returns −85.5 ± 21.5 and the sign of θ̇2 alone −105.0 ± 72.1 (one episode
//! truncated); the sign of +θ̇1 never reaches the goal (−500).
//!
//! Measured on the native Acrobot-v1 over seeds 0..49 (`cargo test --release -p
//! usn-framework acrobot_heuristic -- --nocapture`): mean return −81.78 ± 8.88 (sample std),
//! worst −108; every episode reaches the goal (gymnasium's "solved" threshold is −100). Over
//! seeds 0..999: −81.71 ± 14.17, worst −235, none truncated.

use crate::policy::Policy;

/// `action = 2 if 0.5·θ̇2 − θ̇1 > 0 else 0` on Acrobot's
/// `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` observation (in `f32`).
#[derive(Debug, Clone, Copy, Default)]
pub struct AcrobotHeuristic;

impl Policy for AcrobotHeuristic {
    fn act(&mut self, obs: &[f32]) -> u32 {
        if 0.5 * obs[5] - obs[4] > 0.0 {
            2
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Acrobot;
    use crate::eval::{evaluate, mean_std};

    #[test]
    fn swings_up_on_every_seed() {
        let returns = evaluate(
            &mut Acrobot::new(),
            &mut AcrobotHeuristic,
            &(0..50).collect::<Vec<_>>(),
        )
        .unwrap();
        let (mean, std) = mean_std(&returns);
        let worst = returns.iter().copied().fold(f64::INFINITY, f64::min);
        println!("Acrobot heuristic over seeds 0..49: {mean:.2} ± {std:.2}, worst {worst}");
        // −500 would be a truncation; every episode reaches the goal well before.
        assert!(worst > -150.0, "{returns:?}");
        assert!(mean > -90.0, "{mean}");
    }
}
