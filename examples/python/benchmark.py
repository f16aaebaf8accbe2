#!/usr/bin/env python3
"""Benchmark (not a test): the Python overhead of `ControlLoop.update`, and a paper run.

- `ControlLoop.update` for 2 and for 100 robots called from Python (a new commands array
  per call, and with `out=`), against the same update in Rust alone
  (`ControlLoop.time_updates`): the difference is what Python adds per call.
- The 30 s paper run from Python (`Scenario.paper().run()`) against the command line
  (`formation run scenarios/paper.ron --no-plots`, process start and files included).

    python examples/python/benchmark.py [--formation-bin PATH]
"""

import argparse
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import formation

REPO = Path(__file__).resolve().parents[2]


def chain_scenario(n):
    robots = ",\n".join(
        f'        (model: Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12), initial: (x: {-1.0 * i}, y: {0.1 * (i % 2)}, psi: 0.0))'
        for i in range(n)
    )
    shape = ", ".join(["ConstantRate(value: 1.0), ConstantRate(value: 3.141592653589793)"] * (n - 1))
    return f"""Scenario(
    name: "chain{n}",
    robots: [
{robots}
    ],
    formation: Chain(robots: {n}, zeta: 0.0),
    desired: Path(path: Circle(center: (0.0, 0.0), radius: 40.0, omega: 0.005, phase: 0.0), reference: 0, shape: [{shape}]),
    k1: Diagonal([{", ".join(["0.25"] * (2 * n))}]),
    k2: Diagonal([{", ".join(["1.0"] * (2 * n))}]),
    control_period: 0.05,
    dt: 0.005,
    duration: 10.0,
    settle_time: 5.0,
    limits: Some((u_max: 0.75, w_max: 1.745)),
)"""


def bench_update(sc, calls, repeats=9):
    """Median seconds per call of: update from Python (new array), update from Python with
    `out=`, the same updates in Rust alone; interleaved on one loop, so the three see the
    same states, times and machine load."""
    loop = formation.ControlLoop(sc)
    states = np.ascontiguousarray(sc.run().states[0])
    T = loop.control_period
    out = np.empty((sc.robots, 2))
    t = 0.0
    new, into, rust = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            t += T
            loop.update(t, states)
        new.append((time.perf_counter() - t0) / calls)
        t0 = time.perf_counter()
        for _ in range(calls):
            t += T
            loop.update(t, states, out=out)
        into.append((time.perf_counter() - t0) / calls)
        rust.append(loop.time_updates(states, calls, t0=t + T))
        t += (calls + 1) * T
    return statistics.median(new), statistics.median(into), statistics.median(rust)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--formation-bin", default=None, help="the formation binary (default: target/release/formation)")
    args = ap.parse_args()
    print(f"{'robots':>6} {'python, new array':>18} {'python, out=':>14} {'rust alone':>12} {'overhead':>10}")
    for n, calls in [(2, 20000), (100, 2000)]:
        sc = formation.Scenario.paper() if n == 2 else formation.Scenario.from_str(chain_scenario(n), f"chain{n}")
        py_new, py_out, rust = bench_update(sc, calls)
        print(
            f"{n:>6} {py_new * 1e6:>15.2f} µs {py_out * 1e6:>11.2f} µs {rust * 1e6:>9.2f} µs"
            f" {(py_out - rust) * 1e6:>7.2f} µs  (new array: {(py_new - rust) * 1e6:.2f} µs)"
        )
    sc = formation.Scenario.paper()
    py_run = min(_timed(sc.run) for _ in range(5))
    print(f"30 s paper run from Python (Scenario.paper().run()): {py_run * 1e3:.1f} ms")
    exe = Path(args.formation_bin) if args.formation_bin else REPO / "target" / "release" / "formation"
    if not exe.is_file() and shutil.which("formation"):
        exe = Path(shutil.which("formation"))
    if exe.is_file():
        with tempfile.TemporaryDirectory() as d:
            cmd = [str(exe), "run", str(REPO / "scenarios" / "paper.ron"), "--no-plots", "--out", d]
            cli = min(_timed(lambda: subprocess.run(cmd, check=True, capture_output=True)) for _ in range(5))
        print(f"30 s paper run from the CLI ({exe.name} run --no-plots, files written): {cli * 1e3:.1f} ms")
    else:
        print("(no formation binary found: pass --formation-bin to time the CLI)")


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
