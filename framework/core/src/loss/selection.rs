//! USN's selection rules (which samples get the negative term, `I_N`, and whether they leave
//! the positive term) and its choice of complementary label. The paper's rule (method §4) is the
//! default; the others come from the noisy-label literature and the README's analysis of why
//! the paper's rule cannot separate from CE ("Why BC-USN does not beat BC here").
//!
//! Every rule selects the **largest** positive losses (the tail of the stable ascending
//! argsort, method §4.5); they differ in how many and in what happens to them:
//!
//! | rule | `B_N` | positive term on |
//! |---|---|---|
//! | `paper` | `⌊B·(1 − U)⌋` | every sample (method §4) |
//! | `suspected` | `⌊B·U⌋` (the suspected-noisy samples) | the others, `M \ I_N` |
//! | `small-loss` | `B − ⌊B·(1 − R(e))⌋`, `R(e) = U·min(e/T_k, 1)` | the `⌊B(1 − R(e))⌋` smallest |
//! | `oracle` | `⌊B·ε̂⌋`, `ε̂` the realised flip rate of the training set | the others |
//! | `oracle-exact` | the batch's flipped samples themselves (from the clean labels) | the others |
//!
//! `small-loss` is the single-network form of co-teaching's small-loss trick (Han et al.
//! 2018): keep the `1 − R(e)` smallest losses for the positive term, with their forget-rate
//! schedule `R(T) = τ·min(T/T_k, 1)` (their remember rate `1 − min(Tτ/T_k, τ)`), `T` the
//! 1-based epoch `e`, `T_k` = `forget_epochs` (10 by default, theirs); their `τ` is the known
//! noise rate, ours the estimator's `U` (its scope applies). Their reference code ramps over
//! `np.linspace(0, τ, T_k)` from epoch 0, one epoch earlier. With `lambda_neg = 0` the
//! forgotten samples are simply dropped, as in co-teaching; otherwise they get the negative
//! term as well.
//!
//! `oracle` is for reference only: it needs the clean labels (every synthetic benchmark has
//! them; [`crate::learner::TrainingSet::clean_labels`]) and takes `ε̂` = the fraction of the
//! training set whose noisy label differs from the clean one, i.e. the recipe's ε as realised
//! by the noise model. Without clean labels it selects nothing.
//!
//! The complementary label `ā_i` of a selected sample is either `uniform` in `A \ {ã_i}`
//! (method §4.6; the default) or `observed`: `ā_i = ã_i`, pushing the observed label down —
//! never the true action by chance. `observed` is only for the rules that take the selected
//! samples out of the positive term: on a sample that the positive term also fits, `−ln p_ã −
//! λ ln(1 − p_ã)` is minimised at `p_ã = 1/(1 + λ)`, pulling a small `p_ã` *up*.
//!
//! **What each optimises at the population optimum** (one state, expert action `t`, symmetric
//! noise `ε` over `|A| = K` actions, labels `t` w.p. `1 − ε` and each other `j` w.p.
//! `c = ε/(K − 1)`, `α → 0`, `λ = λ_neg`). At the optimum `π(t) > π(j)`, so the largest losses
//! are the noisy labels and a rule selecting a fraction `s` takes all noisy labels when
//! `s ≥ ε`.
//! - `paper` (`s = 1 − U ≥ ε`): every noisy label and `s − ε` of the clean ones get the
//!   negative term, and all stay in the positive term, whose optimum is CE's `π(t) = 1 − ε`; a
//!   noisy label's uniform complement is the true action one time in `K − 1`, so the negative
//!   term pushes `π(t)` down about as hard as the wrong actions and the optimum stays at CE's
//!   or slightly below (README: 0.590 against 0.6 at ε = 0.4, `K` = 4).
//! - `suspected` / `oracle` (`s = ε`) with `ā` uniform: the positive term keeps only the clean
//!   labels, `−(1−ε) ln π_t`; each noisy sample pushes down a uniform `ā ≠ ã`, the true action
//!   with probability `1/(K−1)`, so summed over the noisy labels the true action gets
//!   `−λ c ln(1 − π_t)` and each wrong action `−λ c (K−2)/(K−1) ln(1 − π_j)`. The optimum is
//!   at `(1−ε)/π_t ≈ λc/(1−π_t)`, `π(t) ≈ (1−ε)/(1−ε+λc)`: 0.82 at ε = 0.4, `K` = 4, `λ` = 1 —
//!   sharper than CE's 0.6, but the true action is still pushed down by chance.
//! - The same with `ā = ã` (`observed`): `−(1−ε) ln π_t − λ c Σ_{j≠t} ln(1 − π_j)`, whose
//!   infimum is `π(t) → 1` (with `α > 0` the soft target's `α/K` on `t` leaves `1 − π(t) ≈ λεα/((1−ε)K)`):
//!   the noisy labels no longer flatten the policy. `tests/learning.rs`
//!   (`selection_rules_on_one_state`) trains BC on one state at ε = 0.4 and checks `π(t)`:
//!   CE ≈ 0.6, `oracle` + `uniform` ≈ 0.82, `oracle` + `observed` ≥ 0.9.
//! - `small-loss` with `λ = 0` once `R = ε`: `(1−ε)(−ln π_t)` alone, `π(t) → 1` likewise;
//!   before, it is CE on a shrinking share of the noisy labels.
//! - With `|A| = 2` (CartPole) `uniform` is forced to the other action, whose negative term
//!   `−ln(1 − p_other) = −ln p_ã` is CE on the noisy label again, while `observed` gives
//!   `−ln(1 − p_ã) = −ln p_other`: CE on the *flipped-back* label (label correction).

