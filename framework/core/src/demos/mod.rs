//! Demonstrations (method §1): transitions `(s, a, s', terminated, truncated)` recorded from an
//! expert, with the metadata method §1 requires and optional named side columns; collection,
//! storage as `.npy` files plus `meta.json` (readable with numpy), and a cache keyed by a hash
//! of what produced them.

pub mod cache;
pub mod npy;

use crate::batch::Labelled;
use crate::env::Env;
use crate::eval::mean_std;
use crate::learner::{LabelKind, SideTable, TrainingSet};
use crate::obs::{NextSlice, NextStates, Observations};
use crate::policy::Policy;
use anyhow::{ensure, Context};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How many demonstrations to collect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Budget {
    /// This many transitions (the last episode is cut where the budget ends).
    Steps(usize),
    /// This many whole episodes.
    Episodes(usize),
}

/// What method §1 requires a demonstration set to record about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoMeta {
    /// Environment id.
    pub env_id: String,
    /// Expert id.
    pub expert_id: String,
    /// Episodes started (the last may be cut by a step budget).
    pub episodes: usize,
    /// Transitions recorded.
    pub steps: usize,
    /// Mean return of the expert's complete episodes (none when no episode completed).
    pub expert_return_mean: Option<f64>,
    /// Standard deviation (n − 1) of those returns.
    pub expert_return_std: Option<f64>,
    /// Returns of the complete episodes.
    pub episode_returns: Vec<f64>,
    /// The seed that produced the set (episode `i` starts from `derive_seed(seed, ["episode", i])`).
    pub seed: u64,
    /// Length of a state.
    pub state_dim: usize,
    /// The state's shape (`[state_dim]` for vectors, `[c, h, w]` for images); absent in sets
    /// written before shapes were recorded, which were all vectors (see [`DemoMeta::shape`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_shape: Vec<usize>,
    /// Number of actions (label classes: actions, or commands).
    pub num_actions: usize,
    /// What the labels are (absent in sets of actions, the default).
    #[serde(default, skip_serializing_if = "LabelKind::is_action")]
    pub labels: LabelKind,
    /// Names of the side columns (`side.npy`), none in sets collected from an expert.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub side_columns: Vec<String>,
    /// Where the set was read from, when it came from a dataset (`[demonstrations] dataset`),
    /// in a few words for the report; absent for sets collected from an expert.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// SHA-256 of the set's content (every array file and this metadata without the checksum),
    /// written by [`Demonstrations::save`] and verified by [`Demonstrations::load`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

/// The most label classes (actions or commands) a set may have: 1024. Noise reports hold
/// |A|² counts and policies |A| logits; Atari has 18 actions, CARLA 4 commands.
pub const MAX_CLASSES: usize = 1024;

/// The longest state, in values (2²⁴: a 3 × 2048 × 2048 image is under it; Atari's stacked
/// frames are 28 224).
pub const MAX_STATE_DIM: usize = 1 << 24;

/// The most side columns a set may have.
pub const MAX_SIDE_COLUMNS: usize = 1024;

/// The largest `meta.json` read (64 MiB: a million episode returns fit in a fifth of it).
pub const MAX_META_BYTES: u64 = 64 * crate::files::MIB;

