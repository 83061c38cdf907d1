//! Next states without repetition. Inside an episode the next state `s'_i` of a transition is
//! the state `s_{i+1}` of the next one (method §1's transitions are consecutive); storing it again
//! doubles a set's memory. [`NextStates`] stores a next state only where it is *not* bit for
//! bit the following state (at episode ends, mostly) and reads the others from the states, so
//! every next state a learner reads is exactly the one recorded.

use super::{Encoding, ObsSlice, Observations};

/// Where `at` says "the next transition's state".
const FOLLOWING: u32 = u32::MAX;

/// The next states of a set of transitions, one per transition: either "the next transition's
/// state" (no copy) or a row of their own. Read them through [`NextStates::view`] with the
/// states they belong to. Equality of two sets of next states is a matter of values, which
/// needs the states: compare their views ([`NextSlice::eq_values`]).
#[derive(Debug, Clone)]
pub struct NextStates {
    /// Per transition: [`FOLLOWING`], or the index of its row in `own`.
    at: Vec<u32>,
    own: Observations,
    /// The last transition marked [`FOLLOWING`] (it needs a state after it).
    last_following: Option<usize>,
}

impl NextStates {
    /// None yet, for states of `dim` values.
    pub fn new(dim: usize) -> Self {
        Self {
            at: Vec::new(),
            own: Observations::new(dim),
            last_following: None,
        }
    }

    /// Every next state stored, as `next` holds them (row `i` for transition `i`): the layout
    /// without deduplication.
    pub fn all_stored(next: Observations) -> Self {
        let n = u32::try_from(next.len()).expect("fewer than 2^32 − 1 next states");
        assert!(n != FOLLOWING, "fewer than 2^32 − 1 next states");
        Self {
            at: (0..n).collect(),
            own: next,
            last_following: None,
        }
    }

    /// Every next state of `next` (row `i` for transition `i`), stored only where it differs
    /// (in any bit) from row `i + 1` of `states`: the exact next states, without repetition.
    ///
    /// # Panics
    /// If the dimensions differ.
    pub fn from_rows(states: ObsSlice<'_>, next: ObsSlice<'_>) -> Self {
        let mut out = Self::new(next.dim());
        let mut row = vec![0.0f32; next.dim()];
        for i in 0..next.len() {
            next.row_into(i, &mut row);
            out.push_row(states, &row);
        }
        out
    }

    /// Append the next state of transition `len()`: recorded as "the next transition's state"
    /// when `states` already holds that state and it equals `row` bit for bit, else stored.
    ///
    /// # Panics
    /// If `row` or `states` is not of this dimension.
    pub fn push_row(&mut self, states: ObsSlice<'_>, row: &[f32]) {
        assert_eq!(states.dim(), self.dim(), "states of another length");
        let i = self.len();
        if i + 1 < states.len() && states.row_eq_bits(i + 1, row) {
            self.push_following();
        } else {
            self.push_own(row);
        }
    }

    /// Append a next state of its own (`dim` values).
    ///
    /// # Panics
    /// If `row.len() != dim`.
    pub fn push_own(&mut self, row: &[f32]) {
        let k = u32::try_from(self.own.len()).expect("fewer than 2^32 − 1 stored next states");
        assert!(k != FOLLOWING, "fewer than 2^32 − 1 stored next states");
        self.own.push(row);
        self.at.push(k);
    }

    /// Append "the next state is the next transition's state": the caller knows it is, bit
    /// for bit (e.g. it read both from the same observation). The next transition must come.
    pub fn push_following(&mut self) {
        self.last_following = Some(self.at.len());
        self.at.push(FOLLOWING);
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.at.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.at.is_empty()
    }

    /// The length of a state.
    pub fn dim(&self) -> usize {
        self.own.dim()
    }

    /// How many next states are stored as rows of their own.
    pub fn stored(&self) -> usize {
        self.own.len()
    }

    /// Bytes taken: the rows of their own and four per transition for where each is.
    pub fn bytes(&self) -> usize {
        self.own.bytes() + 4 * self.at.len()
    }

    /// Keep the first `n` transitions, whose states are the first `n` of `states` (the states
    /// before they are cut: a last next state that was the following state is stored now).
    ///
    /// # Panics
    /// If the dimensions differ or `states` lacks a state a kept next state refers to.
    pub fn truncate(&mut self, n: usize, states: ObsSlice<'_>) {
        if n >= self.len() {
            return;
        }
        let last = (n > 0 && self.at[n - 1] == FOLLOWING).then(|| {
            let mut row = vec![0.0; self.dim()];
            states.row_into(n, &mut row);
            row
        });
        self.at.truncate(n);
        let own = self.at.iter().filter(|&&k| k != FOLLOWING).count();
        self.own.truncate(own);
        if let Some(row) = last {
            self.at.pop();
            self.push_own(&row);
        }
        self.last_following = self.at.iter().rposition(|&k| k == FOLLOWING);
    }

