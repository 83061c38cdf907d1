//! USN (method §4, the paper's Algorithm 4) for one mini-batch of size `B`:
//! `U = estimator(p, ã)`; `B_N = ⌊B·(1 − U)⌋`; the selected set `I_N` is the `B_N` samples
//! with the largest positive loss; each gets a fresh complementary action `ā_i` uniform in
//! `A \ {ã_i}` and the soft target `y_i = (1 − α)·onehot(ā_i) + (α/|A|)·1`;
//! `L_neg,i = −Σ_k y_ik ln max(1 − p_ik, 1e-7)`;
//! `L_USN = (Σ_{i∈M} L_pos,i + λ_neg·Σ_{i∈I_N} L_neg,i) / B`.
//!
//! Beyond the paper, [`UsnConfig::selection`] picks how many samples are selected and whether
//! they leave the positive term (then `Σ_{i∈M}` becomes `Σ_{i∉I_N}`), and
//! [`UsnConfig::negative`] the complementary label ([`super::selection`]).

use super::selection::{NegativeLabel, Selection};
use super::LossBatch;
use crate::nn::{LossGraph, PositiveKind};
use crate::rng::{uniform_other, Rng};

/// USN's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsnConfig {
    /// The positive loss (CE by default; GCE may be plugged in).
    pub positive: PositiveKind,
    /// Weight of the negative term λ_neg (1.0 by default).
    pub lambda_neg: f32,
    /// Smooth rate α of the soft negative targets (0.01 by default).
    pub alpha: f32,
    /// Which samples are selected (`paper`, method §4, by default).
    pub selection: Selection,
    /// The complementary label of a selected sample (`uniform`, method §4.6, by default).
    pub negative: NegativeLabel,
}

impl Default for UsnConfig {
    fn default() -> Self {
        Self {
            positive: PositiveKind::Ce,
            lambda_neg: 1.0,
            alpha: 0.01,
            selection: Selection::Paper,
            negative: NegativeLabel::Uniform,
        }
    }
}

/// What USN did on one mini-batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsnDiagnostics {
    /// The uncertainty estimate `U`.
    pub u: f64,
    /// `B_N`, the number of selected samples.
    pub selected: usize,
    /// `B`.
    pub batch: usize,
    /// Mean `L_neg` over the selected samples (0 when none).
    pub mean_l_neg: f64,
    /// Fraction of the selected samples whose label is really noisy (clean labels known
    /// and at least one sample selected).
    pub precision: Option<f64>,
    /// Fraction of the batch's noisy labels that are selected (clean labels known and at
    /// least one noisy label in the batch).
    pub recall: Option<f64>,
}

/// `B_N = ⌊B·(1 − U)⌋`.
pub fn selected_count(batch: usize, u: f64) -> usize {
    ((batch as f64) * (1.0 - u)).floor() as usize
}

/// The indices of the `count` largest losses: the tail of the ascending (stable) argsort.
pub fn select_largest(losses: &[f32], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..losses.len()).collect();
    order.sort_by(|&a, &b| losses[a].total_cmp(&losses[b]));
    order.split_off(losses.len() - count.min(losses.len()))
}

/// The soft negative target `y = (1 − α)·onehot(ā) + α/|A|` written into `row`.
pub fn soft_target(row: &mut [f32], complementary: u32, alpha: f32) {
    let k = row.len() as f32;
    for (j, y) in row.iter_mut().enumerate() {
        *y = alpha / k
            + if j == complementary as usize {
                1.0 - alpha
            } else {
                0.0
            };
    }
}

/// `L_neg = −Σ_k y_k ln max(1 − p_k, 1e-7)` for one sample (reference, in `f64`).
pub fn negative_loss(probs: &[f32], complementary: u32, alpha: f32) -> f64 {
    let k = probs.len() as f64;
    let (alpha, bar) = (f64::from(alpha), complementary as usize);
    -probs
        .iter()
        .enumerate()
        .map(|(j, &p)| {
            let y = alpha / k + if j == bar { 1.0 - alpha } else { 0.0 };
            y * crate::nn::arith::ln((1.0 - f64::from(p)).max(1e-7))
        })
        .sum::<f64>()
}

