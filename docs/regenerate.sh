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
# the safety filter's swap (README: Safety)
cargo run --release --quiet -- run scenarios/swap.ron --out out/swap
cp out/swap/trajectory.png docs/guide/src/images/swap-trajectory.png
cp out/swap/replay.gif docs/guide/src/images/swap-replay.gif
echo "Wrote docs/guide/src/images/swap-{trajectory.png,replay.gif}"
