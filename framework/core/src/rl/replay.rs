//! The uniform replay buffer.

use crate::env::StepOutcome;
use crate::learner::{LabelKind, TrainingSet};
use crate::obs::{Encoding, NextSlice, ObsSlice, Observations};
use anyhow::ensure;
use rand::Rng;
use std::borrow::Cow;

/// One stored transition, read from a [`ReplayBuffer`] (its states decoded to `f32` when the
/// buffer holds them as bytes).
#[derive(Debug, Clone, PartialEq)]
pub struct Transition<'a> {
    /// The state `s`.
    pub state: Cow<'a, [f32]>,
    /// The action taken in `s`.
    pub action: u32,
    /// The reward received.
    pub reward: f32,
    /// The next state `s'`.
    pub next_state: Cow<'a, [f32]>,
    /// `s'` is terminal: no value beyond it (a time-limit cut is not terminal).
    pub terminated: bool,
}

/// Uniform replay buffer of transitions `(s, a, r, s', terminated)`: a ring of `capacity`
/// slots in which each new transition overwrites the oldest once the ring is full.
///
/// States are rows of length `dim` ([`Observations`]): frames whose values are all exactly
/// `k / 255` (Atari's) are held as one byte per value — a quarter of the `f32` memory — and
/// any other state turns the ring's states into `f32` for good; batches are `f32` either way,
/// with the very values pushed. The ring is reserved in full up front, as zeroed memory the
/// operating system commits as slots are written: `2 × capacity × dim` bytes for frames, four
/// times that for `f32` states ([`ReplayBuffer::bytes`]). Transitions are
/// addressed by slot (`0..len()`, what [`ReplayBuffer::sample_into`] draws); slot `i` holds the
/// `i`-th transition pushed until the ring wraps, after which slot `k % capacity` holds the
/// `k`-th (counting from 0). [`ReplayBuffer::iter`] visits them oldest first.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    states: Observations,
    next_states: Observations,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions of `dim`-long states.
    ///
    /// # Panics
    /// If `capacity` is 0.
    pub fn new(dim: usize, capacity: usize) -> Self {
        assert!(capacity > 0, "a replay buffer needs a capacity ≥ 1");
        Self {
            dim,
            capacity,
            len: 0,
            next: 0,
            states: Observations::zeroed(dim, capacity),
            next_states: Observations::zeroed(dim, capacity),
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
        }
    }

    /// A full buffer holding exactly the given offline transitions (capacity = their number),
    /// transition `i` in slot `i`: `states` and `next_states` `n` rows of `dim` (copied in
    /// their storage: frames held as bytes stay bytes), the other slices of length `n`. The
    /// rewards are the caller's (demonstrations carry no reward a learner may read, method §1:
    /// an offline learner supplies its own, e.g. an intrinsic one).
    ///
    /// Fails if the lengths disagree or there is no transition.
    pub fn from_transitions(
        states: ObsSlice<'_>,
        actions: &[u32],
        rewards: &[f32],
        next_states: NextSlice<'_>,
        terminated: &[bool],
    ) -> anyhow::Result<Self> {
        let (n, dim) = (actions.len(), states.dim());
        ensure!(n > 0, "a replay buffer from transitions needs at least one");
        ensure!(
            next_states.dim() == dim
                && states.num_values() == n * dim
                && next_states.num_values() == n * dim,
            "{n} transitions of {dim}-long states need {} state and next-state values; \
             got {} and {} (of {}-long next states)",
            n * dim,
            states.num_values(),
            next_states.num_values(),
            next_states.dim()
        );
        ensure!(
            rewards.len() == n && terminated.len() == n,
            "{n} transitions need {n} rewards and terminal flags; got {} and {}",
            rewards.len(),
            terminated.len()
        );
        let mut states_copy = Observations::with_capacity(dim, n);
        states_copy.extend_from(states, 0..n);
        let mut next_copy = Observations::with_capacity(dim, n);
        let mut row = vec![0.0f32; dim];
        for i in 0..n {
            next_states.row_into(i, &mut row);
            next_copy.push(&row);
        }
        Ok(Self {
            dim,
            capacity: n,
            len: n,
            next: 0,
            states: states_copy,
            next_states: next_copy,
            actions: actions.to_vec(),
            rewards: rewards.to_vec(),
            terminated: terminated.to_vec(),
        })
    }

    /// [`ReplayBuffer::from_transitions`] on a learner's training set: its states, labels
    /// (taken as the actions: the noisy ones), next states and terminal flags, with
    /// `rewards` (one per transition) supplied by the caller. The set's `truncated` flags are
    /// not needed: a cut transition bootstraps like any other non-terminal one.
    ///
    /// Fails if the labels are not actions, the set has no transitions (a
    /// [`TrainingSet::labelled`] set has no next states) or `rewards` has the wrong length.
    pub fn from_training_set(set: &TrainingSet<'_>, rewards: &[f32]) -> anyhow::Result<Self> {
        ensure!(
            set.label_kind == LabelKind::Action,
            "a replay buffer holds actions; this training set's labels are {}s",
            set.label_kind.name()
        );
        Self::from_transitions(
            set.samples.states,
            set.samples.labels,
            rewards,
            set.next_states,
            set.terminated,
        )
    }

    /// Store a transition in the next slot, overwriting the oldest one when full.
    ///
    /// # Panics
    /// If a state's length is not [`ReplayBuffer::dim`].
    pub fn push(
        &mut self,
        state: &[f32],
        action: u32,
        reward: f32,
        next_state: &[f32],
        terminated: bool,
    ) {
        let (i, d) = (self.next, self.dim);
        assert!(
            state.len() == d && next_state.len() == d,
            "replay buffer of {d}-long states: got {} and {}",
            state.len(),
            next_state.len()
        );
        self.states.set_row(i, state);
        self.next_states.set_row(i, next_state);
        self.actions[i] = action;
        self.rewards[i] = reward;
        self.terminated[i] = terminated;
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Store the transition of one environment step: its reward (as `f32`) and its
    /// `terminated` flag. `outcome.truncated` is deliberately not stored: a time-limit cut is
    /// not a terminal state, so its target bootstraps.
    pub fn push_step(
        &mut self,
        state: &[f32],
        action: u32,
        outcome: &StepOutcome,
        next_state: &[f32],
    ) {
        self.push(
            state,
            action,
            outcome.reward as f32,
            next_state,
            outcome.terminated,
        );
    }

    /// Length of a state.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// How many transitions it can hold.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// How many it holds.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes its storage takes once full (reserved at creation): states and next states as
    /// held (one byte per value for frames, four for `f32`), actions, rewards and flags.
    pub fn bytes(&self) -> usize {
        self.states.bytes() + self.next_states.bytes() + self.capacity * (4 + 4 + 1)
    }

    /// How the states are held: [`Encoding::U8`] until a state or next state that is not a
    /// frame of `k / 255` values is pushed, [`Encoding::F32`] from then on.
    pub fn encoding(&self) -> Encoding {
        match (self.states.encoding(), self.next_states.encoding()) {
            (Encoding::U8, Encoding::U8) => Encoding::U8,
            _ => Encoding::F32,
        }
    }

    /// The transition in `slot` (`0..len()`).
    ///
    /// # Panics
    /// If `slot ≥ len()`.
    pub fn get(&self, slot: usize) -> Transition<'_> {
        assert!(
            slot < self.len,
            "slot {slot} of a replay buffer holding {}",
            self.len
        );
        Transition {
            state: self.states.row(slot),
            action: self.actions[slot],
            reward: self.rewards[slot],
            next_state: self.next_states.row(slot),
            terminated: self.terminated[slot],
        }
    }

    /// The stored transitions, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = Transition<'_>> + '_ {
        // Until the ring is full, the oldest is in slot 0; after, in the slot written next.
        let first = if self.len < self.capacity {
            0
        } else {
            self.next
        };
        (0..self.len).map(move |k| self.get((first + k) % self.capacity))
    }

    /// Fill `batch` with `batch.len()` transitions drawn uniformly with replacement: for each
    /// row in order, one `rng.gen_range(0..len())` picks the slot. The same generator state
    /// gives the same batch.
    ///
    /// # Panics
    /// If the buffer is empty or `batch` is for states of another length.
    pub fn sample_into<R: Rng + ?Sized>(&self, rng: &mut R, batch: &mut Batch) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        assert_eq!(batch.dim, self.dim, "a batch for states of another length");
        let d = self.dim;
        let (states, next_states) = (self.states.view(), self.next_states.view());
        for k in 0..batch.len() {
            let i = rng.gen_range(0..self.len);
            states.row_into(i, &mut batch.states[k * d..(k + 1) * d]);
            next_states.row_into(i, &mut batch.next_states[k * d..(k + 1) * d]);
            batch.actions[k] = self.actions[i];
            batch.rewards[k] = self.rewards[i];
            batch.terminated[k] = self.terminated[i];
        }
    }

    /// A new batch of `size` transitions drawn as [`ReplayBuffer::sample_into`] does.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, size: usize) -> Batch {
        let mut batch = Batch::new(self.dim, size);
        self.sample_into(rng, &mut batch);
        batch
    }
}

