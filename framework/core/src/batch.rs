//! [`Labelled`]: states with one discrete label each — the one view of samples that noise
//! models corrupt ([`crate::noise::NoiseInput`]), uncertainty estimators score
//! ([`crate::uncertainty::EstimatorBatch`]), losses train on ([`crate::loss::LossBatch`]) and
//! learners receive ([`crate::learner::TrainingSet`]). The labels may be actions or commands;
//! none of those cares which.

use crate::obs::ObsSlice;

/// States with one discrete label each. The states are an [`ObsSlice`]: the rows of a whole
/// demonstration set (`f32`, or frames held as bytes, [`crate::obs`]) or a mini-batch a
/// learner gathered as `f32` ([`ObsSlice::f32`]); read them with [`ObsSlice::gather`],
/// [`ObsSlice::extend_row`] or [`ObsSlice::rows`].
#[derive(Debug, Clone, Copy)]
pub struct Labelled<'a> {
    /// States, `n` rows of [`Labelled::state_dim`].
    pub states: ObsSlice<'a>,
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

    /// Length of one state (|S|).
    pub fn state_dim(&self) -> usize {
        self.states.dim()
    }

    /// The same states with other labels (e.g. the noisy ones).
    pub fn with_labels(self, labels: &'a [u32]) -> Self {
        Self { labels, ..self }
    }
}
