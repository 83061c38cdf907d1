//! PPO on native CartPole-v1 (issue 12's performance figures):
//!
//! - `ppo/rollout_8_envs`: environment steps per second of PPO's rollouts with 8 copies
//!   stepped together (the paper's 128 steps each; actions sampled from the actor), reported
//!   as throughput in elements (= steps) per second;
//! - `ppo_solve/cartpole_seeds_0_to_4`: the wall time for PPO (rl-baselines3-zoo's
//!   settings) to reach a greedy mean return ≥ 475 over 10 episodes from the environment's
//!   reward, checked every 20 iterations (5,120 steps), once for each of the seeds 0–4 (one
//!   iteration solves all five). `benches/peers/sb3_ppo.py` times stable-baselines3 on the
//!   same task and prints the ratios.
//!
//!     RAYON_NUM_THREADS=1 cargo bench --bench ppo

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use usn_core::env::{CartPole, Env};
use usn_core::eval::{evaluate, mean_std};
use usn_core::rl::ppo::{Ppo, PpoConfig};
use usn_core::rl::VecEnv;

fn envs(seed: u64) -> VecEnv {
    let envs: Vec<Box<dyn Env>> = (0..8)
        .map(|_| Box::new(CartPole::new()) as Box<dyn Env>)
        .collect();
    VecEnv::from_envs(envs, seed).unwrap()
}

/// Train until solved; the number of environment steps it took.
fn solve(seed: u64) -> usize {
    let mut ppo = Ppo::new(PpoConfig::rl_zoo_cartpole(), envs(seed), seed).unwrap();
    let seeds: Vec<u64> = (1000..1010).collect();
    for it in 1..=400 {
        let rollout = ppo.collect().unwrap();
        ppo.update(&rollout, &rollout.env_rewards).unwrap();
        if it % 20 == 0 {
            let mut policy = ppo.model().actor.greedy_policy();
            let r = mean_std(&evaluate(&mut CartPole::new(), policy.as_mut(), &seeds).unwrap()).0;
            if r >= 475.0 {
                return it * 256;
            }
        }
    }
    panic!("PPO did not solve CartPole in 400 iterations");
}

fn ppo(c: &mut Criterion) {
    // As `usn run` trains with `arithmetic = "native"` (the mode of the figures recorded in
    // docs/src/performance.md; the portable default's cost is `portable_cost`'s): network
    // arithmetic with subnormals flushed to zero.
    usn_core::nn::with_arithmetic(usn_core::nn::Arithmetic::Native, || {
        usn_core::nn::with_subnormals_flushed(|| ppo_all(c))
    });
}

fn ppo_all(c: &mut Criterion) {
    let mut group = c.benchmark_group("ppo");
    let cfg = PpoConfig::default();
    group.throughput(Throughput::Elements((cfg.n_envs * cfg.n_steps) as u64));
    let mut agent = Ppo::new(cfg, envs(0), 0).unwrap();
    group.bench_function("rollout_8_envs", |b| b.iter(|| agent.collect().unwrap()));
    group.finish();
    let mut group = c.benchmark_group("ppo_solve");
    group.sample_size(10);
    group.bench_function("cartpole_seeds_0_to_4", |b| {
        b.iter(|| (0..5).map(solve).sum::<usize>())
    });
    group.finish();
}

criterion_group!(benches, ppo);
criterion_main!(benches);
