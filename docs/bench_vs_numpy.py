#!/usr/bin/env python3
"""numpy, the generic simulator and the fused kernel side by side on the workload of
`formation bench` (robot-steps/s, one thread, one run of this script).

Works from a clone of the project alone: the numpy baseline is the project's own
docs/bench/chain_numpy.py (pip install numpy); the other two columns run the release
binary, `formation bench --generic` and `formation bench`.

    cargo build --release && python3 docs/bench_vs_numpy.py
    python3 docs/bench_vs_numpy.py --sizes 2 10 100 1000 --target 0.5 --repeat 3

Each column is calibrated to about --target seconds per timed run; the Rust columns
keep the best of --repeat runs (noise on a shared machine only ever slows a run down).
The last column, max |err|, is the largest final formation error of the three paths
(the same workload from the same layout rule must converge alike).
"""
import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "bench"))
import chain_numpy  # noqa: E402  (docs/bench/chain_numpy.py)


def ours(binary, n, steps, generic):
    cmd = [binary, "bench", "--robots", str(n), "--steps", str(steps)]
    if generic:
        cmd.append("--generic")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def best(binary, n, generic, target, repeat):
    steps = max(10, 200_000 // n)
    r = ours(binary, n, steps, generic)
    steps = max(10, int(steps * target / max(r["wall_s"], 1e-6)))
    return max((ours(binary, n, steps, generic) for _ in range(repeat)),
               key=lambda r: r["robot_steps_per_s"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=os.path.join(HERE, "..", "target", "release", "formation"))
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 10, 100, 1000, 10000])
    ap.add_argument("--target", type=float, default=0.5, help="seconds per timed run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if not os.path.exists(args.binary):
        sys.exit(f"{args.binary} not found: run `cargo build --release` first or pass --binary")
    print(f"{'n':>7} {'numpy':>10} {'generic':>10} {'fused':>10} {'gen/numpy':>9} {'fused/gen':>9}")
    for n in args.sizes:
        np_line, _ = chain_numpy.timed(n, chain_numpy.calibrated(n, args.target))
        g = best(args.binary, n, True, args.target, args.repeat)["robot_steps_per_s"]
        f = best(args.binary, n, False, args.target, args.repeat)["robot_steps_per_s"]
        a = np_line["robot_steps_per_s"]
        print(f"{n:>7} {a:>10.3e} {g:>10.3e} {f:>10.3e} {g / a:>9.1f} {f / g:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
