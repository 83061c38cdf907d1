//! Per-epoch training metrics: USN's diagnostics averaged over an epoch's steps, plus any
//! metrics of the learner's own.

use crate::loss::StepDiagnostics;
use std::collections::BTreeMap;

/// Metrics of one training epoch (means over its steps).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Mean loss.
    pub loss: f64,
    /// Mean positive loss `L_pos`.
    pub l_pos: f64,
    /// USN: mean `U`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub u: Option<f64>,
    /// USN: mean `B_N / B`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub selected_frac: Option<f64>,
    /// USN: mean `L_neg` over the selected samples.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub l_neg: Option<f64>,
    /// USN: mean selection precision (steps where it is defined).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub precision: Option<f64>,
    /// The learner's own per-epoch metrics (e.g. a discriminator's accuracy), by name;
    /// flattened into the epoch's record next to the fields above.
    #[serde(flatten, default)]
    pub extra: BTreeMap<String, f64>,
}

/// Averages [`StepDiagnostics`] over an epoch.
#[derive(Debug, Default)]
pub struct EpochAccumulator {
    steps: usize,
    loss: f64,
    l_pos: f64,
    usn_steps: usize,
    u: f64,
    selected_frac: f64,
    l_neg: f64,
    precision_steps: usize,
    precision: f64,
}

impl EpochAccumulator {
    /// Add one step.
    pub fn add(&mut self, d: &StepDiagnostics) {
        self.steps += 1;
        self.loss += d.loss;
        self.l_pos += d.mean_l_pos;
        if let Some(u) = &d.usn {
            self.usn_steps += 1;
            self.u += u.u;
            self.selected_frac += u.selected as f64 / u.batch as f64;
            self.l_neg += u.mean_l_neg;
            if let Some(p) = u.precision {
                self.precision_steps += 1;
                self.precision += p;
            }
        }
    }

    /// The epoch's means.
    pub fn finish(&self, epoch: usize) -> EpochMetrics {
        let per = |x: f64, n: usize| (n > 0).then(|| x / n as f64);
        EpochMetrics {
            epoch,
            loss: self.loss / self.steps.max(1) as f64,
            l_pos: self.l_pos / self.steps.max(1) as f64,
            u: per(self.u, self.usn_steps),
            selected_frac: per(self.selected_frac, self.usn_steps),
            l_neg: per(self.l_neg, self.usn_steps),
            precision: per(self.precision, self.precision_steps),
            extra: BTreeMap::new(),
        }
    }
}
