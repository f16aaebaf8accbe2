#!/usr/bin/env python3
"""Measures `formation bench` beside the numpy baseline in one run and checks the
performance targets of the formation-library issue:

  * one thread: >= 10x numpy's robot-steps/s for n >= 1000, >= 300x for n = 2;
  * per-robot cost (1 / robot-steps/s) within 1.5x from n = 10 to n = 100 000;
  * two threads >= 1.7x one thread for n >= 10 000.

Each of our runs is repeated (--repeat, best kept: the machine is shared and its
noise only ever slows a run down) with about --target seconds per run.

Run from the workspace root (numpy needed: pip install numpy):
    cargo build --release && python3 docs/bench_vs_numpy.py
    python3 docs/bench_vs_numpy.py --numpy ../shared/bench/chain_numpy.py --target 1.0
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

SIZES = [2, 10, 100, 1000, 10000, 100000]


def ours(binary, n, steps, threads):
    out = subprocess.run(
        [binary, "bench", "--robots", str(n), "--steps", str(steps), "--threads", str(threads)],
        check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def best(binary, n, threads, target, repeat):
    # calibrate the step count to about `target` seconds
    steps = max(10, 2_000_000 // n)
    r = ours(binary, n, steps, threads)
    steps = max(10, int(steps * target / max(r["wall_s"], 1e-6)))
    runs = [ours(binary, n, steps, threads) for _ in range(repeat)]
    return max(runs, key=lambda r: r["robot_steps_per_s"])


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--numpy", default=os.path.join(here, "..", "..", "shared", "bench", "chain_numpy.py"))
    ap.add_argument("--binary", default=os.path.join(here, "..", "target", "release", "formation"))
    ap.add_argument("--target", type=float, default=1.0, help="seconds per timed run")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "numpy.json")
        subprocess.run([sys.executable, args.numpy, "--no-check", "--target", str(args.target),
                        "--sizes", *map(str, SIZES), "--out", out], check=True,
                       stdout=subprocess.DEVNULL)
        with open(out) as f:
            raw = json.load(f)
    numpy = {int(r["n"]): float(r["robot_steps_per_s"]) for r in raw["bench"]}

    one = {n: best(args.binary, n, 1, args.target, args.repeat) for n in SIZES}
    two = {n: best(args.binary, n, 2, args.target, args.repeat) for n in SIZES if n >= 10000}

    print(f"{'n':>7} {'numpy':>10} {'1 thread':>10} {'x numpy':>8} {'2 threads':>10} {'2T/1T':>6}")
    for n in SIZES:
        a = one[n]["robot_steps_per_s"]
        line = f"{n:>7} {numpy[n]:>10.3e} {a:>10.3e} {a / numpy[n]:>8.1f}"
        if n in two:
            b = two[n]["robot_steps_per_s"]
            line += f" {b:>10.3e} {b / a:>6.2f}"
        print(line)
    flat = [one[n]["robot_steps_per_s"] for n in SIZES if n >= 10]
    spread = max(flat) / min(flat)
    checks = [
        ("n = 2: >= 300x numpy", one[2]["robot_steps_per_s"] / numpy[2] >= 300),
        ("n >= 1000: >= 10x numpy", all(one[n]["robot_steps_per_s"] / numpy[n] >= 10 for n in SIZES if n >= 1000)),
        (f"per-robot cost spread n = 10..100000: {spread:.2f}x <= 1.5x", spread <= 1.5),
        ("2 threads >= 1.7x 1 thread for n >= 10000",
         all(two[n]["robot_steps_per_s"] / one[n]["robot_steps_per_s"] >= 1.7 for n in two)),
    ]
    for name, ok in checks:
        print(f"[{'PASS' if ok else 'FAIL'}] {name}")
    sys.exit(0 if all(ok for _, ok in checks) else 1)


if __name__ == "__main__":
    main()
