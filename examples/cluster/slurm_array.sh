#!/usr/bin/env bash
# A usn sweep as a Slurm job array: one array task per shard, on a shared filesystem.
#
#   usn prepare examples/recipes/cartpole-bc.toml             # once: demonstrations, experts
#   sbatch --array=0-15 examples/cluster/slurm_array.sh examples/recipes/cartpole-bc.toml 16
#   # when every task has ended (or: sbatch --dependency=afterany:<jobid> ...):
#   usn merge runs/cartpole-bc runs/cartpole-bc/shards/shard-*-of-16
#
# Each task runs `usn run RECIPE --shards N`, which reads its shard from $SLURM_ARRAY_TASK_ID
# (shard = (id - $SLURM_ARRAY_TASK_MIN) / $SLURM_ARRAY_TASK_STEP + 1, so --array=0-15 and
# --array=1-16 both give shards 1..16; $SLURM_ARRAY_TASK_COUNT must equal N) and writes
# <experiment.output>/shards/shard-K-of-N/. A task that is killed or times out is resumed by
# resubmitting that index (`sbatch --array=5 ...`): finished trials are kept.
#SBATCH --job-name=usn-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=04:00:00
#SBATCH --output=usn-sweep-%A_%a.log
set -euo pipefail
recipe=${1:?usage: sbatch --array=0-<N-1> slurm_array.sh RECIPE N}
shards=${2:?usage: sbatch --array=0-<N-1> slurm_array.sh RECIPE N}
usn=${USN:-usn}
exec "$usn" run "$recipe" --shards "$shards" --threads "${SLURM_CPUS_PER_TASK:-1}" --no-progress
