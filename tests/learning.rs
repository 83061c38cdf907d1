//! End to end: BC learns CartPole from clean demonstrations, and USN trains through the same
//! learner with sensible diagnostics.

mod common;

use std::sync::Arc;
use usn_bc::BcParams;
use usn_core::batch::Labelled;
use usn_core::demos::Demonstrations;
use usn_core::env::CartPole;
use usn_core::eval::{evaluate, mean_std};
use usn_core::learner::{Learner, TrainContext, TrainingSet};
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::noise::{corrupt, NoiseInput, Symmetric};
use usn_core::obs::ObsSlice;
use usn_core::uncertainty::MaxProb;

fn demos(steps: usize) -> Demonstrations {
    common::heuristic_demos(&mut CartPole::new(), steps)
}

fn set<'a>(d: &'a Demonstrations, labels: &'a [u32]) -> TrainingSet<'a> {
    d.training_set(labels, Some(&d.actions))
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
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let trained = learner
        .train(&TrainContext::new(&set(&d, &d.actions), &ce, 1))
        .unwrap();
    let seeds: Vec<u64> = (100..110).collect();
    let mut policy = trained.policy.unwrap();
    let returns = evaluate(&mut CartPole::new(), policy.as_mut(), &seeds).unwrap();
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
        samples: Labelled {
            states: d.states.view(),
            labels: &d.actions,
            num_classes: 2,
        },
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
    let trained = learner
        .train(&TrainContext::new(&set(&d, &noisy), &loss, 2))
        .unwrap();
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

/// BC on image observations (`[c, h, w]`) picks the Nature-DQN torso by itself and learns a
/// visual rule from noisy labels with USN: which of 3 channels of a 36 × 36 image (the
/// torso's smallest input) holds a bright square. The greedy policy is scored on fresh images.
#[test]
fn bc_learns_from_images_through_the_cnn_torso() {
    use rand::Rng;
    let (c, side, n) = (3usize, 36usize, 600usize);
    let len = c * side * side;
    let mut rng = usn_core::rng::rng_from(8);
    let mut images = |count: usize| {
        let mut x = vec![0.0f32; count * len];
        let mut y = Vec::with_capacity(count);
        for i in 0..count {
            let (ch, r, col) = (
                rng.gen_range(0..c),
                rng.gen_range(0..30),
                rng.gen_range(0..30),
            );
            for dr in 0..6 {
                for dc in 0..6 {
                    x[i * len + ch * side * side + (r + dr) * side + col + dc] = 1.0;
                }
            }
            y.push(ch as u32);
        }
        (x, y)
    };
    let (states, clean) = images(n);
    let noisy = corrupt(
        &Symmetric,
        &NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, len),
                labels: &clean,
                num_classes: c,
            },
            epsilon: 0.2,
            seed: 1,
        },
    )
    .unwrap()
    .0;
    let shape = [c, side, side];
    let set = TrainingSet::labelled(&states, &shape, c, &noisy, Some(&clean));
    let learner = BcParams {
        epochs: 4,
        batch_size: 32,
        hidden: Some(vec![32]),
        ..BcParams::default()
    }
    .check()
    .unwrap();
    assert!(!learner.architecture(&[c, side, side], c).conv.is_empty());
    let loss = ActionLoss::Usn {
        config: UsnConfig::default(),
        estimator: Arc::new(usn_core::uncertainty::Ece::default()),
    };
    let trained = learner.train(&TrainContext::new(&set, &loss, 2)).unwrap();
    let mut policy = trained.policy.unwrap();
    let (test, truth) = images(200);
    let correct = (0..200)
        .filter(|&i| policy.act(&test[i * len..(i + 1) * len]) == truth[i])
        .count();
    assert!(correct >= 190, "{correct}/200 correct");
    let last = trained.epochs.last().unwrap();
    assert!(last.u.is_some() && last.precision.is_some(), "{last:?}");
}

/// The one-state data of the two tests below: 4 000 copies of one state whose expert action
/// is 0 among 4, corrupted by symmetric noise at ε = 0.4 (seed 3), and the small BC learner
/// (one hidden layer of 8, 20 epochs) they train.
struct OneState {
    states: Vec<f32>,
    clean: Vec<u32>,
    noisy: Vec<u32>,
    flip_rate: f64,
}

