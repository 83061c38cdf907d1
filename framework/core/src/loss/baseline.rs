//! The noisy-label baselines (method §10) that are losses on the target model's logits: SCE
//! ([`Sce`]), bootstrapping ([`Bootstrap`]), label smoothing ([`LabelSmoothing`]) and forward
//! correction ([`Forward`]), one module each.
//!
//! Each is a batch mean of a per-sample loss `ℓ(z_i, ỹ_i)` of one row of logits. A loss module
//! computes, per row, the value and its exact gradient with respect to the logits in `f64`
//! (from the softmax of [`RowSoftmax`], with [`crate::nn::arith`]'s `exp` and `ln`, so
//! portable in portable arithmetic); the batch enters the graph as the surrogate `Σ G ⊙ z`
//! ([`crate::nn::surrogate_loss`]), as the DQN and MSE losses do. Every gradient is checked
//! against finite differences of the value in the tests.

use super::bootstrap::Bootstrap;
use super::forward::Forward;
use super::label_smoothing::LabelSmoothing;
use super::sce::Sce;
use crate::nn::arith::{exp, ln};
use crate::nn::{surrogate_loss, Logits, Loss};

/// One of the noisy-label baseline losses (method §10) with its parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum BaselineLoss {
    /// Symmetric cross-entropy (Wang et al. 2019).
    Sce(Sce),
    /// Soft or hard bootstrapping (Reed et al. 2015).
    Bootstrap(Bootstrap),
    /// Cross-entropy against smoothed labels.
    LabelSmoothing(LabelSmoothing),
    /// Forward loss correction (Patrini et al. 2017).
    Forward(Forward),
}

/// The softmax of one row of logits in `f64`: `p_k` and `ln p_k = (z_k − m) − ln Σ_j
/// exp(z_j − m)`, `m` the row's maximum, and the row's argmax (its first largest logit).
#[derive(Debug, Clone, Default)]
pub struct RowSoftmax {
    /// The probabilities `p_k`.
    pub p: Vec<f64>,
    /// The log-probabilities `ln p_k`.
    pub log_p: Vec<f64>,
    /// The first index of the largest logit.
    pub argmax: usize,
}

impl RowSoftmax {
    /// The softmax of `logits`.
    pub fn new(logits: &[f32]) -> Self {
        let mut s = Self::default();
        s.fill(logits);
        s
    }

    /// Overwrite with the softmax of `logits` (reusing the buffers).
    pub fn fill(&mut self, logits: &[f32]) {
        let k = logits.len();
        self.p.resize(k, 0.0);
        self.log_p.resize(k, 0.0);
        let mut argmax = 0;
        for (j, &z) in logits.iter().enumerate() {
            if z > logits[argmax] {
                argmax = j;
            }
        }
        self.argmax = argmax;
        let m = f64::from(logits[argmax]);
        let mut sum = 0.0;
        for (p, &z) in self.p.iter_mut().zip(logits) {
            *p = exp(f64::from(z) - m);
            sum += *p;
        }
        let log_sum = ln(sum);
        for ((p, lp), &z) in self.p.iter_mut().zip(self.log_p.iter_mut()).zip(logits) {
            *p /= sum;
            *lp = (f64::from(z) - m) - log_sum;
        }
    }
}

impl BaselineLoss {
    /// Forward correction with `transition = "anchors"`: its CE warm-up epochs.
    pub fn anchor_warmup(&self) -> Option<usize> {
        match self {
            Self::Forward(Forward {
                transition: super::forward::Transition::Anchors { warmup_epochs },
            }) => Some(*warmup_epochs),
            _ => None,
        }
    }

    /// The loss of one row: its value, with `∂ℓ/∂z_j` written into `grad` (one entry per
    /// logit). `label < K`.
    pub fn row(&self, s: &RowSoftmax, label: usize, grad: &mut [f64]) -> f64 {
        match self {
            Self::Sce(l) => l.row(s, label, grad),
            Self::Bootstrap(l) => l.row(s, label, grad),
            Self::LabelSmoothing(l) => l.row(s, label, grad),
            Self::Forward(l) => l.row(s, label, grad),
        }
    }

