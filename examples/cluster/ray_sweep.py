#!/usr/bin/env python3
"""Run a usn recipe as a sharded sweep on Ray: one Ray task per shard runs
`usn run RECIPE --shard K/N` in a scratch folder of whichever node it lands on, and returns the
shard's journal (trials.jsonl and the files next to it) to the driver, which writes it under
OUT/shards/shard-K-of-N/ and merges the shards with `usn merge`. No shared filesystem is needed:
the recipe travels as text, the results as bytes, and (with --ship-binary) the usn binary itself
through Ray's object store.

Re-running the same command resumes: each task is handed the journal its shard already has in
OUT/shards/, so it runs only the missing trials.

    pip install -r examples/cluster/requirements-ray.txt
    # a local Ray instance with 2 worker CPUs:
    python examples/cluster/ray_sweep.py examples/recipes/cartpole-bc.toml --workers 2
    # an existing cluster (`ray start --head` ...), 64 shards:
    python examples/cluster/ray_sweep.py recipe.toml --address auto --shards 64 --ship-binary

Relative paths in the recipe (`cache_dir`, plugin files) are taken from --workdir on the worker
(default: the driver's current folder when it exists there, else the task's scratch folder).
Without a shared cache, each node collects the demonstrations (deterministically, the same) into
its own cache; with one, run `usn prepare RECIPE` first so that the shards only read it.
"""

import argparse
import os
import re
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import time

try:
    import tomllib
except ImportError:  # Python < 3.11
    tomllib = None

import ray

# What a shard's output folder holds that the merge needs.
SHIPPED = ("trials.jsonl", "recipe.toml", "demonstrations.json", "shard.json")