/// Which samples get the negative term, and whether they leave the positive term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Selection {
    /// `⌊B·(1 − U)⌋` largest losses; positive term on every sample (method §4).
    #[default]
    Paper,
    /// `⌊B·U⌋` largest losses, out of the positive term.
    Suspected,
    /// Co-teaching's small-loss rule: the largest `R(e) = U·min(e/T_k, 1)` of the batch out
    /// of the positive term.
    SmallLoss {
        /// `T_k`, the epochs over which the forget rate ramps up (≥ 1).
        forget_epochs: usize,
    },
    /// `⌊B·ε̂⌋` largest losses (`ε̂` the training set's realised flip rate), out of the
    /// positive term; reference only.
    Oracle,
    /// The batch's flipped samples themselves (noisy label ≠ clean label), out of the positive
    /// term: the exact oracle of method §9, reference only. Without clean labels it selects
    /// nothing.
    OracleExact,
}

/// `T_k` when `forget_epochs` is not given (Han et al. 2018).
pub const DEFAULT_FORGET_EPOCHS: usize = 10;

/// The largest `forget_epochs` a recipe may ask for.
pub const MAX_FORGET_EPOCHS: usize = 100_000;

impl Selection {
    /// Every rule's name, as recipes write it.
    pub const NAMES: [&'static str; 5] =
        ["paper", "suspected", "small-loss", "oracle", "oracle-exact"];

    /// The name recipes use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Suspected => "suspected",
            Self::SmallLoss { .. } => "small-loss",
            Self::Oracle => "oracle",
            Self::OracleExact => "oracle-exact",
        }
    }

    /// Whether the selected samples leave the positive term.
    pub fn excludes_positive(self) -> bool {
        self != Self::Paper
    }

    /// Whether the rule needs a [`super::LossSession`] (an epoch count or the training set).
    pub fn needs_session(self) -> bool {
        matches!(self, Self::SmallLoss { .. } | Self::Oracle)
    }

    /// `B_N` for a batch of `b` with estimate `u`, the 1-based `epoch` (`None`: the schedule
    /// has finished) and the oracle's flip rate `oracle` (`None`: unknown, nothing selected).
    pub fn count(self, b: usize, u: f64, epoch: Option<usize>, oracle: Option<f64>) -> usize {
        let floor = |x: f64| (x.floor().max(0.0) as usize).min(b);
        let bf = b as f64;
        match self {
            Self::Paper => floor(bf * (1.0 - u)),
            Self::Suspected => floor(bf * u),
            Self::SmallLoss { forget_epochs } => {
                let ramp = epoch.map_or(1.0, |e| (e as f64 / forget_epochs as f64).min(1.0));
                b - floor(bf * (1.0 - u * ramp))
            }
            Self::Oracle => oracle.map_or(0, |eps| floor(bf * eps)),
            // Not a count of largest losses: the batch's flips (`usn::negative_targets`).
            Self::OracleExact => 0,
        }
    }
}

/// The complementary label of a selected sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NegativeLabel {
    /// Uniform in `A \ {ã}`, fresh at every step (method §4.6).
    #[default]
    Uniform,
    /// The observed label itself, `ā = ã`.
    Observed,
}

impl NegativeLabel {
    /// The name recipes use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::Observed => "observed",
        }
    }

    /// The choice called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        [Self::Uniform, Self::Observed]
            .into_iter()
            .find(|n| n.name() == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_follow_each_rule() {
        assert_eq!(Selection::Paper.count(64, 0.25, None, None), 48);
        assert_eq!(Selection::Paper.count(10, 0.35, None, None), 6);
        assert_eq!(Selection::Suspected.count(64, 0.25, None, None), 16);
        assert_eq!(Selection::Suspected.count(10, 0.35, None, None), 3);
        let small = Selection::SmallLoss { forget_epochs: 4 };
        // R(e) = 0.4·min(e/4, 1): e = 1 → 0.1 → keep ⌊10·0.9⌋ = 9, forget 1; e = 2 → 0.2 →
        // keep 8 (⌊8.000…⌋ — 10·(1 − 0.2) is 8 in f64), forget 2; e ≥ 4 → forget 4.
        assert_eq!(small.count(10, 0.4, Some(1), None), 1);
        assert_eq!(small.count(10, 0.4, Some(2), None), 2);
        assert_eq!(small.count(10, 0.4, Some(4), None), 4);
        assert_eq!(small.count(10, 0.4, Some(40), None), 4);
        assert_eq!(small.count(10, 0.4, None, None), 4);
        assert_eq!(Selection::Oracle.count(64, 0.9, None, Some(0.2)), 12);
        assert_eq!(Selection::Oracle.count(64, 0.9, None, None), 0);
        assert!(!Selection::Paper.excludes_positive() && Selection::Oracle.excludes_positive());
        assert_eq!(
            NegativeLabel::parse("observed"),
            Some(NegativeLabel::Observed)
        );
        assert_eq!(NegativeLabel::parse("flip"), None);
    }
}
