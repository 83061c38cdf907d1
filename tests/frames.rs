//! Compact frame storage (issue 11): demonstrations of image frames whose values are all
//! `k / 255` are held as bytes, stored as `u8` `.npy` files, and train to the very networks
//! (bit for bit) that the same set held as `f32` gives; the old `f32` files still load.

use std::sync::Arc;
use usn_bc::BcParams;
use usn_bcq::params::BcqParams;
use usn_bcq::BcqLearner;
use usn_core::demos::{npy, DemoMeta, Demonstrations};
use usn_core::learner::{LabelKind, Learner, TrainContext};
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::model::TargetModel;
use usn_core::noise::{corrupt, NoiseInput, StateDependent};
use usn_core::obs::{Encoding, NextStates, ObsSlice, Observations};
use usn_core::uncertainty::{Ece, Scope};

const SHAPE: [usize; 3] = [2, 36, 36];

/// The value of byte `k` as numpy's `np.float32(k) / 255` gives it (correctly rounded; through
/// f64, whose double rounding is exact for a quotient of two f32s), independent of
/// `usn_core::obs::decode_u8`.
fn over_255(k: u8) -> f32 {
    (f64::from(k) / 255.0) as f32
}

/// `n` frames of `SHAPE` (values `k / 255`) in episodes of 12 steps: a bright 6 × 6 square in
/// channel `label` at a place that moves one pixel a step, on a noisy background; the next
/// state is the next frame (the episode's last frame's own, shifted once more). Returned as
/// the set (which holds them as bytes) and the same set with its frames held as the f32s
/// themselves.
fn frame_demos(n: usize) -> (Demonstrations, Demonstrations) {
    use rand::Rng;
    let (c, side) = (SHAPE[0], SHAPE[1]);
    let dim = c * side * side;
    let mut rng = usn_core::rng::rng_from(5);
    let frame = |label: usize, at: usize, rng: &mut usn_core::rng::Rng| {
        let mut x: Vec<f32> = (0..dim).map(|_| over_255(rng.gen_range(0..40u8))).collect();
        let (r, col) = (at % 30, (at * 7) % 30);
        for dr in 0..6 {
            for dc in 0..6 {
                x[label * side * side + (r + dr) * side + col + dc] = over_255(250);
            }
        }
        x
    };
    let (mut states, mut next) = (Vec::new(), Vec::new());
    let (mut actions, mut truncated) = (Vec::new(), Vec::new());
    let mut current = frame(0, 0, &mut rng);
    for i in 0..n {
        let label = (i / 3) % c;
        let step = frame(label, i + 1, &mut rng);
        states.extend_from_slice(&current);
        next.extend_from_slice(&step);
        actions.push(label as u32);
        let end = i % 12 == 11 || i + 1 == n;
        truncated.push(end);
        current = if end {
            frame(label, i + 2, &mut rng)
        } else {
            step
        };
    }
    let bytes = Demonstrations {
        meta: DemoMeta {
            env_id: "synthetic-frames".into(),
            expert_id: "rule".into(),
            episodes: n.div_ceil(12),
            steps: n,
            expert_return_mean: None,
            expert_return_std: None,
            episode_returns: Vec::new(),
            seed: 5,
            state_dim: dim,
            state_shape: SHAPE.to_vec(),
            num_actions: c,
            labels: LabelKind::Action,
            side_columns: Vec::new(),
            source: None,
            checksum: None,
        },
        states: Observations::from_f32(states.clone(), dim),
        actions,
        next_states: NextStates::from_rows(
            Observations::from_f32(states.clone(), dim).view(),
            ObsSlice::f32(&next, dim),
        ),
        terminated: vec![false; n],
        truncated,
        rewards: vec![0.0; n],
        side: Vec::new(),
    };
    let floats = Demonstrations {
        states: Observations::f32_only(states, dim),
        next_states: NextStates::all_stored(Observations::f32_only(next, dim)),
        ..bytes.clone()
    };
    (bytes, floats)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn frames_are_held_as_bytes_a_quarter_of_f32() {
    let (d, f) = frame_demos(30);
    assert_eq!(d.states.encoding(), Encoding::U8);
    assert_eq!(d.next_view().encoding(), Encoding::U8);
    assert_eq!(f.next_view().encoding(), Encoding::F32);
    // Next states are stored at the 3 episode ends only (12-step episodes).
    assert_eq!((d.next_states.stored(), f.next_states.stored()), (3, 30));
    assert_eq!(f.states.encoding(), Encoding::F32);
    assert_eq!(d, f, "the same values");
    let dim = d.meta.state_dim;
    assert_eq!(d.states.bytes(), 30 * dim);
    assert_eq!(f.states.bytes(), 4 * 30 * dim);
    // Arrays other than the states: 30 × (4 action + 2 flags + 4 reward) bytes.
    // Next states: 3 rows of their own and where each one is (4 bytes a transition).
    assert_eq!(d.bytes(), 30 * dim + 3 * dim + 120 + 300);
    assert_eq!(f.bytes(), 8 * 30 * dim + 120 + 300);
}

/// BC (Nature-DQN torso) with CE and with USN whose ECE runs on the whole set each epoch
/// (decoded chunk by chunk), and BCQ with the ICM: the byte-held set and the f32-held set
/// train to the same networks and the same per-epoch numbers, bit for bit.
#[test]
fn a_byte_held_set_trains_the_same_networks_as_its_f32_copy() {
    let (d, f) = frame_demos(48);
    let probe = f.states.to_f32_vec();
    let noisy = corrupt(
        &usn_core::noise::Symmetric,
        &NoiseInput {
            samples: d.training_set(&d.actions, None).samples,
            epsilon: 0.2,
            seed: 1,
        },
    )
    .unwrap()
    .0;
    let bc = BcParams {
        epochs: 2,
        batch_size: 16,
        ..BcParams::default()
    }
    .check()
    .unwrap();
    let losses = [
        ActionLoss::Positive(PositiveKind::Ce),
        ActionLoss::Usn {
            config: UsnConfig::default(),
            estimator: Arc::new(Ece {
                scope: Scope::Epoch,
                ..Ece::default()
            }),
        },
    ];
    for loss in &losses {
        let train = |demos: &Demonstrations| {
            let set = demos.training_set(&noisy, Some(&demos.actions));
            let out = bc.train(&TrainContext::new(&set, loss, 3)).unwrap();
            let model = out.target.unwrap();
            (
                bits(&model.batch_logits(&probe, demos.len())),
                serde_json::to_string(&out.epochs).unwrap(),
            )
        };
        let from_bytes = train(&d);
        assert!(from_bytes.1.contains("\"epoch\":2"), "{}", from_bytes.1);
        assert_eq!(from_bytes, train(&f), "BC with {loss:?}");
    }
    let bcq = BcqLearner::bcq(BcqParams {
        updates: 4,
        batch_size: 8,
        log_every: 2,
        ..BcqParams::default()
    })
    .unwrap();
    let train = |demos: &Demonstrations| {
        let set = demos.training_set(&noisy, None);
        let out = bcq
            .train_networks(&TrainContext::new(&set, &losses[0], 3))
            .unwrap();
        (
            bits(&out.q.logits(&probe, demos.len(), false)),
            bits(&out.g.batch_logits(&probe, demos.len())),
            serde_json::to_string(&out.epochs).unwrap(),
        )
    };
    assert_eq!(train(&d), train(&f), "BCQ");
}

/// Noise models read the states at their boundary: the state-dependent model (which weighs
/// every state value) gives the same labels on both encodings.
#[test]
fn noise_reads_byte_held_states_as_their_f32_values() {
    let (d, f) = frame_demos(40);
    let labels = |demos: &Demonstrations| {
        corrupt(
            &StateDependent::default(),
            &NoiseInput {
                samples: demos.training_set(&demos.actions, None).samples,
                epsilon: 0.4,
                seed: 9,
            },
        )
        .unwrap()
        .0
    };
    let from_bytes = labels(&d);
    assert_ne!(from_bytes, d.actions, "some labels flipped");
    assert_eq!(from_bytes, labels(&f));
}

/// A byte-held set is written as u8 `.npy` files (a quarter of the f32 files) and read back
/// as bytes; a set written as f32 (as before compact storage) reads back as the same values,
/// held as bytes; a set whose values are not all `k / 255` stays f32 on disk and in memory.
#[test]
fn u8_sets_round_trip_through_npy_and_f32_files_still_load() {
    let (d, f) = frame_demos(20);
    let (n, dim) = (d.len(), d.meta.state_dim);
    let dir = tempfile::tempdir().unwrap();
    let bytes_dir = dir.path().join("u8");
    d.save(&bytes_dir).unwrap();
    let states = bytes_dir.join("states.npy");
    assert_eq!(
        npy::read_u8(&states, &[n, dim]).unwrap(),
        d.states.as_u8().unwrap()
    );
    assert!(npy::read_f32(&states, &[n, dim]).is_err());
    let file_len = |p: &std::path::Path| std::fs::metadata(p).unwrap().len() as usize;
    assert_eq!(file_len(&states), 128 + n * dim);
    let back = Demonstrations::load(&bytes_dir).unwrap();
    assert_eq!(back.states.encoding(), Encoding::U8);
    assert_eq!(back.next_view().encoding(), Encoding::U8);
    assert_eq!(back.next_states.stored(), d.next_states.stored());
    assert_eq!(back, d);
    assert_eq!(
        bits(&back.states.to_f32_vec()),
        bits(&f.states.to_f32_vec())
    );

    // The f32 layout every earlier version wrote.
    let old_dir = dir.path().join("f32");
    f.save(&old_dir).unwrap();
    let old_states = old_dir.join("states.npy");
    assert_eq!(file_len(&old_states), 128 + 4 * n * dim);
    assert_eq!(
        bits(&npy::read_f32(&old_states, &[n, dim]).unwrap()),
        bits(&f.states.to_f32_vec())
    );
    let old = Demonstrations::load(&old_dir).unwrap();
    assert_eq!(old.states.encoding(), Encoding::U8);
    assert_eq!(old, d);

    // One value off the grid: f32 on disk and in memory, exactly.
    let mut odd = d.clone();
    let mut row = odd.states.row(7).into_owned();
    row[100] = 0.123_456;
    odd.states.set_row(7, &row);
    assert_eq!(odd.states.encoding(), Encoding::F32);
    let odd_dir = dir.path().join("odd");
    odd.save(&odd_dir).unwrap();
    assert_eq!(file_len(&odd_dir.join("states.npy")), 128 + 4 * n * dim);
    let odd_back = Demonstrations::load(&odd_dir).unwrap();
    assert_eq!(odd_back.states.encoding(), Encoding::F32);
    assert_eq!(odd_back.next_view().encoding(), Encoding::F32);
    // Next state 6 is state 7 (read from it, not stored).
    assert_eq!(odd_back.next_states.stored(), d.next_states.stored());
    let mut next6 = vec![0.0; dim];
    odd_back.next_view().row_into(6, &mut next6);
    assert_eq!(next6[100].to_bits(), 0.123_456f32.to_bits());
    assert_eq!(
        odd_back.states.row(7)[100].to_bits(),
        0.123_456f32.to_bits()
    );
    assert_eq!(odd_back, odd);
}
