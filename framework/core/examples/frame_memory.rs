//! The memory of an Atari-shaped demonstration set (issue 11): `steps` transitions of 4 × 84 × 84
//! stacked frames whose values are `k / 255` (what gymnasium's `AtariPreprocessing(scale_obs=True)`
//! and `FrameStackObservation(4)` give), collected through [`Demonstrations::collect`] from a
//! synthetic environment with that structure (a new 84 × 84 frame per step, the stack shifted
//! by one; 1 000-step episodes).
//!
//! ```text
//! cargo run --release -p usn-core --example frame_memory -- 50000            # as usn holds it
//! cargo run --release -p usn-core --example frame_memory -- 5000 --f32       # the f32 layout
//! cargo run --release -p usn-core --example frame_memory -- 50000 --save DIR # + the files
//! cargo run --release -p usn-core --example frame_memory -- 100000 --replay  # a DQN replay
//! ```
//!
//! `--replay` reserves a replay ring of `steps` transitions of these frames (as the DQN expert
//! does for `buffer = steps`) and reports what it holds as it fills, and the same for a ring
//! of 10 M CartPole-sized f32 states.
//!
//! `--f32` holds the same frames as before compact storage (states and every next state as
//! f32); it needs `8 × steps × 28 224` bytes, so run it at a size the machine can hold. Peak
//! RSS is the process's high-water mark (`VmHWM`, Linux).

use usn_core::demos::{Budget, DemoMeta, Demonstrations};
use usn_core::env::{Env, StepOutcome};
use usn_core::learner::LabelKind;
use usn_core::obs::{decode_u8, NextStates, Observations};
use usn_core::policy::Policy;

const SIDE: usize = 84;
const STACK: usize = 4;
const EPISODE: usize = 1000;

/// Frames like a game screen: a dark background with a little texture and a bright block
/// that moves; four stacked, newest last.
struct SyntheticAtari {
    obs: Vec<f32>,
    t: usize,
    seed: u64,
}

impl SyntheticAtari {
    fn new() -> Self {
        Self {
            obs: vec![0.0; STACK * SIDE * SIDE],
            t: 0,
            seed: 0,
        }
    }

    /// Frame `t` of the episode from `seed`.
    fn frame(&self, t: usize, out: &mut [f32]) {
        let (bx, by) = ((t * 3 + self.seed as usize) % 76, (t * 5) % 76);
        for (i, v) in out.iter_mut().enumerate() {
            let (y, x) = (i / SIDE, i % SIDE);
            let mut k = ((x * 7 + y * 13 + t) % 23) as u8 + 10;
            if (bx..bx + 8).contains(&x) && (by..by + 8).contains(&y) {
                k = 200 + ((x + y) % 50) as u8;
            }
            *v = decode_u8(k);
        }
    }
}

impl Env for SyntheticAtari {
    fn id(&self) -> &str {
        "SyntheticAtari"
    }
    fn observation_dim(&self) -> usize {
        STACK * SIDE * SIDE
    }
    fn observation_shape(&self) -> Vec<usize> {
        vec![STACK, SIDE, SIDE]
    }
    fn num_actions(&self) -> usize {
        6
    }
    fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        (self.t, self.seed) = (0, seed % 1000);
        let mut first = vec![0.0; SIDE * SIDE];
        self.frame(0, &mut first);
        for plane in self.obs.chunks_exact_mut(SIDE * SIDE) {
            plane.copy_from_slice(&first);
        }
        Ok(())
    }
    fn step(&mut self, _action: u32) -> anyhow::Result<StepOutcome> {
        self.t += 1;
        let plane = SIDE * SIDE;
        self.obs.copy_within(plane.., 0);
        let mut newest = vec![0.0; plane];
        self.frame(self.t, &mut newest);
        self.obs[(STACK - 1) * plane..].copy_from_slice(&newest);
        Ok(StepOutcome {
            reward: 0.0,
            terminated: false,
            truncated: self.t >= EPISODE,
        })
    }
    fn observation(&self) -> &[f32] {
        &self.obs
    }
}

struct Cycle(u32);

impl Policy for Cycle {
    fn act(&mut self, _: &[f32]) -> u32 {
        self.0 = (self.0 + 1) % 6;
        self.0
    }
}

