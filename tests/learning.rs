//! End to end: BC learns CartPole from clean demonstrations, and USN trains through the same
//! learner with sensible diagnostics.

use std::sync::Arc;
use usn::framework::demos::{Budget, Demonstrations};
use usn::framework::env::CartPole;
use usn::framework::eval::{evaluate, mean_std};
use usn::framework::expert::CartPoleHeuristic;
use usn::framework::learner::{Learner, TrainingSet};
use usn::framework::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn::framework::noise::{corrupt, NoiseInput, Symmetric};
use usn::framework::uncertainty::MaxProb;
use usn_bc::BcParams;

fn demos(steps: usize) -> Demonstrations {
    Demonstrations::collect(
        &mut CartPole::new(),
        &mut CartPoleHeuristic,
        "heuristic",
        Budget::Steps(steps),
        0,
    )
    .unwrap()
}

fn set<'a>(d: &'a Demonstrations, labels: &'a [u32]) -> TrainingSet<'a> {
    TrainingSet {
        states: &d.states,
        next_states: &d.next_states,
        dones: &d.dones,
        state_dim: 4,
        state_shape: &[4],
        num_actions: 2,
        labels,
        clean_labels: Some(&d.actions),
    }
}

#[test]
fn bc_with_ce_on_clean_demonstrations_reaches_475() {
    let d = demos(5000);
    let learner = BcParams {
        epochs: 10,
        ..BcParams::default()
    }
    .check()
    .unwrap();
    let mut trained = learner
        .train(
            &set(&d, &d.actions),
            &ActionLoss::Positive(PositiveKind::Ce),
            1,
        )
        .unwrap();
    let seeds: Vec<u64> = (100..110).collect();
    let returns = evaluate(&mut CartPole::new(), trained.policy.as_mut(), &seeds).unwrap();
    let (mean, _) = mean_std(&returns);
    assert!(mean >= 475.0, "mean return {mean} ({returns:?})");
    // Learning happened: the loss fell from its first epoch to its last.
    let first = trained.epochs.first().unwrap().loss;
    let last = trained.epochs.last().unwrap().loss;
    assert!(last < 0.6 * first, "loss {first} → {last}");
}

#[test]
fn usn_selects_noisy_samples_more_often_than_chance() {
    let d = demos(3000);
    let input = NoiseInput {
        states: &d.states,
        state_dim: 4,
        actions: &d.actions,
        num_actions: 2,
        epsilon: 0.3,
        seed: 4,
    };
    let (noisy, report) = corrupt(&Symmetric, &input).unwrap();
    let learner = BcParams {
        epochs: 6,
        ..BcParams::default()
    }
    .check()
    .unwrap();
    let loss = ActionLoss::Usn {
        config: UsnConfig::default(),
        estimator: Arc::new(MaxProb),
    };
    let trained = learner.train(&set(&d, &noisy), &loss, 2).unwrap();
    let last = trained.epochs.last().unwrap();
    let (u, frac, precision) = (
        last.u.unwrap(),
        last.selected_frac.unwrap(),
        last.precision.unwrap(),
    );
    assert!((1e-6..1.0).contains(&u));
    // B_N = ⌊B(1 − U)⌋ per batch, so the mean selected fraction is close to 1 − mean U.
    assert!(
        (frac - (1.0 - u)).abs() < 0.05,
        "selected {frac} vs 1 − U = {}",
        1.0 - u
    );
    // The largest losses are where the flipped labels are. Chance selection has precision
    // equal to the flip rate; a perfect ranking, min(1, flip rate / selected fraction).
    // Demand at least half of the way from chance to perfect.
    let (chance, best) = (report.flip_rate, (report.flip_rate / frac).min(1.0));
    assert!(
        precision > chance + 0.5 * (best - chance),
        "precision {precision}: chance {chance}, best {best}"
    );
    assert!(last.l_neg.unwrap() > 0.0);
}
