#!/bin/bash
# Submits the shards of scenarios/paper-sweep.ron as a job array, then the merge to run
# once every task of the array has succeeded. Run from the repository's root; the
# variables FORMATION, RUNS, SEED and OUT are passed on to both jobs.
set -euo pipefail
here=$(dirname "$0")
array=$(sbatch --parsable --export=ALL "$here/paper-sweep.sbatch")
sbatch --export=ALL --dependency="afterok:${array%%;*}" "$here/paper-sweep-merge.sbatch"
