//! The target network and its copy schedule.

/// A target network: a frozen copy of the online network, refreshed by a hard copy every
/// `every` steps (Mnih et al. 2015's `C`; the DQN expert's `target_update`, counted in
/// environment steps as Stable-Baselines3 does). Generic over what is copied, so anything
/// `Clone` serves (a [`crate::nn::Network`], or plain numbers in tests).
#[derive(Debug, Clone, PartialEq)]
pub struct TargetNetwork<N> {
    net: N,
    every: usize,
}

impl<N: Clone> TargetNetwork<N> {
    /// A target starting as a copy of `online`, refreshed every `every` steps.
    ///
    /// # Panics
    /// If `every` is 0.
    pub fn new(online: &N, every: usize) -> Self {
        assert!(every > 0, "a target network is copied every ≥ 1 steps");
        Self {
            net: online.clone(),
            every,
        }
    }

    /// The target network.
    pub fn get(&self) -> &N {
        &self.net
    }

    /// Steps between two copies.
    pub fn every(&self) -> usize {
        self.every
    }

    /// Whether a copy is due once `steps_done` steps (counted from 1) are done: at every
    /// positive multiple of [`TargetNetwork::every`].
    pub fn is_due(&self, steps_done: usize) -> bool {
        steps_done > 0 && steps_done.is_multiple_of(self.every)
    }

    /// Call after each step with the number of steps done so far: copies `online` when a
    /// copy is due ([`TargetNetwork::is_due`]); returns whether it did.
    pub fn after_step(&mut self, steps_done: usize, online: &N) -> bool {
        let due = self.is_due(steps_done);
        if due {
            self.net = online.clone();
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_every_n_steps_and_holds_in_between() {
        // The "online network" is the step count itself.
        let mut target = TargetNetwork::new(&0usize, 3);
        let mut seen = Vec::new();
        for t in 1..=8 {
            let copied = target.after_step(t, &t);
            seen.push((copied, *target.get()));
        }
        assert_eq!(
            seen,
            [
                (false, 0),
                (false, 0),
                (true, 3),
                (false, 3),
                (false, 3),
                (true, 6),
                (false, 6),
                (false, 6),
            ]
        );
        assert!(!target.is_due(0));
        assert_eq!(target.every(), 3);
        // every = 1: a copy after each step.
        let mut each = TargetNetwork::new(&vec![0.0f32], 1);
        assert!(each.after_step(1, &vec![1.0]));
        assert_eq!(each.get(), &[1.0]);
    }
}