    /// The loss of one row of logits against `label`, no gradient (a reference for tests and
    /// diagnostics).
    pub fn value(&self, logits: &[f32], label: u32) -> f64 {
        let mut grad = vec![0.0; logits.len()];
        self.row(&RowSoftmax::new(logits), label as usize, &mut grad)
    }

    /// The batch mean `(1/B)·Σ_i ℓ(z_i, ỹ_i)` of `logits` (`B × K`) against `labels`, and its
    /// per-sample values.
    ///
    /// # Panics
    /// If `labels` does not have one label per row, a label is out of range, or (forward
    /// correction) the loss's transition matrix is not `K × K` or was never resolved
    /// ([`super::ActionLoss::with_noise_model`]).
    pub fn batch(&self, logits: Logits, labels: &[u32]) -> (Loss, Vec<f64>) {
        let (rows, cols) = logits.shape();
        assert_eq!(
            labels.len(),
            rows,
            "{} labels for a batch of {rows}",
            labels.len()
        );
        if let Self::Forward(f) = self {
            f.check_classes(cols);
        }
        let z = logits.values();
        let scale = 1.0 / rows.max(1) as f64;
        let mut s = RowSoftmax::default();
        let mut g = vec![0.0f64; cols];
        let mut grad = vec![0.0f32; rows * cols];
        let mut per_sample = Vec::with_capacity(rows);
        for (i, &label) in labels.iter().enumerate() {
            let label = label as usize;
            assert!(label < cols, "label {label} of {cols} outputs");
            s.fill(&z[i * cols..(i + 1) * cols]);
            per_sample.push(self.row(&s, label, &mut g));
            for (out, &d) in grad[i * cols..(i + 1) * cols].iter_mut().zip(&g) {
                *out = (d * scale) as f32;
            }
        }
        let value = per_sample.iter().sum::<f64>() * scale;
        (surrogate_loss(logits, grad, value), per_sample)
    }
}

// Index loops over the K entries of a row read as the formulas do.
#[cfg(test)]
#[allow(clippy::needless_range_loop)]
pub(crate) mod tests {
    use super::*;

    /// The logits `[0, ln 2, ln 5]` of the losses' known-answer tests: `p = (1/8, 2/8, 5/8)`.
    pub(crate) fn eighths() -> [f32; 3] {
        [0.0, 2f32.ln(), 5f32.ln()]
    }

    /// The gradient of `loss.row` at `logits` against central differences of its value
    /// (in `f64`, step 1e-4 on the `f32` logits promoted exactly), to `tol`.
    pub(crate) fn check_gradient(loss: &BaselineLoss, logits: &[f32], label: u32, tol: f64) {
        let k = logits.len();
        let mut grad = vec![0.0; k];
        loss.row(&RowSoftmax::new(logits), label as usize, &mut grad);
        // Values at z ± h e_j, computed from f64 logits through the f32 path would lose the
        // step; h = 2^-10 is exact in f32 for these magnitudes.
        let h = 1.0 / 1024.0;
        for j in 0..k {
            let at = |d: f32| {
                let mut z = logits.to_vec();
                z[j] += d;
                loss.value(&z, label)
            };
            let numeric = (at(h) - at(-h)) / (2.0 * f64::from(h));
            assert!(
                (numeric - grad[j]).abs() < tol,
                "{loss:?} label {label} ∂/∂z_{j}: finite differences {numeric}, analytic {}",
                grad[j]
            );
        }
    }