impl DemoMeta {
    /// Read and check the `meta.json` at `path`: a regular file of at most
    /// [`MAX_META_BYTES`], usn's fields, and sizes that agree ([`DemoMeta::check`]).
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = crate::files::read_text_bounded(
            path,
            MAX_META_BYTES,
            "a demonstration set's meta.json",
        )?;
        let meta: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: not usn's meta.json", path.display()))?;
        meta.check()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(meta)
    }

    /// Fail unless the sizes are usable and agree: `state_dim` in 1..=[`MAX_STATE_DIM`],
    /// `state_shape` (when recorded) without zeros and with `state_dim` as its product
    /// (computed without overflow), `num_actions` in 1..=[`MAX_CLASSES`], at most
    /// [`MAX_SIDE_COLUMNS`] side columns. The message names the key.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=MAX_STATE_DIM).contains(&self.state_dim) {
            return Err(format!(
                "`state_dim` is {}, expected 1..={MAX_STATE_DIM}",
                self.state_dim
            ));
        }
        if !self.state_shape.is_empty() {
            let product = self
                .state_shape
                .iter()
                .try_fold(1usize, |n, &d| n.checked_mul(d));
            if self.state_shape.contains(&0) || product != Some(self.state_dim) {
                return Err(format!(
                    "`state_shape` {:?} does not match `state_dim` {} (its product is {})",
                    self.state_shape,
                    self.state_dim,
                    product.map_or("too large to compute".to_string(), |p| p.to_string())
                ));
            }
        }
        if !(1..=MAX_CLASSES).contains(&self.num_actions) {
            return Err(format!(
                "`num_actions` is {}, expected 1..={MAX_CLASSES} label classes",
                self.num_actions
            ));
        }
        if self.side_columns.len() > MAX_SIDE_COLUMNS {
            return Err(format!(
                "`side_columns` has {} names, at most {MAX_SIDE_COLUMNS} are allowed",
                self.side_columns.len()
            ));
        }
        Ok(())
    }

    /// The state's shape: `state_shape`, or `[state_dim]` when it was not recorded.
    pub fn shape(&self) -> Vec<usize> {
        if self.state_shape.is_empty() {
            vec![self.state_dim]
        } else {
            self.state_shape.clone()
        }
    }
}

/// A demonstration set. Rewards are kept for reporting the expert's return only: no learner
/// reads them. States are [`Observations`]: image frames whose values are all exactly
/// `k / 255` (Atari's, CARLA's) are held as one byte per value, anything else as `f32`; next
/// states are [`NextStates`], stored only where they are not the next transition's state
/// (episode ends). Learners read the same `f32` values either way. Equality compares values.
#[derive(Debug, Clone)]
pub struct Demonstrations {
    /// What produced the set.
    pub meta: DemoMeta,
    /// States, `steps` rows of `state_dim`.
    pub states: Observations,
    /// The expert's actions.
    pub actions: Vec<u32>,
    /// Next states, one per transition (read them with [`Demonstrations::next_view`]). Those
    /// that are the next transition's state are read from `states`: changing a state changes
    /// them too.
    pub next_states: NextStates,
    /// The transition reached a terminal state (no value beyond it).
    pub terminated: Vec<bool>,
    /// The episode was cut after this transition (the environment's time limit, or the end of
    /// a step budget): not terminal, but the next transition starts a new episode.
    pub truncated: Vec<bool>,
    /// Rewards (reporting only).
    pub rewards: Vec<f32>,
    /// Side columns (`meta.side_columns`), row-major `steps × columns`; empty without any.
    pub side: Vec<f32>,
}

impl PartialEq for Demonstrations {
    fn eq(&self, other: &Self) -> bool {
        self.meta == other.meta
            && self.states == other.states
            && self.actions == other.actions
            && self.next_view().eq_values(&other.next_view())
            && self.terminated == other.terminated
            && self.truncated == other.truncated
            && self.rewards == other.rewards
            && self.side == other.side
    }
}

