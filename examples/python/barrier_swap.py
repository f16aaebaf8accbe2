"""A Robotarium-style antipodal swap through formation's barrier certificate, and its cost.

A Robotarium script switches by changing one import:

    # from rps.utilities.barrier_certificates import create_single_integrator_barrier_certificate
    from formation import create_single_integrator_barrier_certificate

Robots on a circle each drive to the opposite point with the Robotarium's
single-integrator position controller (dxi = goal - x, gain 1), the certificate makes the
velocities safe (defaults: safety radius 0.17 m, gain 100, h^3, 0.2 m/s), and x += T dxi
with the Robotarium's period T = 0.033 s, for at most 60 s. Printed per team size and
bias: the median and 99th percentile of one certificate call from Python (all calls, and
the calls that solved the QP), the smallest distance between robots, and whether every
robot arrived (within 0.02 m of its goal) or the team froze (every robot slower than
1 mm/s for 2 s before arriving: a deadlock).

    python examples/python/barrier_swap.py [--robots 8 20 50] [--seconds 60]
"""

import argparse
import time

import numpy as np

from formation import create_single_integrator_barrier_certificate

PERIOD = 0.033


def circle(n, radius):
    a = 2 * np.pi * np.arange(n) / n
    return np.vstack((radius * np.cos(a), radius * np.sin(a)))


def min_distance(x):
    d = x[:, :, None] - x[:, None, :]
    dist = np.hypot(d[0], d[1])
    dist[np.diag_indices(x.shape[1])] = np.inf
    return dist.min()


def swap(n, bias=0.0, seconds=60.0, period=PERIOD):
    """One swap of n robots on a circle with 0.25 m between neighbours (at least 0.8 m
    radius). Returns a dict: radius, min_distance [m], arrived (time [s] or None), froze
    (time [s] or None), call (Python seconds of each call), active (whether it solved)."""
    radius = max(0.8, 0.25 * n / (2 * np.pi))
    cert = create_single_integrator_barrier_certificate(right_hand_bias=bias)
    x = circle(n, radius)
    goal = -x
    out = {"radius": radius, "min_distance": min_distance(x), "arrived": None, "froze": None}
    calls, active = [], []
    still = 0
    for k in range(int(seconds / period)):
        start = time.perf_counter()
        dxi = cert(goal - x, x)
        calls.append(time.perf_counter() - start)
        active.append(cert.report["active"])
        x = x + period * dxi
        out["min_distance"] = min(out["min_distance"], min_distance(x))
        if np.hypot(*(x - goal)).max() < 0.02:
            out["arrived"] = (k + 1) * period
            break
        still = still + 1 if np.hypot(*dxi).max() < 1e-3 else 0
        if still * period >= 2.0:
            out["froze"] = (k + 1) * period
            break
    out["call"] = np.array(calls)
    out["active"] = np.array(active)
    return out


def ms(values, q):
    return 1e3 * float(np.percentile(values, q)) if len(values) else float("nan")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="+", default=[8, 20, 50])
    p.add_argument("--seconds", type=float, default=60.0)
    args = p.parse_args(argv)
    print("robots  bias   radius  call median/p99 [ms]  QP calls median/p99 [ms]  min dist [m]  outcome")
    for n in args.robots:
        for bias in (0.0, 0.05):
            r = swap(n, bias, args.seconds)
            solved = r["call"][r["active"]]
            if r["arrived"] is not None:
                outcome = f"all arrived at {r['arrived']:.1f} s"
            elif r["froze"] is not None:
                outcome = f"froze (deadlock) at {r['froze']:.1f} s"
            else:
                outcome = f"not all arrived in {args.seconds:.0f} s"
            print(
                f"{n:6d}  {bias:4.2f}  {r['radius']:6.2f}  "
                f"{ms(r['call'], 50):8.3f} / {ms(r['call'], 99):7.3f}      "
                f"{ms(solved, 50):8.3f} / {ms(solved, 99):7.3f}  ({len(solved):4d})  "
                f"{r['min_distance']:.4f}        {outcome}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
