"""The 20-epoch BC run of `benches/bc_run.rs` in PyTorch, one thread, against usn's.

The same method (method §4–§5): 50 000 synthetic states of LunarLander's shape (|S| = 8, |A| = 4;
standard normal, labels = argmax of a random linear teacher, 20 % flipped to another action),
the paper's 8→32→32→32→4 ReLU MLP, Adam (lr 1e-3), batch 64, shuffled every epoch, 20 epochs
(15 640 steps), with CE and with USN (ECE with 15 equal-width bins on the batch, B_N =
⌊B(1 − U)⌋ largest losses, uniform complementary labels, soft targets with α = 0.01,
λ_neg = 1, (Σ L_pos + λ Σ L_neg)/B), per-epoch mean loss kept as usn keeps it. Then, unless
`--torch-only`, runs `cargo bench --bench bc_run` (one thread) and prints the ratios, in both
floating-point modes: usn as `usn run` trains (subnormals flushed to zero) against PyTorch with
`torch.set_flush_denormal(True)`, and both with IEEE arithmetic (usn's `…_ieee` benches,
PyTorch's default).

    python3 -m venv /tmp/peers && /tmp/peers/bin/pip install -r benches/peers/requirements-torch.txt
    /tmp/peers/bin/python benches/peers/torch_bc.py [--repeats 5] [--torch-only]
"""
import argparse
import os
import pathlib
import re
import statistics
import subprocess
import time

import numpy as np
import torch
import torch.nn.functional as F

REPO = pathlib.Path(__file__).resolve().parents[2]


def synthetic(n=50_000, d=8, k=4, flip=0.2, seed=7):
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((d, k))
    s = rng.standard_normal((n, d)).astype(np.float32)
    y = (s @ w).argmax(1)
    flipped = rng.random(n) < flip
    y = np.where(flipped, (y + rng.integers(1, k, n)) % k, y)
    return torch.from_numpy(s), torch.from_numpy(y.astype(np.int64))


def ece(p, y, bins=15):
    conf, pred = p.max(1)
    b = torch.clamp(torch.ceil(conf * bins).long() - 1, 0, bins - 1)
    total = torch.zeros((), dtype=p.dtype)
    for i in range(bins):
        m = b == i
        n = int(m.sum())
        if n:
            acc = (pred[m] == y[m]).float().mean()
            total = total + n / len(y) * (acc - conf[m].mean()).abs()
    return float(total.clamp(1e-6, 1 - 1e-6))


def usn_loss(logits, y, k, gen, alpha=0.01, lam=1.0):
    bsz = len(y)
    l_pos = F.cross_entropy(logits, y, reduction="none")
    p = logits.softmax(1)
    u = ece(p.detach(), y)
    b_n = int(bsz * (1 - u))
    sel = torch.argsort(l_pos.detach())[bsz - b_n:]
    comp = (y[sel] + torch.randint(1, k, (b_n,), generator=gen)) % k
    soft = torch.full((b_n, k), alpha / k)
    soft[torch.arange(b_n), comp] += 1 - alpha
    l_neg = -(soft * torch.log(torch.clamp(1 - p[sel], min=1e-7))).sum(1)
    return (l_pos.sum() + lam * l_neg.sum()) / bsz


def run(states, labels, loss_name, seed=1, epochs=20, batch=64):
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    k = 4
    model = torch.nn.Sequential(
        torch.nn.Linear(8, 32), torch.nn.ReLU(),
        torch.nn.Linear(32, 32), torch.nn.ReLU(),
        torch.nn.Linear(32, 32), torch.nn.ReLU(),
        torch.nn.Linear(32, k),
    )
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    n = len(labels)
    epoch_losses = []
    for _ in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total, steps = 0.0, 0
        for start in range(0, n, batch):
            idx = perm[start:start + batch]
            x, y = states[idx], labels[idx]
            logits = model(x)
            loss = F.cross_entropy(logits, y) if loss_name == "ce" else usn_loss(logits, y, k, gen)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item()
            steps += 1
        epoch_losses.append(total / steps)
    return epoch_losses


def usn_bench():
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    out = subprocess.run(
        ["cargo", "bench", "--bench", "bc_run", "--", "--warm-up-time", "1", "--measurement-time", "20"],
        cwd=REPO, env=env, check=True, capture_output=True, text=True,
    ).stdout
    times = {}
    for name, value, unit in re.findall(r"bc_run_20_epochs_50k/(\w+)\s+time:\s+\[\S+ \S+ (\S+) (\w+)", out):
        times[name] = float(value) * {"s": 1.0, "ms": 1e-3}[unit]
    return times


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--torch-only", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    states, labels = synthetic()
    torch_times = {}
    for flush in (True, False):
        torch.set_flush_denormal(flush)
        mode = "flushed" if flush else "ieee"
        for name in ("ce", "usn"):
            times = []
            for r in range(args.repeats):
                start = time.perf_counter()
                losses = run(states, labels, name, seed=r)
                times.append(time.perf_counter() - start)
            torch_times[name, mode] = statistics.median(times)
            print(f"torch {name} ({mode}): median {torch_times[name, mode]:.2f} s over "
                  f"{args.repeats} runs (epoch loss {losses[0]:.3f} → {losses[-1]:.3f})")
    torch.set_flush_denormal(False)
    if args.torch_only:
        return
    ours = usn_bench()
    for name, key in (("ce", "ce"), ("usn", "usn_ece")):
        for mode, suffix in (("flushed", ""), ("ieee", "_ieee")):
            us = ours[key + suffix]
            print(f"usn {name} ({mode}): {us:.2f} s (criterion median); ratio torch/usn = "
                  f"{torch_times[name, mode] / us:.1f}×")

if __name__ == "__main__":
    main()