/// The old layout: every state and next state as f32, collected as `collect` did before.
fn collect_f32(steps: usize) -> anyhow::Result<Demonstrations> {
    let mut env = SyntheticAtari::new();
    let dim = env.observation_dim();
    let (mut states, mut next) = (Vec::new(), Vec::new());
    let (mut actions, mut truncated) = (Vec::new(), Vec::new());
    let mut policy = Cycle(0);
    let mut episodes = 0;
    while actions.len() < steps {
        env.reset(episodes as u64)?;
        episodes += 1;
        loop {
            states.extend_from_slice(env.observation());
            let a = policy.act(env.observation());
            let out = env.step(a)?;
            next.extend_from_slice(env.observation());
            actions.push(a);
            let end = out.done() || actions.len() >= steps;
            truncated.push(end);
            if end {
                break;
            }
        }
    }
    let n = actions.len();
    Ok(Demonstrations {
        meta: DemoMeta {
            env_id: env.id().into(),
            expert_id: "cycle".into(),
            episodes,
            steps: n,
            expert_return_mean: None,
            expert_return_std: None,
            episode_returns: Vec::new(),
            seed: 0,
            state_dim: dim,
            state_shape: env.observation_shape(),
            num_actions: 6,
            labels: LabelKind::Action,
            side_columns: Vec::new(),
            source: None,
            checksum: None,
        },
        states: Observations::f32_only(states, dim),
        actions,
        next_states: NextStates::all_stored(Observations::f32_only(next, dim)),
        terminated: vec![false; n],
        truncated,
        rewards: vec![0.0; n],
        side: Vec::new(),
    })
}

/// The process's peak resident set so far, in bytes (Linux).
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Reset the peak (Linux ≥ 4.0), so that the next reading covers what follows only.
fn reset_peak_rss() {
    std::fs::write("/proc/self/clear_refs", "5").ok();
}

fn gb(bytes: impl Into<u64>) -> String {
    format!("{:.3} GB", bytes.into() as f64 / 1e9)
}

/// The replay rings' reserved bytes and resident memory as they fill.
fn replay(capacity: usize) -> anyhow::Result<()> {
    use usn_core::rl::ReplayBuffer;
    let rss = || peak_rss().map(gb).unwrap_or_else(|| "n/a".into());
    let mut env = SyntheticAtari::new();
    let mut ring = ReplayBuffer::new(env.observation_dim(), capacity);
    println!(
        "frame ring of {capacity}: {} reserved ({}), peak RSS {}",
        gb(ring.bytes() as u64),
        ring.encoding().name(),
        rss()
    );
    env.reset(0)?;
    for filled in [1000, 5000] {
        while ring.len() < filled.min(capacity) {
            let s = env.observation().to_vec();
            let out = env.step(0)?;
            ring.push_step(&s, 0, &out, env.observation());
            if out.done() {
                env.reset(ring.len() as u64)?;
            }
        }
        println!("  after {} pushes: peak RSS {}", ring.len(), rss());
    }
    drop(ring);
    let mut cart = ReplayBuffer::new(4, 10_000_000);
    cart.push(
        &[0.01, -0.2, 0.03, 0.4],
        1,
        1.0,
        &[0.02, -0.1, 0.04, 0.3],
        false,
    );
    println!(
        "CartPole ring of 10 M after one push: {} reserved ({}), peak RSS {}",
        gb(cart.bytes() as u64),
        cart.encoding().name(),
        rss()
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = match args.first() {
        Some(s) => s.parse()?,
        None => 50_000,
    };
    if args.iter().any(|a| a == "--replay") {
        return replay(steps);
    }
    let f32_layout = args.iter().any(|a| a == "--f32");
    let save = args
        .iter()
        .position(|a| a == "--save")
        .map(|i| args.get(i + 1).cloned().unwrap_or_else(|| ".".into()));
    let start = std::time::Instant::now();
    let demos = if f32_layout {
        collect_f32(steps)?
    } else {
        Demonstrations::collect(
            &mut SyntheticAtari::new(),
            &mut Cycle(0),
            "cycle",
            Budget::Steps(steps),
            0,
        )?
    };
    let dim = demos.meta.state_dim;
    println!(
        "{} transitions of {:?} ({} values each), {} episodes, collected in {:.1} s",
        demos.len(),
        demos.meta.state_shape,
        dim,
        demos.meta.episodes,
        start.elapsed().as_secs_f64()
    );
    println!(
        "states: {} ({}); next states: {} ({} of {} stored, the rest read from the states)",
        gb(demos.states.bytes() as u64),
        demos.states.encoding().name(),
        gb(demos.next_states.bytes() as u64),
        demos.next_states.stored(),
        demos.next_states.len(),
    );
    println!(
        "Demonstrations::bytes: {} (all f32 with every next state: {})",
        gb(demos.bytes() as u64),
        gb((demos.len() * dim * 8) as u64)
    );
    if let Some(peak) = peak_rss() {
        println!("peak RSS: {}", gb(peak));
    }
    if let Some(dir) = save {
        let dir = std::path::Path::new(&dir).join("frame_memory_set");
        demos.save(&dir)?;
        let size = |f: &str| std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
        println!(
            "saved to {}: states.npy {}, next_states.npy {}",
            dir.display(),
            gb(size("states.npy")),
            gb(size("next_states.npy"))
        );
        drop(demos);
        reset_peak_rss();
        let back = Demonstrations::load(&dir)?;
        println!(
            "loaded: Demonstrations::bytes {}{}",
            gb(back.bytes() as u64),
            peak_rss()
                .map(|p| format!(", peak RSS while loading {}", gb(p)))
                .unwrap_or_default()
        );
    }
    Ok(())
}
