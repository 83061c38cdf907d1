#!/usr/bin/env python3
"""The Ray launcher end to end (tests/run-all.sh runs it): a small recipe swept by
examples/cluster/ray_sweep.py on a local Ray instance with 2 workers (4 shards, the binary
shipped through Ray) gives the report of a single-process `usn run`, byte for byte; a second
sweep resumes every shard with nothing left to run.

    .venv/bin/python tests/ray_sweep.py target/release/usn
"""

import filecmp
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

RECIPE = """
[experiment]
name = "ray-small"
seeds = [0, 1]
output = "{out}"
cache_dir = "cache"
seed = 3

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 600

[[noise]]
kind = "symmetric"
rates = [0.0, 0.3]

[[noise]]
kind = "state-dependent"
rates = [0.1, 0.4]

[[methods]]
name = "BC"
learner = "bc"
loss = "ce"
params = {{ epochs = 2, hidden = [16, 16] }}

[[methods]]
name = "BC-USN"
learner = "bc"
loss = "usn"
estimator = "ece"
params = {{ epochs = 3, hidden = [16, 16] }}

[evaluation]
episodes = 2
"""


def report_files(d):
    figures = sorted(os.listdir(os.path.join(d, "figures")))
    return ["summary.md", "summary.csv", "significance.csv"] + [f"figures/{f}" for f in figures]


def main():
    usn = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else
                          os.path.join(ROOT, "target", "release", "usn"))
    with tempfile.TemporaryDirectory() as tmp:
        recipe = os.path.join(tmp, "recipe.toml")
        with open(recipe, "w") as f:
            f.write(RECIPE.format(out=os.path.join(tmp, "single")))
        subprocess.run([usn, "run", recipe, "--threads", "1", "--no-progress"], cwd=tmp,
                       check=True, stdout=subprocess.DEVNULL)
        sweep = [sys.executable, os.path.join(ROOT, "examples", "cluster", "ray_sweep.py"),
                 recipe, "--workers", "2", "--shards", "4", "--out", os.path.join(tmp, "ray"),
                 "--usn", usn, "--ship-binary", "--workdir", "/nonexistent"]
        first = subprocess.run(sweep, cwd=tmp, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
        assert first.returncode == 0, first.stderr
        assert "4 shards on 2 Ray CPUs" in first.stderr, first.stderr
        names = report_files(os.path.join(tmp, "single"))
        assert any(n.startswith("figures/curves_") for n in names), names
        assert report_files(os.path.join(tmp, "ray")) == names
        for name in names:
            a, b = os.path.join(tmp, "single", name), os.path.join(tmp, "ray", name)
            assert filecmp.cmp(a, b, shallow=False), f"{name} differs between the runs"
        with open(os.path.join(tmp, "ray", "trials.jsonl")) as f:
            assert len(f.read().splitlines()) == 16
        # Again: each shard gets its journal back and has nothing left to run.
        again = subprocess.run(sweep, cwd=tmp, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
        assert again.returncode == 0, again.stderr
        assert again.stderr.count("0 trials run (0 failed)") == 4, again.stderr
    print("ray sweep: 2 workers, 4 shards: merged report identical to a single run; resumed")


if __name__ == "__main__":
    main()
