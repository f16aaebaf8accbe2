#!/bin/bash
# Runs the shards of scenarios/paper-sweep.ron as an Indexed Job, waits for all of them,
# then runs the merge Job and waits for it.
set -euo pipefail
here=$(dirname "$0")
kubectl apply -f "$here/paper-sweep-shards.yaml"
kubectl wait --for=condition=complete --timeout=6h job/paper-sweep-shards
kubectl apply -f "$here/paper-sweep-merge.yaml"
kubectl wait --for=condition=complete --timeout=1h job/paper-sweep-merge
