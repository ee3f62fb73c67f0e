#!/bin/sh
# A sweep spread over a Slurm job array: task I of N runs shard I/N, and a
# dependent job merges them. Submit from the repository root after
# `cargo build --release` (Slurm opens the log before the job starts, so
# create sweep-out/ first):
#   mkdir -p sweep-out
#   jobid=$(sbatch --parsable --array=1-8 scenarios/sweeps/slurm-array.sh)
#   sbatch --dependency=afterok:$jobid --wrap \
#     'target/release/gridpoll merge sweep-out/window-*.json --json sweep-out/window.json --csv sweep-out/window.csv --plot sweep-out/window.png'
# A task that is pre-empted, requeued or killed at its time limit starts
# again with the same command: --resume continues the shard from its journal
# (sweep-out/window-I.json.journal), so finished points are not recomputed
# and the outputs are byte-identical to an uninterrupted run's; a task that
# had finished does nothing. --force only lets a first run replace stale
# outputs of an older sweep. The binary is $GRIDPOLL (exported to the
# tasks by sbatch), or the release build.
#SBATCH --job-name=gridpoll-sweep
#SBATCH --cpus-per-task=4
#SBATCH --output=sweep-out/slurm-%A_%a.log
#SBATCH --open-mode=append
#SBATCH --requeue
set -eu
mkdir -p sweep-out
exec "${GRIDPOLL:-target/release/gridpoll}" sweep scenarios/paper.toml \
  --set schedule.window=1:8:1 --set 'sensors[2].R[0][0]=0.5,1,2,4' \
  --schedulers round-robin,greedy,sliding --runs 2000 \
  --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --json "sweep-out/window-${SLURM_ARRAY_TASK_ID}.json" --resume --force
