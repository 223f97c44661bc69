#!/bin/bash
# A peghole Monte Carlo sweep as a Slurm job array: one array task per shard.
#
#   sbatch deploy/slurm/sweep.sbatch                      # 4 shards of 40 runs, 1 CPU each
#   sbatch --array=0-99 --cpus-per-task=8 --export=ALL,N=100000 deploy/slurm/sweep.sbatch
#
# A task asks for one CPU, which every node has; a task runs its runs on as many threads as it
# was given CPUs. For more per task pass --cpus-per-task=C with C at most the CPUs of one node
# of the partition (`sinfo -o '%P %c'`): a larger request is never scheduled and waits with the
# reason PartitionConfig (`squeue -o '%i %T %r'`). Check a request before submitting it with
# `sbatch --test-only --cpus-per-task=C deploy/slurm/sweep.sbatch` (docs/cluster.md).
#
# Each task runs the runs whose index is K-1 modulo N (K, N from the array: `--shard auto`, see
# docs/cluster.md) and writes one JSON line per run to $OUT_DIR/shard-<task>.jsonl. The array
# may start anywhere and have a step (`--array=1-7:2`), but must be one evenly stepped range: a
# list such as `--array=1,3,7` is refused. When every task has finished, merge the files:
#
#   jobid=$(sbatch --parsable deploy/slurm/sweep.sbatch)
#   sbatch --dependency=afterok:$jobid --wrap \
#       "peghole sweep merge sweep-$jobid/shard-*.jsonl > sweep-$jobid/summary.txt"
#
# `peghole sweep merge` refuses files of different sweeps (other --n, seed, ranges, scenario or
# peghole build) and names missing or duplicated runs, so a failed task shows up there; rerun
# it with `sbatch --array=<task> …` and the same SWEEP_ID.
#
#SBATCH --job-name=peghole-sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=512M
#SBATCH --time=01:00:00
#SBATCH --output=peghole-sweep-%A_%a.log

set -euo pipefail

# Every task of one sweep must run the same peghole build: put it on a shared filesystem.
PEGHOLE=${PEGHOLE:-peghole}
# The sweep: every task must be given the same values (the merge checks that they were).
N=${N:-40}
SEED=${SEED:-0}
SCENARIO_ARGS=()
if [[ -n "${SCENARIO:-}" ]]; then
    SCENARIO_ARGS=(--scenario "$SCENARIO")
fi
SWEEP_ID=${SWEEP_ID:-${SLURM_ARRAY_JOB_ID}}
OUT_DIR=${OUT_DIR:-sweep-${SWEEP_ID}}
mkdir -p "$OUT_DIR"

# One worker thread per CPU the task was given: rayon would otherwise size its pool from every
# CPU it sees, which is the whole node where Slurm does not confine the task to its CPU set.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

# (`${a[@]+"${a[@]}"}`: an empty array under `set -u` in bash before 4.4.)
srun --ntasks=1 "$PEGHOLE" sweep --sim --n "$N" --seed "$SEED" ${SCENARIO_ARGS[@]+"${SCENARIO_ARGS[@]}"} \
    --shard auto --out "$OUT_DIR/shard-${SLURM_ARRAY_TASK_ID}.jsonl"
