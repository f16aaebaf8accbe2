#!/bin/bash
# The shards of the sweep scenarios/paper-sweep.ron (3 gain scales × 3 control periods,
# RUNS seeded runs per grid point) as a Slurm job array: task j of the array does shard j
# of 8 (`formation montecarlo` reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and
# SLURM_ARRAY_TASK_COUNT) and writes its files into $OUT/shards. Merge them afterwards
# with paper-sweep-merge.sbatch (submit.sh submits both, the merge after every task).
#
# Submit from the repository's root (the job starts in the folder it was submitted from):
#   sbatch docs/cluster/slurm/paper-sweep.sbatch
# Change the number of shards by changing --array only (0-15 for 16 shards, or 1-16).
# A task that fails or is pre-empted leaves no half file: resubmit just it
# (sbatch --array=5 ...); a shard run twice writes the same bytes.
#
#SBATCH --job-name=paper-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --mem=1G
#SBATCH --time=02:00:00
#SBATCH --output=paper-sweep-%A_%a.log

set -euo pipefail

FORMATION=${FORMATION:-formation}     # the formation binary (cargo install --path cli)
SCENARIO=${SCENARIO:-scenarios/paper-sweep.ron}
RUNS=${RUNS:-1000}                    # runs per grid point (9 grid points)
SEED=${SEED:-0}
OUT=${OUT:-out/paper-sweep}

"$FORMATION" montecarlo "$SCENARIO" --runs "$RUNS" --seed "$SEED" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" --out "$OUT/shards"