/// Decide USN's negative term for a batch whose estimate is `u` and whose selection holds
/// `count` samples: the selected indices (the `count` largest positive losses), the row-major
/// soft targets (zero rows for samples not selected) and the step's diagnostics
/// (`mean_l_neg` is filled in by the caller from the loss, which computes `Σ L_neg` anyway).
pub(crate) fn negative_targets(
    config: &UsnConfig,
    u: f64,
    count: usize,
    graph: &LossGraph,
    batch: &LossBatch<'_>,
    rng: &mut Rng,
) -> (Vec<usize>, Vec<f32>, UsnDiagnostics) {
    let (b, k) = (graph.batch_size(), graph.num_actions());
    let selected = match (config.selection, batch.clean_labels) {
        // The exact oracle: the flipped samples themselves, in batch order.
        (Selection::OracleExact, Some(clean)) => (0..b)
            .filter(|&i| clean[i] != batch.samples.labels[i])
            .collect(),
        (Selection::OracleExact, None) => Vec::new(),
        _ => select_largest(graph.per_sample_positive(), count),
    };
    let mut targets = vec![0.0f32; b * k];
    for &i in &selected {
        let label = batch.samples.labels[i];
        let bar = match config.negative {
            NegativeLabel::Uniform => uniform_other(rng, label, k),
            NegativeLabel::Observed => label,
        };
        soft_target(&mut targets[i * k..(i + 1) * k], bar, config.alpha);
    }
    let (precision, recall) = match batch.clean_labels {
        None => (None, None),
        Some(clean) => {
            let noisy = |i: usize| clean[i] != batch.samples.labels[i];
            let hits = selected.iter().filter(|&&i| noisy(i)).count() as f64;
            let flipped = (0..b).filter(|&i| noisy(i)).count();
            (
                (!selected.is_empty()).then(|| hits / selected.len() as f64),
                (flipped > 0).then(|| hits / flipped as f64),
            )
        }
    };
    let diag = UsnDiagnostics {
        u,
        selected: selected.len(),
        batch: b,
        mean_l_neg: 0.0,
        precision,
        recall,
    };
    (selected, targets, diag)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Labelled;
    use crate::loss::{ActionLoss, LossBatch};
    use crate::nn::Network;
    use crate::obs::ObsSlice;
    use crate::uncertainty::{EstimatorBatch, MaxProb, UncertaintyEstimator};
    use std::sync::Arc;

    #[test]
    fn selection_and_count_for_a_given_u() {
        assert_eq!(selected_count(64, 0.25), 48);
        assert_eq!(selected_count(10, 0.35), 6); // ⌊6.5⌋
        assert_eq!(selected_count(10, 1e-6), 9); // ⌊9.99999⌋
        let losses = [0.3, 2.0, 0.1, 1.5, 0.7, 2.0];
        // Ascending stable order: 2, 0, 4, 3, 1, 5 → the 3 largest are 3, 1, 5.
        assert_eq!(select_largest(&losses, 3), vec![3, 1, 5]);
        assert_eq!(select_largest(&losses, 0), Vec::<usize>::new());
        assert_eq!(select_largest(&losses, 6).len(), 6);
    }

    #[test]
    fn negative_loss_known_answer() {
        // p = [0.7, 0.2, 0.1], ā = 1, α = 0.01 → y = [0.00333…, 0.99333…, 0.00333…]
        let (p, a) = ([0.7f32, 0.2, 0.1], 0.01f32);
        let y = [a / 3.0, 1.0 - a + a / 3.0, a / 3.0];
        let want = -(f64::from(y[0]) * 0.3f64.ln()
            + f64::from(y[1]) * 0.8f64.ln()
            + f64::from(y[2]) * 0.9f64.ln());
        assert!((negative_loss(&p, 1, a) - want).abs() < 1e-6);
        assert!((want - 0.226_03).abs() < 1e-4, "{want}");
        // p_k = 1 is floored at 1e-7 inside the log.
        assert!((negative_loss(&[1.0, 0.0], 0, 0.0) - 1e-7f64.ln().abs()).abs() < 1e-6);
    }

    /// The tensor loss equals the reference formula: (Σ L_pos + λ Σ_{I_N} L_neg) / B.
    #[test]
    fn tensor_loss_matches_the_reference_formula() {
        let mlp = Network::new(&[3, 8, 4], 0.0, 5);
        let states: Vec<f32> = (0..24).map(|i| (i as f32 * 0.37).sin()).collect();
        let labels = [0u32, 1, 2, 3, 1, 1, 0, 2];
        let clean = [0u32, 1, 2, 0, 1, 3, 0, 2];
        let logits = mlp.logits(&states, 8, false);
        let probs = crate::nn::softmax_rows(&logits, 4);
        let estimator: Arc<dyn UncertaintyEstimator> = Arc::new(MaxProb);
        let config = UsnConfig {
            positive: PositiveKind::Ce,
            lambda_neg: 2.0,
            alpha: 0.1,
            ..UsnConfig::default()
        };
        let loss = ActionLoss::Usn {
            config,
            estimator: estimator.clone(),
        };
        let batch = LossBatch {
            samples: Labelled {
                states: ObsSlice::f32(&states, states.len() / labels.len()),
                labels: &labels,
                num_classes: 4,
            },
            clean_labels: Some(&clean),
        };
        let mut rng = crate::rng::rng_from(1);
        let (value, diag) =
            loss.batch_loss(mlp.forward_taped(&states, 8, false), &batch, &mlp, &mut rng);
        let d = diag.usn.unwrap();
        let eb = EstimatorBatch {
            samples: Labelled {
                states: ObsSlice::f32(&states, states.len() / labels.len()),
                labels: &labels,
                num_classes: 4,
            },
            probs: &probs,
        };
        let u = estimator.estimate(&eb, &mlp);
        assert!((d.u - u).abs() < 1e-6);
        assert_eq!(d.selected, selected_count(8, u));
        // Replay the complementary draws with the same generator.
        let l_pos: Vec<f32> = (0..8)
            .map(|i| {
                super::super::positive::cross_entropy(&logits[i * 4..i * 4 + 4], labels[i]) as f32
            })
            .collect();
        let sel = select_largest(&l_pos, d.selected);
        let mut rng = crate::rng::rng_from(1);
        let neg: f64 = sel
            .iter()
            .map(|&i| {
                negative_loss(
                    &probs[i * 4..i * 4 + 4],
                    uniform_other(&mut rng, labels[i], 4),
                    0.1,
                )
            })
            .sum();
        let want = (l_pos.iter().map(|&x| f64::from(x)).sum::<f64>() + 2.0 * neg) / 8.0;
        assert!((diag.loss - want).abs() < 1e-5, "{} vs {want}", diag.loss);
        assert!((d.mean_l_neg - neg / sel.len() as f64).abs() < 1e-6);
        let noisy_selected = sel.iter().filter(|&&i| clean[i] != labels[i]).count() as f64;
        assert_eq!(d.precision, Some(noisy_selected / sel.len() as f64));
        let noisy = (0..8).filter(|&i| clean[i] != labels[i]).count() as f64;
        assert_eq!(d.recall, Some(noisy_selected / noisy));
        drop(value);
    }

    /// The exact oracle selects the batch's flipped samples themselves — samples 3 and 5 here,
    /// whatever the losses — so its precision and recall are 1; without clean labels nothing.
    #[test]
    fn the_exact_oracle_selects_the_flips() {
        let mlp = Network::new(&[3, 8, 4], 0.0, 5);
        let states: Vec<f32> = (0..24).map(|i| (i as f32 * 0.37).sin()).collect();
        let labels = [0u32, 1, 2, 3, 1, 1, 0, 2];
        let clean = [0u32, 1, 2, 0, 1, 3, 0, 2];
        let loss = ActionLoss::Usn {
            config: UsnConfig {
                selection: Selection::OracleExact,
                ..UsnConfig::default()
            },
            estimator: Arc::new(MaxProb),
        };
        let batch = |clean_labels| LossBatch {
            samples: Labelled {
                states: ObsSlice::f32(&states, 3),
                labels: &labels,
                num_classes: 4,
            },
            clean_labels,
        };
        let mut rng = crate::rng::rng_from(1);
        let (_, diag) = loss.batch_loss(
            mlp.forward_taped(&states, 8, false),
            &batch(Some(&clean)),
            &mlp,
            &mut rng,
        );
        let d = diag.usn.unwrap();
        assert_eq!(
            (d.selected, d.precision, d.recall),
            (2, Some(1.0), Some(1.0))
        );
        let (_, diag) = loss.batch_loss(
            mlp.forward_taped(&states, 8, false),
            &batch(None),
            &mlp,
            &mut rng,
        );
        assert_eq!(diag.usn.unwrap().selected, 0);
        assert!(
            Selection::OracleExact.excludes_positive() && !Selection::OracleExact.needs_session()
        );
    }

    /// GCE's gradient stays finite when the label's probability underflows to 0.
    #[test]
    fn gce_gradient_is_finite_for_a_vanishing_label_probability() {
        let mut mlp = Network::new(&[2, 3], 0.0, 9);
        let values: Vec<Vec<f32>> = mlp
            .named_parameters()
            .iter()
            .map(|(_, _, v)| {
                v.iter()
                    .enumerate()
                    .map(|(i, _)| 400.0 * i as f32)
                    .collect()
            })
            .collect();
        mlp.set_parameters(values);
        // Logit gaps of hundreds: the probability of action 0 is below f32's range.
        let loss = LossGraph::new(
            mlp.forward_taped(&[1.0, 1.0], 1, false),
            &[0],
            PositiveKind::Gce { q: 0.7 },
        )
        .finish(None);
        assert!((loss.value() - 1.0 / 0.7).abs() < 1e-5, "{}", loss.value());
        let grads = loss.backward();
        let g = grads.network(&mlp)[0].clone();
        assert!(g.iter().all(|x| x.is_finite()), "{g:?}");
    }

    /// Back-propagation through both terms agrees with finite differences.
    #[test]
    fn gradient_matches_finite_differences() {
        let mlp = Network::new(&[2, 3, 3], 0.0, 9);
        let states = [0.5f32, -1.0, 1.5, 0.25];
        let labels = [2u32, 0];
        let targets: Vec<f32> = vec![0.05, 0.9, 0.05, 0.0, 0.0, 0.0];
        let loss_at = |m: &Network| {
            LossGraph::new(
                m.forward_taped(&states, 2, false),
                &labels,
                PositiveKind::Gce { q: 0.7 },
            )
            .finish(Some((&targets, 1.5)))
        };
        let grads = loss_at(&mlp).backward();
        let analytic = grads.network(&mlp)[0].clone();
        let base = mlp.named_parameters();
        let h = 1e-2f32;
        for idx in 0..6 {
            let value_with = |delta: f32| {
                let mut m = mlp.clone();
                let mut values: Vec<Vec<f32>> = base.iter().map(|(_, _, v)| v.clone()).collect();
                values[0][idx] += delta;
                m.set_parameters(values);
                loss_at(&m).value()
            };
            let numeric = (value_with(h) - value_with(-h)) / (2.0 * f64::from(h));
            assert!(
                (numeric - f64::from(analytic[idx])).abs() < 2e-3,
                "w[{idx}]: {numeric} vs {}",
                analytic[idx]
            );
        }
    }
}