impl OneState {
    fn new() -> Self {
        let n = 4000;
        let states: Vec<f32> = [1.0f32, -0.5].repeat(n);
        let clean = vec![0u32; n];
        let (noisy, report) = corrupt(
            &Symmetric,
            &NoiseInput {
                samples: Labelled {
                    states: ObsSlice::f32(&states, 2),
                    labels: &clean,
                    num_classes: 4,
                },
                epsilon: 0.4,
                seed: 3,
            },
        )
        .unwrap();
        Self {
            states,
            clean,
            noisy,
            flip_rate: report.flip_rate,
        }
    }

    fn set(&self) -> TrainingSet<'_> {
        TrainingSet::labelled(&self.states, &[2], 4, &self.noisy, Some(&self.clean))
    }

    fn learner() -> usn_bc::BcLearner {
        BcParams {
            epochs: 20,
            hidden: Some(vec![8]),
            ..BcParams::default()
        }
        .check()
        .unwrap()
    }
}

/// Why BC-USN does not beat BC under symmetric noise (README, "The paper's Table 5"): on a
/// single state with |A| = 4 and ε = 0.4, CE converges to the label frequencies
/// (π(true) ≈ 0.6), and USN's soft negative learning on the ≈ 90 % largest-loss samples
/// leaves that optimum where it is (a calculation of the expected objective gives 0.590), so
/// neither the argmax nor the sampling distribution changes. Trained with the real learner.
#[test]
fn usn_keeps_the_ce_optimum_on_one_state_under_symmetric_noise() {
    let one = OneState::new();
    let set = one.set();
    let learner = OneState::learner();
    let p_true = |loss: ActionLoss| {
        let trained = learner.train(&TrainContext::new(&set, &loss, 5)).unwrap();
        let model = trained.target.unwrap();
        model.probs(&[1.0, -0.5], 1)[0]
    };
    let ce = p_true(ActionLoss::Positive(PositiveKind::Ce));
    let usn = p_true(ActionLoss::Usn {
        config: UsnConfig::default(),
        estimator: Arc::new(usn_core::uncertainty::Ece::default()),
    });
    let kept = 1.0 - one.flip_rate;
    eprintln!("π(true): CE {ce}, USN {usn}, clean-label share {kept}");
    assert!(
        (f64::from(ce) - kept).abs() < 0.02,
        "CE: π(true) = {ce}, labels {kept}"
    );
    assert!((usn - ce).abs() < 0.03, "USN π(true) = {usn}, CE {ce}");
}

/// The README's one-state check for the selection rules (`usn_core::loss::selection`): one
/// state, expert action 0, symmetric noise at ε = 0.4 over 4 actions. CE's optimum is π(true)
/// = 0.6; the oracle rule takes the flipped share of each batch out of the positive term,
/// and pushes down a uniform ā ≠ ã (optimum ≈ (1−ε)/(1−ε+λc) = 0.82) or the observed label
/// itself (optimum → 1). Also checks the selection diagnostics there: nearly every flipped
/// label is selected, and nearly every selected label is flipped.
#[test]
fn selection_rules_on_one_state() {
    use usn_core::loss::{NegativeLabel, Selection};
    let one = OneState::new();
    let set = one.set();
    let learner = OneState::learner();
    let run = |selection, negative| {
        let loss = ActionLoss::Usn {
            config: UsnConfig {
                selection,
                negative,
                ..UsnConfig::default()
            },
            estimator: Arc::new(usn_core::uncertainty::Ece::default()),
        };
        let trained = learner.train(&TrainContext::new(&set, &loss, 5)).unwrap();
        let last = trained.epochs.last().unwrap().clone();
        (trained.target.unwrap().probs(&[1.0, -0.5], 1)[0], last)
    };
    let (uniform, du) = run(Selection::Oracle, NegativeLabel::Uniform);
    let (observed, dobs) = run(Selection::Oracle, NegativeLabel::Observed);
    eprintln!(
        "π(true): oracle + uniform {uniform}, oracle + observed {observed}; last epoch: \
         precision {:?} / {:?}, recall {:?} / {:?}",
        du.precision, dobs.precision, du.recall, dobs.recall
    );
    assert!(
        (0.75..0.9).contains(&uniform),
        "oracle + uniform: {uniform}"
    );
    assert!(observed > 0.9, "oracle + observed: {observed}");
    for d in [&du, &dobs] {
        assert!(
            d.precision.unwrap() > 0.85 && d.recall.unwrap() > 0.85,
            "{d:?}"
        );
    }
}
