//! [`Labelled`]: states with one discrete label each — the one view of samples that noise
//! models corrupt ([`crate::noise::NoiseInput`]), uncertainty estimators score
//! ([`crate::uncertainty::EstimatorBatch`]), losses train on ([`crate::loss::LossBatch`]) and
//! learners receive ([`crate::learner::TrainingSet`]). The labels may be actions or commands;
//! none of those cares which.

/// States with one discrete label each, row-major.
#[derive(Debug, Clone, Copy)]
pub struct Labelled<'a> {
    /// States, row-major `n × state_dim`.
    pub states: &'a [f32],
    /// Length of one state (|S|).
    pub state_dim: usize,
    /// One label per state, each in `0..num_classes`.
    pub labels: &'a [u32],
    /// Number of label classes (|A| for actions).
    pub num_classes: usize,
}

impl<'a> Labelled<'a> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// The state of sample `i`.
    pub fn state(&self, i: usize) -> &'a [f32] {
        &self.states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// The same states with other labels (e.g. the noisy ones).
    pub fn with_labels(self, labels: &'a [u32]) -> Self {
        Self { labels, ..self }
    }
}