impl Demonstrations {
    /// The next states, read with the states.
    ///
    /// # Panics
    /// If `next_states` marks a transition as followed by a state `states` lacks.
    pub fn next_view(&self) -> NextSlice<'_> {
        self.next_states.view(self.states.view())
    }

    /// Keep the first `n` transitions (and their side rows; `meta.steps` follows). The
    /// episode statistics in `meta` are left as they are.
    pub fn truncate(&mut self, n: usize) {
        let n = n.min(self.len());
        self.next_states.truncate(n, self.states.view());
        self.states.truncate(n);
        self.actions.truncate(n);
        self.terminated.truncate(n);
        self.truncated.truncate(n);
        self.rewards.truncate(n);
        self.side.truncate(n * self.meta.side_columns.len());
        self.meta.steps = n;
    }

    /// The transitions at `rows` (strictly increasing), with their next states, flags,
    /// rewards and side rows; `meta.steps` follows, the episode statistics stay as they are.
    /// A kept transition whose successor is left out and that is not terminal is marked
    /// truncated, so that nothing reads the next kept transition as its continuation (n-step
    /// returns, episode boundaries). What the clean-label references, the exact oracle and
    /// held-out episodes train on.
    ///
    /// # Panics
    /// If `rows` is not strictly increasing or reaches past the set.
    pub fn select(&self, rows: &[usize]) -> Demonstrations {
        assert!(
            rows.windows(2).all(|w| w[0] < w[1]),
            "rows must be strictly increasing"
        );
        assert!(
            rows.last().is_none_or(|&r| r < self.len()),
            "a row past the set"
        );
        let view = self.states.view();
        let mut states = Observations::with_capacity(view.dim(), rows.len());
        // Runs of consecutive rows are copied at once (bytes stay bytes).
        let mut start = 0;
        while start < rows.len() {
            let mut end = start + 1;
            while end < rows.len() && rows[end] == rows[end - 1] + 1 {
                end += 1;
            }
            states.extend_from(view, rows[start]..rows[end - 1] + 1);
            start = end;
        }
        let next = self.next_view();
        let mut next_states = NextStates::new(view.dim());
        let mut row = vec![0.0f32; view.dim()];
        for &i in rows {
            next.row_into(i, &mut row);
            next_states.push_row(states.view(), &row);
        }
        let columns = self.meta.side_columns.len();
        let truncated = rows
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let successor_kept = rows.get(k + 1) == Some(&(i + 1));
                self.truncated[i] || (!successor_kept && !self.terminated[i])
            })
            .collect();
        let mut meta = self.meta.clone();
        meta.steps = rows.len();
        Demonstrations {
            meta,
            states,
            actions: rows.iter().map(|&i| self.actions[i]).collect(),
            next_states,
            terminated: rows.iter().map(|&i| self.terminated[i]).collect(),
            truncated,
            rewards: rows.iter().map(|&i| self.rewards[i]).collect(),
            side: rows
                .iter()
                .flat_map(|&i| &self.side[i * columns..(i + 1) * columns])
                .copied()
                .collect(),
        }
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The set as a learner sees it, trained on `labels` (noisy) with the clean labels kept
    /// for diagnostics.
    pub fn training_set<'a>(
        &'a self,
        labels: &'a [u32],
        clean_labels: Option<&'a [u32]>,
    ) -> TrainingSet<'a> {
        TrainingSet {
            samples: Labelled {
                states: self.states.view(),
                labels,
                num_classes: self.meta.num_actions,
            },
            next_states: self.next_view(),
            terminated: &self.terminated,
            truncated: &self.truncated,
            state_shape: &self.meta.state_shape,
            label_kind: self.meta.labels,
            clean_labels,
            side: (!self.meta.side_columns.is_empty()).then_some(SideTable {
                columns: &self.meta.side_columns,
                values: &self.side,
            }),
        }
    }

    /// Roll out `expert` in `env` until `budget` is met.
    pub fn collect(
        env: &mut dyn Env,
        expert: &mut dyn Policy,
        expert_id: &str,
        budget: Budget,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let d = env.observation_dim();
        let mut demos = Demonstrations {
            meta: DemoMeta {
                env_id: env.id().to_string(),
                expert_id: expert_id.to_string(),
                episodes: 0,
                steps: 0,
                expert_return_mean: None,
                expert_return_std: None,
                episode_returns: Vec::new(),
                seed,
                state_dim: d,
                state_shape: env.observation_shape(),
                num_actions: env.num_actions(),
                labels: LabelKind::Action,
                side_columns: Vec::new(),
                source: None,
                checksum: None,
            },
            states: Observations::new(d),
            actions: Vec::new(),
            next_states: NextStates::new(d),
            terminated: Vec::new(),
            truncated: Vec::new(),
            rewards: Vec::new(),
            side: Vec::new(),
        };
        let full = |demos: &Self| match budget {
            Budget::Steps(n) => demos.len() >= n,
            Budget::Episodes(n) => demos.meta.episodes >= n,
        };
        while !full(&demos) {
            let episode = demos.meta.episodes;
            env.reset(crate::rng::derive_seed(
                seed,
                &["episode", &episode.to_string()],
            ))
            .with_context(|| format!("resetting {} for episode {episode}", env.id()))?;
            demos.meta.episodes += 1;
            let mut total = 0.0;
            loop {
                let state = env.observation().to_vec();
                let action = expert.act(&state);
                let outcome = env.step(action)?;
                total += outcome.reward;
                demos.states.push(&state);
                demos.actions.push(action);
                demos.terminated.push(outcome.terminated);
                demos
                    .truncated
                    .push(outcome.truncated && !outcome.terminated);
                demos.rewards.push(outcome.reward as f32);
                if outcome.done() {
                    demos.next_states.push_own(env.observation());
                    demos.meta.episode_returns.push(total);
                    break;
                }
                if matches!(budget, Budget::Steps(n) if demos.len() >= n) {
                    // The budget cuts the episode here.
                    *demos.truncated.last_mut().expect("a transition was pushed") = true;
                    demos.next_states.push_own(env.observation());
                    break;
                }
                // The episode goes on: its next state is the next transition's state, read
                // from this same observation at the top of the loop.
                demos.next_states.push_following();
            }
        }
        demos.meta.steps = demos.len();
        if !demos.meta.episode_returns.is_empty() {
            let (mean, std) = mean_std(&demos.meta.episode_returns);
            demos.meta.expert_return_mean = Some(mean);
            demos.meta.expert_return_std = Some(std);
        }
        Ok(demos)
    }

    /// Fail if a state, next state, side value or reward is NaN or infinite (a learner must
    /// never train on them, and a report must never average them).
    pub fn check_finite(&self) -> anyhow::Result<()> {
        let first = |values: &[f32]| {
            values
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| (i, values[i]))
        };
        for (name, bad) in [
            ("states", self.states.first_non_finite()),
            ("next_states", self.next_states.first_non_finite()),
            ("side", first(&self.side)),
            ("rewards", first(&self.rewards)),
        ] {
            if let Some((i, v)) = bad {
                anyhow::bail!("`{name}` holds a non-finite value ({v}) at index {i}");
            }
        }
        Ok(())
    }

    /// Bytes the set's arrays hold (states and next states as stored — bytes or `f32` —,
    /// actions, flags, rewards and side columns; not the metadata).
    pub fn bytes(&self) -> usize {
        self.states.bytes()
            + self.next_states.bytes()
            + self.actions.len() * 4
            + self.terminated.len()
            + self.truncated.len()
            + self.rewards.len() * 4
            + self.side.len() * 4
    }

    /// Write the set into the folder `dir`: `states.npy` (steps × dim: f32, or u8 when the
    /// states are held as bytes — byte `k` is the value `k / 255`), `actions.npy` (u32),
    /// `next_states.npy` (every next state written out, steps × dim: u8 when all of them are
    /// held as bytes, else f32), `terminated.npy` and `truncated.npy` (bool),
    /// `rewards.npy` (f32), `side.npy` (f32, steps × columns, only with side columns) and
    /// `meta.json`.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let (n, d) = (self.len(), self.meta.state_dim);
        ensure!(
            self.states.len() == n && self.next_states.len() == n,
            "{} states and {} next states for {n} actions",
            self.states.len(),
            self.next_states.len()
        );
        ensure!(
            self.states.dim() == d && self.next_states.dim() == d,
            "rows of {} and {} values for states of dimension {d}",
            self.states.dim(),
            self.next_states.dim()
        );
        npy::write_observations(&dir.join("states.npy"), &self.states)?;
        npy::write_u32(&dir.join("actions.npy"), &self.actions, &[n])?;
        npy::write_next_states(&dir.join("next_states.npy"), self.next_view())?;
        npy::write_bool(&dir.join("terminated.npy"), &self.terminated, &[n])?;
        npy::write_bool(&dir.join("truncated.npy"), &self.truncated, &[n])?;
        npy::write_f32(&dir.join("rewards.npy"), &self.rewards, &[n])?;
        let w = self.meta.side_columns.len();
        if w > 0 {
            npy::write_f32(&dir.join("side.npy"), &self.side, &[n, w])?;
        }
        let mut meta = self.meta.clone();
        meta.checksum = Some(content_checksum(dir, &meta)?);
        let meta = serde_json::to_string_pretty(&meta)?;
        std::fs::write(dir.join("meta.json"), meta + "\n")
            .with_context(|| format!("writing {}/meta.json", dir.display()))
    }

    /// Whether `dir` holds a set in the layout before `terminated` and `truncated` were kept
    /// apart (one `dones.npy`), which [`Demonstrations::load`] no longer reads.
    pub fn is_old_layout(dir: &Path) -> bool {
        dir.join("dones.npy").exists() && !dir.join("terminated.npy").exists()
    }

    /// Read a set written by [`Demonstrations::save`] (states in f32 or u8 files; f32 frames
    /// whose values are all `k / 255`, as older versions wrote them, are held as bytes).
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let meta_path = dir.join("meta.json");
        let mut meta = DemoMeta::read(&meta_path)?;
        match meta.checksum.clone() {
            None => anyhow::bail!(
                "{}: no checksum (written by an older version), so its content cannot be trusted",
                meta_path.display()
            ),
            Some(stored) => {
                let actual = content_checksum(dir, &meta)?;
                ensure!(
                    stored == actual,
                    "{}: the content does not match its checksum (a file was changed or damaged)",
                    dir.display()
                );
            }
        }
        // Verified: the in-memory set is what was collected (its checksum is the file's).
        meta.checksum = None;
        let (n, d, w) = (meta.steps, meta.state_dim, meta.side_columns.len());
        meta.state_shape = meta.shape();
        let states = npy::read_observations(&dir.join("states.npy"), [n, d])?;
        let next_states =
            npy::read_next_states(&dir.join("next_states.npy"), [n, d], states.view())?;
        let demos = Self {
            states,
            actions: npy::read_u32(&dir.join("actions.npy"), &[n])?,
            next_states,
            terminated: npy::read_bool(&dir.join("terminated.npy"), &[n])?,
            truncated: npy::read_bool(&dir.join("truncated.npy"), &[n])?,
            rewards: npy::read_f32(&dir.join("rewards.npy"), &[n])?,
            side: if w > 0 {
                npy::read_f32(&dir.join("side.npy"), &[n, w])?
            } else {
                Vec::new()
            },
            meta,
        };
        demos
            .check_finite()
            .with_context(|| format!("{}", dir.display()))?;
        ensure!(
            demos
                .actions
                .iter()
                .all(|&a| (a as usize) < demos.meta.num_actions),
            "{}: an action is out of range 0..{}",
            dir.display(),
            demos.meta.num_actions
        );
        Ok(demos)
    }
}

