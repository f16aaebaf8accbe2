#!/usr/bin/env bash
# Regenerates the pictures of the paper's experiment shown in the README:
# runs `formation paper` (the embedded scenarios/paper.ron) and copies its PNGs here.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --quiet -- paper --out out/paper
for f in trajectory errors commands; do
    cp "out/paper/$f.png" "docs/guide/src/images/paper-$f.png"
done
echo "Wrote docs/guide/src/images/paper-{trajectory,errors,commands}.png"
