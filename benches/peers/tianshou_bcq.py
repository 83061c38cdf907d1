"""usn's discrete BCQ + ICM against tianshou's, on the same demonstrations, one thread each.

Runs `usn run` on a one-method recipe (BCQ_ICM, CE, clean labels: ε = 0) on native
CartPole-v0 with the DQN expert of examples/recipes/cartpole-bcq.toml, then trains tianshou's
`DiscreteBCQ` wrapped in its `ICMOffPolicyWrapper` on exactly the demonstrations usn collected
(read from usn's cache: states.npy, actions.npy, next_states.npy, terminated.npy,
truncated.npy; the stored rewards are replaced by zeros, as usn never reads them), with the
same settings (hidden [64, 64], lr 3e-4, batch 64, τ = 0.3, target every 320 updates, penalty
1e-2, ICM feature net 4 → 64 → 64, models with one hidden layer of 64, reward scale 0.01,
forward weight 0.2), for the same number of updates. Prints updates per second (training
only for tianshou; usn's whole trial, evaluation included, so its figure is a lower bound)
and the greedy return over 10 episodes of gymnasium CartPole-v0.

    python3 -m venv /tmp/peers && /tmp/peers/bin/pip install -r benches/peers/requirements-tianshou.txt
    cargo build --release
    /tmp/peers/bin/python benches/peers/tianshou_bcq.py [--updates 5000] [--seeds 3]
"""
import argparse
import json
import pathlib
import subprocess
import tempfile
import time

import gymnasium as gym
import numpy as np
import torch

REPO = pathlib.Path(__file__).resolve().parents[2]

RECIPE = """
[experiment]
name = "peer-bcq"
seeds = {seeds}
output = "{out}"
cache_dir = "{cache}"
threads = 1

[env]
id = "CartPole-v0"

[expert]
kind = "dqn"
params = {{ hidden = [256, 256], lr = 2.3e-3, batch_size = 64, buffer = 100000, learning_starts = 1000, gamma = 0.99, target_update = 10, train_freq = 256, gradient_steps = 128, epsilon_end = 0.04, epsilon_fraction = 0.16, train_steps = 50000, checkpoint_every = 2500, min_return = 195.0 }}

[demonstrations]
steps = 10000
seed = 0

[[noise]]
kind = "symmetric"
rates = [0.0]

[[methods]]
name = "BCQ_ICM"
learner = "bcq"
loss = "ce"
params = {{ updates = {updates} }}

[evaluation]
episodes = 10
"""


def run_usn(updates, seeds, work, cache):
    recipe = work / "peer-bcq.toml"
    recipe.write_text(
        RECIPE.format(seeds=list(range(seeds)), out=work / "out", cache=cache, updates=updates)
    )
    subprocess.run(
        [str(REPO / "target/release/usn"), "run", "--no-progress", "--threads", "1", str(recipe)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    trials = [json.loads(l) for l in (work / "out/trials.jsonl").read_text().splitlines()]
    return [(updates / t["seconds"], t["return_mean"]) for t in trials]


def demos_dir(cache):
    for meta in sorted((cache / "demos").glob("*/meta.json")):
        m = json.loads(meta.read_text())
        if m["env_id"] == "CartPole-v0" and m["expert_id"] == "dqn" and m["steps"] == 10000:
            return meta.parent
    raise SystemExit(f"no CartPole-v0 DQN demonstrations in {cache}/demos")


def run_tianshou(updates, seed, demos):
    from tianshou.algorithm import DiscreteBCQ
    from tianshou.algorithm.imitation.discrete_bcq import DiscreteBCQPolicy
    from tianshou.algorithm.modelbased.icm import ICMOffPolicyWrapper
    from tianshou.algorithm.optim import AdamOptimizerFactory
    from tianshou.data import Batch, ReplayBuffer
    from tianshou.utils.net.common import MLP, Net
    from tianshou.utils.net.discrete import IntrinsicCuriosityModule
    from tianshou.utils.torch_utils import policy_within_training_step

    torch.manual_seed(seed)
    np.random.seed(seed)
    obs = np.load(demos / "states.npy")
    act = np.load(demos / "actions.npy").astype(np.int64)
    obs_next = np.load(demos / "next_states.npy")
    terminated = np.load(demos / "terminated.npy")
    truncated = np.load(demos / "truncated.npy")
    n = len(act)
    buffer = ReplayBuffer.from_data(
        obs=obs,
        act=act,
        rew=np.zeros(n, dtype=np.float32),
        terminated=terminated,
        truncated=truncated,
        done=terminated | truncated,
        obs_next=obs_next,
    )
    env = gym.make("CartPole-v0")
    q_net = Net(state_shape=4, action_shape=2, hidden_sizes=[64, 64])
    imitator = Net(state_shape=4, action_shape=2, hidden_sizes=[64, 64])
    policy = DiscreteBCQPolicy(
        model=q_net,
        imitator=imitator,
        unlikely_action_threshold=0.3,
        action_space=env.action_space,
    )
    bcq = DiscreteBCQ(
        policy=policy,
        optim=AdamOptimizerFactory(lr=3e-4),
        gamma=0.99,
        target_update_freq=320,
        imitation_logits_penalty=1e-2,
    )
    feature_net = MLP(input_dim=4, output_dim=64, hidden_sizes=[64])
    icm_net = IntrinsicCuriosityModule(
        feature_net=feature_net, feature_dim=64, action_dim=2, hidden_sizes=[64]
    )
    algo = ICMOffPolicyWrapper(
        wrapped_algorithm=bcq,
        model=icm_net,
        optim=AdamOptimizerFactory(lr=3e-4),
        lr_scale=1.0,
        reward_scale=0.01,
        forward_loss_weight=0.2,
    )
    start = time.perf_counter()
    with policy_within_training_step(policy):
        for _ in range(updates):
            algo.update(buffer, 64)
    seconds = time.perf_counter() - start
    policy.eval()
    returns = []
    with torch.no_grad():
        for ep in range(10):
            o, _ = env.reset(seed=1_000_000 + ep)
            total, done = 0.0, False
            while not done:
                a = policy(Batch(obs=o[None], info=[None])).act[0]
                o, r, term, trunc, _ = env.step(int(a))
                total += r
                done = term or trunc
            returns.append(total)
    return updates / seconds, float(np.mean(returns))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--updates", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cache", default=str(REPO / ".usn-cache"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    cache = pathlib.Path(args.cache).resolve()
    with tempfile.TemporaryDirectory() as work:
        ours = run_usn(args.updates, args.seeds, pathlib.Path(work), cache)
    demos = demos_dir(cache)
    theirs = [run_tianshou(args.updates, s, demos) for s in range(args.seeds)]
    for name, rows in (("usn", ours), ("tianshou", theirs)):
        ups = [u for u, _ in rows]
        rets = [r for _, r in rows]
        print(
            f"{name:9s} {args.updates} updates: {np.mean(ups):8.0f} updates/s "
            f"(per seed {', '.join(f'{u:.0f}' for u in ups)}); greedy return "
            f"{np.mean(rets):.1f} ± {np.std(rets, ddof=1) if len(rets) > 1 else 0:.1f}"
        )
    print(f"ratio (usn / tianshou updates per second): {np.mean([u for u, _ in ours]) / np.mean([u for u, _ in theirs]):.1f}")


if __name__ == "__main__":
    main()
