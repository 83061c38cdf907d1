//! Native CartPole-v1 steps per second (with the heuristic expert choosing actions, resets
//! included), reported by criterion as throughput in elements (= steps) per second.
//!
//!     cargo bench --bench cartpole_steps

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use usn_core::env::{CartPole, Env};
use usn_core::expert::CartPoleHeuristic;
use usn_core::policy::Policy;

const STEPS: u64 = 10_000;

fn steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("cartpole");
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("steps_with_heuristic", |b| {
        let mut env = CartPole::new();
        let mut expert = CartPoleHeuristic;
        let mut episode = 0;
        b.iter(|| {
            env.reset(episode).unwrap();
            for _ in 0..STEPS {
                let a = expert.act(env.observation());
                if env.step(a).unwrap().done() {
                    episode += 1;
                    env.reset(episode).unwrap();
                }
            }
        })
    });
    group.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