/// The array files of a set, in checksum order (`side.npy` only with side columns).
pub(crate) fn array_files(meta: &DemoMeta) -> Vec<&'static str> {
    let mut files = vec![
        "states.npy",
        "actions.npy",
        "next_states.npy",
        "terminated.npy",
        "truncated.npy",
        "rewards.npy",
    ];
    if !meta.side_columns.is_empty() {
        files.push("side.npy");
    }
    files
}

/// SHA-256 over the metadata (without its checksum) and every array file of the set in `dir`,
/// each file's name and length before its bytes (so a swap of two files changes it).
fn content_checksum(dir: &Path, meta: &DemoMeta) -> anyhow::Result<String> {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let plain = DemoMeta {
        checksum: None,
        ..meta.clone()
    };
    h.update(serde_json::to_string(&plain)?.as_bytes());
    for name in array_files(meta) {
        h.update(name.as_bytes());
        crate::dataset::fingerprint::hash_file_into(&mut h, &dir.join(name))?;
    }
    Ok(crate::dataset::fingerprint::hex(&h.finalize()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;
    use crate::expert::CartPoleHeuristic;

    /// `select` keeps the chosen transitions with their own next states (deduplicated again),
    /// flags, rewards and side rows, and cuts the episodes where a successor is left out.
    #[test]
    fn select_keeps_each_transition_whole() {
        let mut env = CartPole::new();
        let mut d = Demonstrations::collect(
            &mut env,
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Steps(1200),
            3,
        )
        .unwrap();
        d.meta.side_columns = vec!["a".into(), "b".into()];
        d.side = (0..2400).map(|v| v as f32).collect();
        d.rewards[5] = 7.0;
        let rows = [0, 1, 2, 5, 499, 500, 1199];
        let s = d.select(&rows);
        assert_eq!((s.len(), s.meta.steps), (7, 7));
        let (whole, kept) = (d.next_view(), s.next_view());
        let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
        for (k, &i) in rows.iter().enumerate() {
            assert_eq!(*s.states.row(k), *d.states.row(i));
            whole.row_into(i, &mut a);
            kept.row_into(k, &mut b);
            assert_eq!(a, b, "next state of {i}");
            assert_eq!(s.actions[k], d.actions[i]);
            assert_eq!(s.rewards[k], d.rewards[i]);
            assert_eq!(s.side[2 * k..2 * k + 2], d.side[2 * i..2 * i + 2]);
            assert_eq!(s.terminated[k], d.terminated[i]);
        }
        // 0 → 1 → 2 stay consecutive; 2 and 5 lose their successors; 499 and 1199 end
        // episodes; 500's successor is left out.
        assert_eq!(s.truncated, [false, false, true, true, true, true, true]);
        // Only the transitions whose successor is kept share it.
        assert_eq!(s.next_states.stored(), 5);
        assert_eq!(d.select(&[]).len(), 0);
        assert_eq!(d.select(&(0..d.len()).collect::<Vec<_>>()), d);
    }

    #[test]
    fn collect_by_steps_and_episodes_and_round_trip() {
        let mut env = CartPole::new();
        let d = Demonstrations::collect(
            &mut env,
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Steps(1200),
            3,
        )
        .unwrap();
        assert_eq!(d.len(), 1200);
        assert_eq!(d.meta.episodes, 3); // 500 + 500 + 200 (cut)
        assert_eq!(d.meta.episode_returns, vec![500.0, 500.0]);
        assert_eq!((d.states.len(), d.states.dim()), (1200, 4));
        // Vector observations stay f32.
        assert_eq!(d.states.encoding(), crate::obs::Encoding::F32);
        // s'_i = s_{i+1} inside an episode.
        let mut next = [0.0; 4];
        d.next_view().row_into(0, &mut next);
        assert_eq!(next, *d.states.row(1));
        // Stored only at the three episode ends.
        assert_eq!((d.next_states.len(), d.next_states.stored()), (1200, 3));
        // Cut inside an episode: the last next state (state 700) is kept, now stored.
        let mut cut = d.clone();
        cut.truncate(700);
        assert_eq!(
            (cut.len(), cut.meta.steps, cut.next_states.stored()),
            (700, 700, 2)
        );
        assert_eq!(
            cut.next_view().to_f32_vec(),
            d.next_view().to_f32_vec()[..700 * 4]
        );
        // Both 500-step episodes hit the time limit; the budget cuts the third.
        let cut: Vec<usize> = (0..d.len()).filter(|&i| d.truncated[i]).collect();
        assert_eq!(cut, vec![499, 999, 1199]);
        assert!(d.terminated.iter().all(|&t| !t));
        let e = Demonstrations::collect(
            &mut env,
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Episodes(2),
            3,
        )
        .unwrap();
        assert_eq!(e.len(), 1000);
        assert_eq!(
            &*e.states.view().rows(0..1000),
            &*d.states.view().rows(0..1000)
        );

        let dir = tempfile::tempdir().unwrap();
        d.save(dir.path()).unwrap();
        assert_eq!(Demonstrations::load(dir.path()).unwrap(), d);
    }

    /// Side columns (CIL's measurements, continuous targets) and command labels are stored,
    /// checked and handed to learners by name.
    #[test]
    fn side_columns_and_command_labels_round_trip() {
        let mut d = Demonstrations::collect(
            &mut CartPole::new(),
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Steps(50),
            1,
        )
        .unwrap();
        d.meta.side_columns = vec!["speed".into(), "steer".into()];
        d.meta.labels = LabelKind::Command;
        d.side = (0..100).map(|i| i as f32 * 0.5).collect();
        let dir = tempfile::tempdir().unwrap();
        d.save(dir.path()).unwrap();
        let back = Demonstrations::load(dir.path()).unwrap();
        assert_eq!(back, d);
        let set = back.training_set(&back.actions, None);
        assert_eq!(set.label_kind, LabelKind::Command);
        let side = set.side.unwrap();
        assert_eq!(side.column("steer"), Some(1));
        assert_eq!(side.row(3), &[3.0, 3.5]);
        // The side file is covered by the checksum too.
        let p = dir.path().join("side.npy");
        let mut bytes = std::fs::read(&p).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&p, bytes).unwrap();
        assert!(Demonstrations::load(dir.path()).is_err());
    }
}