@ray.remote(max_retries=2)
def run_shard(recipe_text, recipe_name, k, n, threads, usn, binary, prior, workdir):
    """Run shard k of n in a scratch folder; return its files, exit status and stderr tail."""
    scratch = tempfile.mkdtemp(prefix=f"usn-shard-{k}-of-{n}-")
    try:
        if binary is not None:
            usn = os.path.join(scratch, "usn")
            with open(usn, "wb") as f:
                f.write(binary)
            os.chmod(usn, stat.S_IRWXU)
        recipe = os.path.join(scratch, recipe_name)
        with open(recipe, "w", encoding="utf-8") as f:
            f.write(recipe_text)
        out = os.path.join(scratch, "out")
        os.makedirs(out)
        if prior is not None:
            with open(os.path.join(out, "trials.jsonl"), "wb") as f:
                f.write(prior)
        cmd = [usn, "run", recipe, "--shard", f"{k}/{n}", "--output", out,
               "--threads", str(threads), "--no-progress"]
        start = time.time()
        proc = subprocess.run(
            cmd,
            cwd=workdir if workdir and os.path.isdir(workdir) else scratch,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        files = {}
        for name in SHIPPED:
            path = os.path.join(out, name)
            if os.path.isfile(path):
                with open(path, "rb") as f:
                    files[name] = f.read()
        return {
            "shard": k,
            "returncode": proc.returncode,
            "stderr": proc.stderr[-4000:],
            "files": files,
            "host": socket.gethostname(),
            "seconds": time.time() - start,
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def default_usn():
    here = os.path.dirname(os.path.abspath(__file__))
    built = os.path.join(here, "..", "..", "target", "release", "usn")
    return os.path.abspath(built) if os.path.isfile(built) else (shutil.which("usn") or "usn")


def recipe_output(text, path):
    if tomllib is None:
        sys.exit(f"{path}: Python 3.11+ reads the recipe's output folder; pass --out")
    try:
        return tomllib.loads(text)["experiment"]["output"]
    except (tomllib.TOMLDecodeError, KeyError) as e:
        sys.exit(f"{path}: cannot read `experiment.output` ({e}); pass --out")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("recipe")
    p.add_argument("--workers", type=int, default=None,
                   help="CPUs of the local Ray instance started here (default: every core); "
                        "ignored with --address")
    p.add_argument("--address", default=None,
                   help="join an existing Ray cluster (e.g. `auto`) instead of starting one")
    p.add_argument("--shards", type=int, default=None,
                   help="number of shards N (default: one per worker CPU / --threads)")
    p.add_argument("--threads", type=int, default=1,
                   help="threads per shard (each task asks Ray for this many CPUs)")
    p.add_argument("--out", default=None,
                   help="merged output folder (default: the recipe's experiment.output)")
    p.add_argument("--usn", default=default_usn(), help="the usn binary (on the workers)")
    p.add_argument("--ship-binary", action="store_true",
                   help="send the driver's usn binary to the workers through Ray (same OS and "
                        "CPU architecture)")
    p.add_argument("--workdir", default=os.getcwd(),
                   help="folder the shards run in on the workers (recipe-relative paths)")
    args = p.parse_args()

    with open(args.recipe, encoding="utf-8") as f:
        text = f.read()
    out = args.out or recipe_output(text, args.recipe)
    if args.threads < 1:
        sys.exit("--threads must be at least 1")
    # Check the recipe (and a bad --shards) here, before any task starts.
    check = subprocess.run([args.usn, "validate", args.recipe], capture_output=True, text=True)
    if check.returncode != 0:
        sys.exit(check.stderr.strip() or f"{args.usn} validate failed")
    found = re.search(r"ok — (\d+) trials", check.stdout)
    trials = int(found.group(1)) if found else None
    if args.shards is not None and not 1 <= args.shards <= (trials or args.shards):
        sys.exit(f"--shards {args.shards}: expected 1 to {trials} (the recipe's trials)")

    if args.address:
        ray.init(address=args.address, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    n = args.shards or min(max(1, cpus // args.threads), trials or cpus)
    binary = None
    if args.ship_binary:
        with open(args.usn, "rb") as f:
            binary = ray.put(f.read())

    shards_dir = os.path.join(out, "shards")
    tasks = {}
    start = time.time()
    for k in range(1, n + 1):
        prior_path = os.path.join(shards_dir, f"shard-{k}-of-{n}", "trials.jsonl")
        prior = None
        if os.path.isfile(prior_path):
            with open(prior_path, "rb") as f:
                prior = f.read()
        ref = run_shard.options(num_cpus=args.threads).remote(
            text, os.path.basename(args.recipe), k, n, args.threads, args.usn, binary, prior,
            args.workdir)
        tasks[ref] = k
    print(f"{n} shards on {cpus} Ray CPUs ({args.threads} thread(s) each)", file=sys.stderr)

    failed = []
    pending = list(tasks)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        k = tasks[done[0]]
        try:
            res = ray.get(done[0])
        except Exception as e:  # the task itself died (node lost, retries exhausted)
            failed.append(k)
            print(f"shard {k}/{n}: the Ray task failed: {e}", file=sys.stderr)
            continue
        dest = os.path.join(shards_dir, f"shard-{k}-of-{n}")
        os.makedirs(dest, exist_ok=True)
        for name, data in res["files"].items():
            tmp = os.path.join(dest, f".{name}.tmp-{os.getpid()}")
            with open(tmp, "wb") as f:
                f.write(data)
            os.replace(tmp, os.path.join(dest, name))
        last = res["stderr"].strip().splitlines()[-1:] or ["(no output)"]
        print(f"shard {k}/{n} on {res['host']}: {res['seconds']:.1f} s: {last[0]}",
              file=sys.stderr)
        if res["returncode"] != 0:
            failed.append(k)
            print(res["stderr"], file=sys.stderr)
    ray.shutdown()
    print(f"all shards back in {time.time() - start:.1f} s", file=sys.stderr)

    dirs = [os.path.join(shards_dir, f"shard-{k}-of-{n}") for k in range(1, n + 1)
            if os.path.isfile(os.path.join(shards_dir, f"shard-{k}-of-{n}", "trials.jsonl"))]
    if not dirs:
        sys.exit("no shard returned any trial")
    merge = subprocess.run([args.usn, "merge", out, *dirs, "--recipe", args.recipe])
    if failed:
        print(f"shards {', '.join(f'{k}/{n}' for k in sorted(failed))} failed; run this again "
              "to resume them", file=sys.stderr)
    sys.exit(merge.returncode or (1 if failed else 0))


if __name__ == "__main__":
    main()