/// A minibatch of transitions, column by column (states row-major `len × dim`), reused from
/// one gradient step to the next by [`ReplayBuffer::sample_into`].
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Length of a state.
    pub dim: usize,
    /// States `s`, row-major.
    pub states: Vec<f32>,
    /// Actions taken in `s`.
    pub actions: Vec<u32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Next states `s'`, row-major.
    pub next_states: Vec<f32>,
    /// `s'` is terminal.
    pub terminated: Vec<bool>,
}

impl Batch {
    /// A zeroed batch of `size` transitions of `dim`-long states.
    pub fn new(dim: usize, size: usize) -> Self {
        Self {
            dim,
            states: vec![0.0; size * dim],
            actions: vec![0; size],
            rewards: vec![0.0; size],
            next_states: vec![0.0; size * dim],
            terminated: vec![false; size],
        }
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Transition `k` of a test stream: state `[k, −k]`, action `k % 3`, reward `10k`, next
    /// state `[k + 1, −k − 1]`, terminal when `k % 4 == 3`.
    fn push_k(r: &mut ReplayBuffer, k: u32) {
        let f = k as f32;
        r.push(&[f, -f], k % 3, 10.0 * f, &[f + 1.0, -f - 1.0], k % 4 == 3);
    }

    fn key(t: Transition<'_>) -> u32 {
        t.state[0] as u32
    }

    #[test]
    fn the_ring_overwrites_the_oldest_first() {
        let mut r = ReplayBuffer::new(2, 3);
        assert!(r.is_empty());
        for k in 0..2 {
            push_k(&mut r, k);
        }
        assert_eq!(r.len(), 2);
        assert_eq!(r.iter().map(key).collect::<Vec<_>>(), [0, 1]);
        for k in 2..5 {
            push_k(&mut r, k);
        }
        // Five pushes into three slots: transitions 3 and 4 replaced 0 and 1, in place.
        assert_eq!((r.len(), r.capacity()), (3, 3));
        assert_eq!((0..3).map(|i| key(r.get(i))).collect::<Vec<_>>(), [3, 4, 2]);
        assert_eq!(r.iter().map(key).collect::<Vec<_>>(), [2, 3, 4]);
        // Every column moved together.
        let t = r.get(0);
        assert_eq!(
            t,
            Transition {
                state: Cow::Borrowed(&[3.0, -3.0]),
                action: 0,
                reward: 30.0,
                next_state: Cow::Borrowed(&[4.0, -4.0]),
                terminated: true,
            }
        );
        push_k(&mut r, 5);
        assert_eq!(r.iter().map(key).collect::<Vec<_>>(), [3, 4, 5]);
    }

    #[test]
    fn sampling_is_uniform_over_the_filled_slots_and_determined_by_the_seed() {
        let mut r = ReplayBuffer::new(2, 100);
        for k in 0..10 {
            push_k(&mut r, k);
        }
        let a = r.sample(&mut crate::rng::rng_from(5), 64);
        let b = r.sample(&mut crate::rng::rng_from(5), 64);
        assert_eq!(a, b);
        let c = r.sample(&mut crate::rng::rng_from(6), 64);
        assert_ne!(a, c);
        // Only filled slots, each row a whole stored transition.
        for k in 0..a.len() {
            let i = a.states[2 * k] as u32;
            assert!(i < 10);
            assert_eq!(a.states[2 * k + 1], -(i as f32));
            assert_eq!(
                a.next_states[2 * k..2 * k + 2],
                [i as f32 + 1.0, -(i as f32) - 1.0]
            );
            assert_eq!(
                (a.actions[k], a.rewards[k], a.terminated[k]),
                (i % 3, 10.0 * i as f32, i % 4 == 3)
            );
        }
        // Exactly one `gen_range(0..len)` per row, in row order.
        let mut rng = crate::rng::rng_from(5);
        let want: Vec<f32> = (0..64).map(|_| rng.gen_range(0..10usize) as f32).collect();
        assert_eq!(
            a.states.iter().step_by(2).copied().collect::<Vec<_>>(),
            want
        );
        // `sample_into` reuses a batch and draws the same.
        let mut reused = Batch::new(2, 64);
        r.sample_into(&mut crate::rng::rng_from(5), &mut reused);
        assert_eq!(reused, a);
    }

    #[test]
    fn a_step_stores_terminated_but_not_truncated() {
        let mut r = ReplayBuffer::new(1, 4);
        let step = |terminated, truncated| StepOutcome {
            reward: 1.5,
            terminated,
            truncated,
        };
        r.push_step(&[0.0], 1, &step(false, true), &[1.0]);
        r.push_step(&[1.0], 0, &step(true, false), &[2.0]);
        r.push_step(&[2.0], 0, &step(true, true), &[3.0]);
        let flags: Vec<_> = r.iter().map(|t| (t.terminated, t.reward)).collect();
        assert_eq!(flags, [(false, 1.5), (true, 1.5), (true, 1.5)]);
    }

    #[test]
    fn offline_transitions_fill_a_full_buffer_in_order() {
        let r = ReplayBuffer::from_transitions(
            ObsSlice::f32(&[0.0, 0.5, 1.0, 1.5, 2.0, 2.5], 2),
            &[1, 0, 1],
            &[0.25, -1.0, 0.0],
            NextSlice::f32(&[1.0, 1.5, 2.0, 2.5, 9.0, 9.5], 2),
            &[false, false, true],
        )
        .unwrap();
        assert_eq!((r.len(), r.capacity(), r.dim()), (3, 3, 2));
        let t: Vec<_> = r.iter().collect();
        assert_eq!(*t[1].state, [1.0, 1.5]);
        assert_eq!(*t[2].next_state, [9.0, 9.5]);
        assert_eq!(
            t.iter()
                .map(|t| (t.action, t.reward, t.terminated))
                .collect::<Vec<_>>(),
            [(1, 0.25, false), (0, -1.0, false), (1, 0.0, true)]
        );
        let short = ReplayBuffer::from_transitions(
            ObsSlice::f32(&[0.0; 6], 2),
            &[1, 0, 1],
            &[0.0; 2],
            NextSlice::f32(&[0.0; 6], 2),
            &[false; 3],
        );
        assert!(short.unwrap_err().to_string().contains("3 rewards"));
        let few = ReplayBuffer::from_transitions(
            ObsSlice::f32(&[0.0; 6], 2),
            &[1, 0, 1],
            &[0.0; 3],
            NextSlice::f32(&[0.0; 4], 2),
            &[false; 3],
        );
        assert!(few.unwrap_err().to_string().contains("got 6 and 4"));
        let none =
            ReplayBuffer::from_transitions(ObsSlice::empty(2), &[], &[], NextSlice::empty(2), &[]);
        assert!(none.is_err());
    }

    #[test]
    fn a_training_set_gives_its_labels_as_actions() {
        let states = [0.0, 1.0, 2.0];
        let next = [1.0, 2.0, 3.0];
        let (terminated, truncated) = ([false, true, false], [false, false, true]);
        let labels = [2, 0, 1];
        let shape = [1];
        let set = TrainingSet {
            next_states: NextSlice::f32(&next, 1),
            terminated: &terminated,
            truncated: &truncated,
            ..TrainingSet::labelled(&states, &shape, 3, &labels, None)
        };
        let r = ReplayBuffer::from_training_set(&set, &[0.5, 0.5, 0.5]).unwrap();
        let got: Vec<_> = r
            .iter()
            .map(|t| (t.state[0], t.action, t.terminated))
            .collect();
        assert_eq!(got, [(0.0, 2, false), (1.0, 0, true), (2.0, 1, false)]);
        // Without transitions, or with commands for labels, there is no buffer.
        let bare = TrainingSet::labelled(&states, &shape, 3, &labels, None);
        assert!(ReplayBuffer::from_training_set(&bare, &[0.5; 3]).is_err());
        let commands = TrainingSet {
            label_kind: LabelKind::Command,
            ..set
        };
        let err = ReplayBuffer::from_training_set(&commands, &[0.5; 3]).unwrap_err();
        assert!(err.to_string().contains("commands"), "{err}");
    }

    /// Atari-like frames (values `k / 255`) are held as bytes, a quarter of the f32 ring, and
    /// sampled batches are bit for bit the frames pushed, as in a ring of f32 states; one
    /// state off the grid turns the ring into f32 with every earlier frame intact.
    #[test]
    fn frames_are_held_as_bytes_and_sampled_exactly() {
        use crate::obs::decode_u8;
        let d = 4 * 3 * 3;
        let frame = |k: usize| -> Vec<f32> {
            (0..d)
                .map(|j| decode_u8(((k * 31 + j * 7) % 256) as u8))
                .collect()
        };
        let mut bytes = ReplayBuffer::new(d, 8);
        assert_eq!(bytes.encoding(), Encoding::U8);
        assert_eq!(bytes.bytes(), 2 * 8 * d + 8 * 9);
        for k in 0..11 {
            bytes.push(
                &frame(k),
                (k % 3) as u32,
                k as f32,
                &frame(k + 1),
                k % 5 == 4,
            );
        }
        assert_eq!(bytes.encoding(), Encoding::U8);
        // The same stream in a ring turned f32 by a full round of other states first (the
        // frames then land in the same slots).
        let mut floats = ReplayBuffer::new(d, 8);
        for _ in 0..8 {
            floats.push(&vec![0.3; d], 0, 0.0, &vec![0.3; d], false);
        }
        assert_eq!(floats.encoding(), Encoding::F32);
        assert_eq!(floats.bytes(), 2 * 8 * d * 4 + 8 * 9);
        for k in 0..11 {
            floats.push(
                &frame(k),
                (k % 3) as u32,
                k as f32,
                &frame(k + 1),
                k % 5 == 4,
            );
        }
        let a = bytes.sample(&mut crate::rng::rng_from(3), 32);
        let b = floats.sample(&mut crate::rng::rng_from(3), 32);
        assert_eq!(a, b);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for k in 0..a.len() {
            let t = a.rewards[k] as usize;
            assert_eq!(bits(&a.states[k * d..(k + 1) * d]), bits(&frame(t)));
            assert_eq!(
                bits(&a.next_states[k * d..(k + 1) * d]),
                bits(&frame(t + 1))
            );
        }
        // A state that is not a frame: f32 from now on, the stored frames unchanged.
        let mut odd = frame(99);
        odd[5] = 0.3;
        bytes.push(&odd, 1, 11.0, &frame(100), false);
        assert_eq!(bytes.encoding(), Encoding::F32);
        let kept: Vec<_> = bytes.iter().map(|t| t.state.into_owned()).collect();
        assert_eq!(kept.len(), 8);
        for (i, s) in kept[..7].iter().enumerate() {
            assert_eq!(bits(s), bits(&frame(4 + i)));
        }
        assert_eq!(bits(&kept[7]), bits(&odd));
    }
}