    /// Forward correction with `transition = "noise-model"` takes the noise model's own
    /// matrix at the trial's ε, or fails naming a model without one; other losses pass as
    /// they are; on clean labels forward correction is CE.
    #[test]
    fn the_noise_models_matrix_is_resolved_per_trial() {
        use crate::loss::{ActionLoss, Forward, Sce, Transition, TransitionMatrix};
        use crate::noise::{PairFlip, StateDependent, Symmetric};
        let forward = ActionLoss::Baseline(BaselineLoss::Forward(Forward {
            transition: Transition::NoiseModel,
        }));
        assert!(forward.needs_noise_model());
        let known = |l: ActionLoss| match l {
            ActionLoss::Baseline(BaselineLoss::Forward(Forward {
                transition: Transition::Known(t),
            })) => t,
            other => panic!("{other:?}"),
        };
        let t = known(forward.with_noise_model(&Symmetric, 0.3, 4).unwrap());
        assert_eq!(t, TransitionMatrix::symmetric(4, 0.3));
        let t = known(forward.with_noise_model(&PairFlip, 0.45, 3).unwrap());
        assert_eq!(t, TransitionMatrix::pair_flip(3, 0.45));
        assert!((t.get(2, 0) - 0.45).abs() < 1e-15 && t.get(2, 1) == 0.0);
        let e = forward
            .with_noise_model(&StateDependent::default(), 0.3, 4)
            .unwrap_err();
        assert!(
            format!("{e:#}").contains("`state-dependent` states none"),
            "{e:#}"
        );
        let sce = ActionLoss::Baseline(BaselineLoss::Sce(Sce::default()));
        assert!(!sce.needs_noise_model());
        assert!(matches!(
            sce.with_noise_model(&StateDependent::default(), 0.3, 4).unwrap(),
            ActionLoss::Baseline(BaselineLoss::Sce(s)) if s == Sce::default()
        ));
        assert!(matches!(
            *forward.on_clean_labels(),
            ActionLoss::Positive(crate::nn::PositiveKind::Ce)
        ));
        assert!(matches!(
            *sce.on_clean_labels(),
            ActionLoss::Baseline(BaselineLoss::Sce(_))
        ));
    }

    #[test]
    fn row_softmax_matches_the_definition() {
        let s = RowSoftmax::new(&[1.0, 2.0, 3.0, 3.0]);
        let e = [1f64.exp(), 2f64.exp(), 3f64.exp(), 3f64.exp()];
        let sum: f64 = e.iter().sum();
        for k in 0..4 {
            assert!((s.p[k] - e[k] / sum).abs() < 1e-15);
            assert!((s.log_p[k] - (e[k] / sum).ln()).abs() < 1e-14);
        }
        // Ties go to the first largest logit.
        assert_eq!(s.argmax, 2);
    }

    /// The batch loss is the mean of the rows, and its backward pass gives the rows'
    /// gradients divided by `B` on the logits (checked through a network's last layer:
    /// ∂L/∂b = Σ_i ∂L/∂z_i).
    #[test]
    fn the_batch_is_the_mean_of_its_rows_with_the_rows_gradients() {
        use crate::loss::{Bootstrap, Forward, LabelSmoothing, Sce, TransitionMatrix};
        use crate::nn::Network;
        let net = Network::new(&[3, 5, 4], 0.0, 7);
        let states: Vec<f32> = (0..18).map(|i| (i as f32 * 0.41).sin()).collect();
        let labels = [0u32, 3, 1, 2, 2, 1];
        let t = TransitionMatrix::pair_flip(4, 0.3);
        for loss in [
            BaselineLoss::Sce(Sce::default()),
            BaselineLoss::Bootstrap(Bootstrap::soft()),
            BaselineLoss::Bootstrap(Bootstrap::hard()),
            BaselineLoss::LabelSmoothing(LabelSmoothing::default()),
            BaselineLoss::Forward(Forward::known(t.clone())),
        ] {
            let logits = net.logits(&states, 6, false);
            let (value, per) = loss.batch(net.forward_taped(&states, 6, false), &labels);
            let mut want_grad_b = [0.0f64; 4];
            let mut want = 0.0;
            for i in 0..6 {
                let row = &logits[i * 4..(i + 1) * 4];
                let mut g = [0.0; 4];
                let v = loss.row(&RowSoftmax::new(row), labels[i] as usize, &mut g);
                assert!((v - per[i]).abs() < 1e-12);
                want += v / 6.0;
                for j in 0..4 {
                    want_grad_b[j] += g[j] / 6.0;
                }
            }
            assert!((value.value() - want).abs() < 1e-12, "{loss:?}");
            let grads = value.backward().network(&net);
            // Parameters in order: w0, b0, w1, b1; b1 is the output bias.
            let gb = &grads[3];
            for j in 0..4 {
                assert!(
                    (f64::from(gb[j]) - want_grad_b[j]).abs() < 1e-6,
                    "{loss:?} ∂L/∂b_{j}: {} vs {}",
                    gb[j],
                    want_grad_b[j]
                );
            }
        }
    }
}