    /// The first stored row holding a NaN or infinite value, with that value.
    pub fn first_non_finite(&self) -> Option<(usize, f32)> {
        self.own.first_non_finite()
    }

    /// The next states read with `states`, the states of the same transitions.
    ///
    /// # Panics
    /// If the dimensions differ, or a transition is marked as followed by one that `states`
    /// does not have.
    pub fn view<'a>(&'a self, states: ObsSlice<'a>) -> NextSlice<'a> {
        assert_eq!(states.dim(), self.dim(), "states of another length");
        if let Some(i) = self.last_following {
            assert!(
                i + 1 < states.len(),
                "next state {i} is the following state, and there are {} states",
                states.len()
            );
        }
        NextSlice {
            states,
            own: self.own.view(),
            at: Some(&self.at),
        }
    }
}

/// A borrowed view of next states, one per transition: of [`NextStates`] (with their states)
/// or plain rows ([`NextSlice::rows`]). Read as `f32` into the caller's buffers.
#[derive(Debug, Clone, Copy)]
pub struct NextSlice<'a> {
    states: ObsSlice<'a>,
    own: ObsSlice<'a>,
    /// `None`: `own` holds every next state, in order.
    at: Option<&'a [u32]>,
}

impl<'a> NextSlice<'a> {
    /// Plain rows: next state `i` is row `i` of `next`.
    pub fn rows(next: ObsSlice<'a>) -> Self {
        Self {
            states: ObsSlice::empty(next.dim()),
            own: next,
            at: None,
        }
    }

    /// Plain `f32` rows of `dim`, row-major.
    pub fn f32(values: &'a [f32], dim: usize) -> Self {
        Self::rows(ObsSlice::f32(values, dim))
    }

    /// No next states, for states of `dim` values.
    pub fn empty(dim: usize) -> Self {
        Self::rows(ObsSlice::empty(dim))
    }

