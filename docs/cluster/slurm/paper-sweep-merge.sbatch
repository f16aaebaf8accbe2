#!/bin/bash
# The merge step of paper-sweep.sbatch: checks that every shard in $OUT/shards is there
# once and of one study, then writes $OUT/runs.csv, summary.json and sweep.csv (byte for
# byte as one process would) and the pictures. Exit status 2, and nothing written, when a
# shard is missing, duplicated or of another study. submit.sh runs it after the array.
#
#SBATCH --job-name=paper-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=paper-sweep-merge-%j.log

set -euo pipefail

FORMATION=${FORMATION:-formation}
OUT=${OUT:-out/paper-sweep}

"$FORMATION" montecarlo merge "$OUT" "$OUT/shards"
