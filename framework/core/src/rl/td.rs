//! One-step TD targets.

/// How the bootstrap action `a*` at `s'` is chosen; the target network then values it,
/// `Q_target(s', a*)`. Slices of values are row-major `batch × actions`, like the target's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NextAction<'a> {
    /// `max_a' Q_target(s', a')`: the target network picks and values (DQN, Mnih et al. 2015).
    Max,
    /// `a* = argmax_a' v(s', a')` over these values, typically the online network's `Q(s', ·)`
    /// (Double DQN, van Hasselt, Guez & Silver 2016): one network picks, the target values.
    /// Ties go to the first action, as [`crate::nn::argmax`].
    ArgmaxOf(&'a [f32]),
    /// `a* = argmax_{a' allowed} v(s', a')`: the argmax of `values` restricted, row by row, to
    /// the actions whose `allowed` entry is true (discrete BCQ, Fujimoto, Conti, Ghavamzadeh &
    /// Pineau 2019: the actions whose behaviour probability relative to the most likely one
    /// reaches the threshold τ). Ties go to the first allowed action; see [`masked_argmax`].
    MaskedArgmaxOf {
        /// The values the choice maximises (e.g. the online `Q(s', ·)`).
        values: &'a [f32],
        /// Which actions may be chosen, row-major like `values`.
        allowed: &'a [bool],
    },
    /// The bootstrap actions themselves, one per row (chosen by any other rule).
    Given(&'a [u32]),
}

/// The one-step TD targets of a batch:
///
/// `y_k = r_k + γ·Q_target(s'_k, a*_k)` where `s'_k` is not terminal, `y_k = r_k` where it is,
///
/// with `next_q` the target network's `Q_target(s', ·)` (row-major `batch × n_actions`) and the
/// bootstrap action `a*` chosen by `next`. Only `terminated` stops bootstrapping: a transition
/// cut by a time limit is stored as not terminated and bootstraps. Terminal rows are never
/// looked at beyond their reward (their `next_q`, choice values and masks may be anything).
///
/// Computed in `f32` as `r + γ·q`, the [`NextAction::Max`] maximum as a left fold of
/// `f32::max` from −∞ (the DQN expert's numbers depend on exactly this).
///
/// # Panics
/// If the slices' lengths disagree with `rewards.len()` and `n_actions`, a given action is out
/// of range, or a non-terminal row of [`NextAction::MaskedArgmaxOf`] allows no action.
pub fn td_targets(
    rewards: &[f32],
    terminated: &[bool],
    next_q: &[f32],
    n_actions: usize,
    gamma: f32,
    next: NextAction<'_>,
) -> Vec<f32> {
    let b = rewards.len();
    assert!(n_actions > 0, "TD targets need at least one action");
    assert_eq!(terminated.len(), b, "one terminal flag per reward");
    assert_eq!(
        next_q.len(),
        b * n_actions,
        "next_q must be batch × actions"
    );
    match next {
        NextAction::Max => {}
        NextAction::ArgmaxOf(values) => {
            assert_eq!(
                values.len(),
                b * n_actions,
                "values must be batch × actions"
            )
        }
        NextAction::MaskedArgmaxOf { values, allowed } => {
            assert_eq!(
                values.len(),
                b * n_actions,
                "values must be batch × actions"
            );
            assert_eq!(
                allowed.len(),
                b * n_actions,
                "allowed must be batch × actions"
            );
        }
        NextAction::Given(actions) => assert_eq!(actions.len(), b, "one given action per row"),
    }
    rewards
        .iter()
        .zip(terminated)
        .zip(next_q.chunks(n_actions))
        .enumerate()
        .map(|(k, ((&r, &done), row))| {
            if done {
                return r;
            }
            let span = k * n_actions..(k + 1) * n_actions;
            let q = match next {
                NextAction::Max => row.iter().copied().fold(f32::NEG_INFINITY, f32::max),
                NextAction::ArgmaxOf(values) => row[crate::nn::argmax(&values[span])],
                NextAction::MaskedArgmaxOf { values, allowed } => {
                    let a = masked_argmax(&values[span.clone()], &allowed[span])
                        .unwrap_or_else(|| panic!("TD target: row {k} allows no bootstrap action"));
                    row[a]
                }
                NextAction::Given(actions) => {
                    let a = actions[k] as usize;
                    assert!(a < n_actions, "row {k}: action {a} of {n_actions}");
                    row[a]
                }
            };
            r + gamma * q
        })
        .collect()
}

/// Index of the largest of `row`'s values among those whose `allowed` entry is true (the
/// first one on ties); `None` when none is allowed. A NaN is never chosen over a number.
///
/// # Panics
/// If the lengths differ.
pub fn masked_argmax(row: &[f32], allowed: &[bool]) -> Option<usize> {
    assert_eq!(row.len(), allowed.len(), "one mask entry per value");
    let mut best: Option<usize> = None;
    for (i, (&v, &ok)) in row.iter().zip(allowed).enumerate() {
        if ok && best.is_none_or(|b| v > row[b] || row[b].is_nan()) {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    // A hand-made batch of three transitions over two actions. Row 1 is terminal; row 2 was
    // cut by a time limit (stored as not terminated).
    const R: [f32; 3] = [1.0, 2.0, 0.5];
    const DONE: [bool; 3] = [false, true, false];
    // Q_target(s', ·)
    const TARGET: [f32; 6] = [3.0, 5.0, 100.0, 200.0, -4.0, -2.0];
    // Q_online(s', ·): its preferences disagree with the target's on rows 0 and 2.
    const ONLINE: [f32; 6] = [9.0, 1.0, 0.0, 7.0, 6.0, 1.0];
    const GAMMA: f32 = 0.5;

    #[test]
    fn the_max_target_bootstraps_unless_terminated() {
        let y = td_targets(&R, &DONE, &TARGET, 2, GAMMA, NextAction::Max);
        // 1 + ½·max(3, 5); terminal: the reward alone (not 2 + ½·200); truncated: −2 + … .
        assert_eq!(y, [1.0 + 0.5 * 5.0, 2.0, 0.5 + 0.5 * -2.0]);
        // γ = 0: the reward alone everywhere.
        assert_eq!(td_targets(&R, &DONE, &TARGET, 2, 0.0, NextAction::Max), R);
    }

    #[test]
    fn double_dqn_picks_with_one_network_and_values_with_the_other() {
        let y = td_targets(&R, &DONE, &TARGET, 2, GAMMA, NextAction::ArgmaxOf(&ONLINE));
        // Row 0: the online net picks action 0 (9 > 1), the target values it at 3, not 9
        // and not its own max 5. Row 2: online picks 0, valued −4.
        assert_eq!(y, [1.0 + 0.5 * 3.0, 2.0, 0.5 + 0.5 * -4.0]);
        // Picking with the target itself is the max target.
        assert_eq!(
            td_targets(&R, &DONE, &TARGET, 2, GAMMA, NextAction::ArgmaxOf(&TARGET)),
            td_targets(&R, &DONE, &TARGET, 2, GAMMA, NextAction::Max)
        );
    }

    #[test]
    fn the_masked_argmax_chooses_among_allowed_actions_only() {
        let (r, done) = ([0.0, 0.0], [false, false]);
        let target = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
        let online = [5.0, 9.0, 7.0, 1.0, 2.0, 3.0];
        let allowed = [true, false, true, false, true, true];
        let y = td_targets(
            &r,
            &done,
            &target,
            3,
            1.0,
            NextAction::MaskedArgmaxOf {
                values: &online,
                allowed: &allowed,
            },
        );
        // Row 0: action 1 (online 9) is not allowed; among 0 and 2 online picks 2 → 30.
        // Row 1: among 1 and 2 online picks 2 → 60.
        assert_eq!(y, [30.0, 60.0]);
        let y = td_targets(&r, &done, &target, 3, 1.0, NextAction::Given(&[1, 0]));
        assert_eq!(y, [20.0, 40.0]);
        assert_eq!(
            masked_argmax(&[1.0, 3.0, 3.0], &[true, true, true]),
            Some(1)
        );
        assert_eq!(masked_argmax(&[f32::NAN, 3.0], &[true, true]), Some(1));
        assert_eq!(masked_argmax(&[1.0, 3.0], &[false, false]), None);
    }

    #[test]
    #[should_panic(expected = "row 0 allows no bootstrap action")]
    fn an_empty_mask_on_a_live_row_panics() {
        td_targets(
            &[0.0],
            &[false],
            &[1.0, 2.0],
            2,
            0.9,
            NextAction::MaskedArgmaxOf {
                values: &[1.0, 2.0],
                allowed: &[false, false],
            },
        );
    }

    #[test]
    fn an_empty_mask_on_a_terminal_row_is_not_looked_at() {
        let y = td_targets(
            &[4.0],
            &[true],
            &[1.0, 2.0],
            2,
            0.9,
            NextAction::MaskedArgmaxOf {
                values: &[1.0, 2.0],
                allowed: &[false, false],
            },
        );
        assert_eq!(y, [4.0]);
    }
}