    /// Number of next states (transitions).
    pub fn len(&self) -> usize {
        match self.at {
            Some(at) => at.len(),
            None => self.own.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The length of a state.
    pub fn dim(&self) -> usize {
        self.own.dim()
    }

    /// The number of values they hold as `f32` (`len × dim` for whole rows; plain rows count
    /// a trailing partial row too, so that a caller can check the length).
    pub fn num_values(&self) -> usize {
        match self.at {
            Some(at) => at.len() * self.dim(),
            None => self.own.num_values(),
        }
    }

    /// How the values are held: [`Encoding::U8`] when the stored rows and the states they
    /// refer to are all bytes.
    pub fn encoding(&self) -> Encoding {
        match (self.at, self.own.encoding(), self.states.encoding()) {
            (None, e, _) => e,
            (Some(_), Encoding::U8, Encoding::U8) => Encoding::U8,
            (Some(_), Encoding::U8, Encoding::F32) if self.own.len() == self.len() => Encoding::U8,
            _ => Encoding::F32,
        }
    }

    /// Where next state `i` is: a row of the states or a row of its own.
    fn source(&self, i: usize) -> (ObsSlice<'a>, usize) {
        match self.at {
            None => (self.own, i),
            Some(at) => match at[i] {
                FOLLOWING => (self.states, i + 1),
                k => (self.own, k as usize),
            },
        }
    }

    /// Write next state `i` into `out` (`dim` long).
    ///
    /// # Panics
    /// If `i ≥ len()` or `out.len() != dim`.
    pub fn row_into(&self, i: usize, out: &mut [f32]) {
        let (rows, j) = self.source(i);
        rows.row_into(j, out)
    }

    /// Append next state `i` to `out`.
    ///
    /// # Panics
    /// If `i ≥ len()`.
    pub fn extend_row(&self, i: usize, out: &mut Vec<f32>) {
        let (rows, j) = self.source(i);
        rows.extend_row(j, out)
    }

    /// Replace the content of `out` by the next states `indices`, in order, row-major (see
    /// [`ObsSlice::gather`]).
    ///
    /// # Panics
    /// If an index is `≥ len()`.
    pub fn gather(&self, indices: &[usize], out: &mut Vec<f32>) {
        out.clear();
        out.reserve(indices.len() * self.dim());
        for &i in indices {
            self.extend_row(i, out);
        }
    }

    /// Every next state as `f32`, row-major.
    pub fn to_f32_vec(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len() * self.dim());
        for i in 0..self.len() {
            self.extend_row(i, &mut out);
        }
        out
    }

    /// Whether both hold the same next states (`f32 ==`, whatever their storage).
    pub fn eq_values(&self, other: &NextSlice<'_>) -> bool {
        if (self.len(), self.dim()) != (other.len(), other.dim()) {
            return false;
        }
        let (mut a, mut b) = (vec![0.0; self.dim()], vec![0.0; self.dim()]);
        (0..self.len()).all(|i| {
            self.row_into(i, &mut a);
            other.row_into(i, &mut b);
            a == b
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obs::decode_u8;

    /// Six transitions in two episodes (0..4, 4..6) of 3-value frames: inside an episode the
    /// next state is the next state row; at the ends it is a frame of its own.
    fn episode_rows() -> (Vec<f32>, Vec<f32>) {
        let f = |k: u8| [decode_u8(k), decode_u8(k + 1), decode_u8(k + 2)];
        let states: Vec<f32> = [0, 10, 20, 30, 100, 110].into_iter().flat_map(f).collect();
        let next: Vec<f32> = [10, 20, 30, 40, 110, 120].into_iter().flat_map(f).collect();
        (states, next)
    }

    #[test]
    fn only_the_next_states_that_are_not_the_following_state_are_stored() {
        let (s, n) = episode_rows();
        let states = Observations::from_f32(s, 3);
        let plain = Observations::from_f32(n.clone(), 3);
        let next = NextStates::from_rows(states.view(), plain.view());
        // Transitions 3 (episode end) and 5 (the last) keep their own.
        assert_eq!((next.len(), next.stored()), (6, 2));
        assert_eq!(next.bytes(), 2 * 3 + 6 * 4);
        let view = next.view(states.view());
        assert_eq!(view.to_f32_vec(), n);
        assert_eq!(view.encoding(), Encoding::U8);
        assert!(view.eq_values(&NextSlice::rows(plain.view())));
        assert!(view.eq_values(&NextSlice::f32(&n, 3)));
        let mut other = n.clone();
        other[4] = 0.5;
        assert!(!view.eq_values(&NextSlice::f32(&other, 3)));
        let mut batch = vec![7.0];
        view.gather(&[5, 0, 3, 3], &mut batch);
        let want: Vec<f32> = [5, 0, 3, 3]
            .iter()
            .flat_map(|&i| n[i * 3..i * 3 + 3].to_vec())
            .collect();
        assert_eq!(batch, want);
        let mut row = [0.0; 3];
        view.row_into(2, &mut row);
        assert_eq!(row, n[6..9]);
    }

    #[test]
    fn a_single_bit_of_difference_stores_the_row() {
        let (s, mut n) = episode_rows();
        // Next state 1 differs from state 2 in one bit of one value (and is not a frame).
        n[4] = f32::from_bits(n[4].to_bits() + 1);
        let states = Observations::from_f32(s, 3);
        let next = NextStates::from_rows(states.view(), ObsSlice::f32(&n, 3));
        assert_eq!(next.stored(), 3);
        let view = next.view(states.view());
        assert_eq!(view.encoding(), Encoding::F32);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&view.to_f32_vec()), bits(&n));
    }

    #[test]
    fn pushing_marks_and_truncating_keeps_the_rows_in_step() {
        let (s, n) = episode_rows();
        let states = Observations::from_f32(s, 3);
        let mut next = NextStates::new(3);
        for i in 0..6 {
            if [3, 5].contains(&i) {
                next.push_own(&n[i * 3..i * 3 + 3]);
            } else {
                next.push_following();
            }
        }
        assert_eq!(next.view(states.view()).to_f32_vec(), n);
        next.truncate(4, states.view());
        assert_eq!((next.len(), next.stored()), (4, 1));
        let four = states.view().slice(0..4);
        assert_eq!(next.view(four).to_f32_vec(), n[..12]);
        // Cut after transition 1, whose next state was state 2: stored now.
        next.truncate(2, four);
        assert_eq!((next.len(), next.stored()), (2, 1));
        let two = states.view().slice(0..2);
        assert_eq!(next.view(two).to_f32_vec(), n[..6]);
        // A view without the state a next state is read from is refused.
        let one = states.view().slice(0..1);
        let r = std::panic::catch_unwind(|| next.view(one).len());
        assert!(r.is_err());
    }
}
