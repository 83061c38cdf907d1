//! The data a learner trains on: states with one discrete label each (actions, or commands
//! for conditional imitation), transitions, and optional side columns.

use crate::batch::Labelled;
use crate::obs::{NextSlice, ObsSlice};
use serde::{Deserialize, Serialize};

/// What the discrete labels of a demonstration set are. Noise models and uncertainty
/// estimators treat both alike; a learner may ask for one ([`super::Needs::labels`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelKind {
    /// The expert's discrete actions (BC, GAIL, BCQ).
    #[default]
    Action,
    /// High-level commands (follow, left, straight, right) of conditional imitation; the
    /// actions themselves are continuous side columns.
    Command,
}

impl LabelKind {
    /// How messages name it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Action => "action",
            Self::Command => "command",
        }
    }

    /// Whether this is the default ([`LabelKind::Action`]), for `skip_serializing_if`.
    pub fn is_action(&self) -> bool {
        *self == Self::Action
    }
}

/// Named float columns beside the states (measurements such as speed, continuous action
/// targets such as steer and throttle), row-major `n × columns.len()`.
#[derive(Debug, Clone, Copy)]
pub struct SideTable<'a> {
    /// The column names.
    pub columns: &'a [String],
    /// The values, row-major.
    pub values: &'a [f32],
}

impl<'a> SideTable<'a> {
    /// Index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &'a [f32] {
        let w = self.columns.len();
        &self.values[i * w..(i + 1) * w]
    }
}

/// A demonstration set as a learner sees it: states with noisy labels (and the clean labels
/// when known, only for diagnostics — a learner must never train on them).
#[derive(Debug, Clone, Copy)]
pub struct TrainingSet<'a> {
    /// The states and their (noisy) labels; `samples.num_classes` is the number of actions
    /// (or commands).
    pub samples: Labelled<'a>,
    /// Next states, one per sample (for learners that use transitions; none in a
    /// [`TrainingSet::labelled`] set); read them as the states
    /// ([`NextSlice::gather`], [`NextSlice::extend_row`]).
    pub next_states: NextSlice<'a>,
    /// The transition ended in a terminal state (no bootstrapping past it).
    pub terminated: &'a [bool],
    /// The episode was cut after the transition (a time limit or the end of the budget): not
    /// a terminal state, but the next transition starts a new episode.
    pub truncated: &'a [bool],
    /// The state's shape (`[state_dim]`, or `[c, h, w]` for images; its product is
    /// `state_dim`).
    pub state_shape: &'a [usize],
    /// What the labels are.
    pub label_kind: LabelKind,
    /// The clean labels, for USN's selection precision only.
    pub clean_labels: Option<&'a [u32]>,
    /// Side columns, when the demonstrations have any.
    pub side: Option<SideTable<'a>>,
}

impl<'a> TrainingSet<'a> {
    /// Labelled `f32` states (row-major) without transitions or side columns (the transition
    /// slices are empty): enough for learners that need neither, such as BC.
    pub fn labelled(
        states: &'a [f32],
        state_shape: &'a [usize],
        num_actions: usize,
        labels: &'a [u32],
        clean_labels: Option<&'a [u32]>,
    ) -> Self {
        let states = ObsSlice::f32(states, state_shape.iter().product());
        Self::labelled_rows(states, state_shape, num_actions, labels, clean_labels)
    }

    /// [`TrainingSet::labelled`] with states of any storage (e.g. the view of
    /// [`crate::obs::Observations`] holding frames as bytes).
    pub fn labelled_rows(
        states: ObsSlice<'a>,
        state_shape: &'a [usize],
        num_actions: usize,
        labels: &'a [u32],
        clean_labels: Option<&'a [u32]>,
    ) -> Self {
        Self {
            samples: Labelled {
                states,
                labels,
                num_classes: num_actions,
            },
            next_states: NextSlice::empty(states.dim()),
            terminated: &[],
            truncated: &[],
            state_shape,
            label_kind: LabelKind::Action,
            clean_labels,
            side: None,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Whether it has a next state and a terminal flag for every sample.
    pub fn has_transitions(&self) -> bool {
        let n = self.len();
        self.next_states.len() == n
            && self.next_states.num_values() == self.samples.states.num_values()
            && self.terminated.len() == n
    }

    /// The episode ended after transition `i` (terminated or truncated).
    pub fn episode_ends(&self, i: usize) -> bool {
        self.terminated[i] || self.truncated[i]
    }
}
