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
    /// USN: mean selection precision — the fraction of the selected samples whose label is
    /// flipped — over the steps where it is defined (clean labels known, ≥ 1 selected).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub precision: Option<f64>,
    /// USN: mean selection recall — the fraction of the batch's flipped labels that are
    /// selected — over the steps where it is defined (clean labels known, ≥ 1 flipped label
    /// in the batch). Absent in records written before it existed.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub recall: Option<f64>,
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
    recall_steps: usize,
    recall: f64,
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
            if let Some(r) = u.recall {
                self.recall_steps += 1;
                self.recall += r;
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
            recall: per(self.recall, self.recall_steps),
            extra: BTreeMap::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::usn::UsnDiagnostics;

    #[test]
    fn precision_and_recall_average_over_the_steps_that_define_them() {
        let step = |precision, recall| StepDiagnostics {
            loss: 1.0,
            mean_l_pos: 1.0,
            usn: Some(UsnDiagnostics {
                u: 0.1,
                selected: 4,
                batch: 8,
                mean_l_neg: 0.5,
                precision,
                recall,
            }),
        };
        let mut acc = EpochAccumulator::default();
        acc.add(&step(Some(0.5), Some(1.0)));
        acc.add(&step(Some(0.25), None));
        let m = acc.finish(1);
        assert_eq!((m.precision, m.recall), (Some(0.375), Some(1.0)));
        // Old records (no `recall`) load; new ones round-trip.
        let old: EpochMetrics =
            serde_json::from_str(r#"{"epoch":1,"loss":1.0,"l_pos":1.0,"precision":0.4}"#).unwrap();
        assert_eq!((old.precision, old.recall), (Some(0.4), None));
        let back: EpochMetrics = serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
        assert_eq!(back, m);
    }
}
