#!/usr/bin/env python3
"""The paper's Section V experiment from Python (De La Cruz & Carelli, IECON 2006).

Runs the embedded scenario (scenarios/paper.ron: two Pioneer 3-DX, T = 0.1 s, 30 s),
prints each formation-state error beside the paper's claim, and, when matplotlib is
installed, draws Fig. 4 (the robots' paths) and Fig. 5 (the formation errors) into
OUT (default out/python-paper).

    pip install ./python matplotlib
    python examples/python/paper.py [OUT]
"""

import sys
from pathlib import Path

import numpy as np

import formation


def main(out: Path) -> int:
    sc = formation.Scenario.paper()
    r = sc.run()
    s = r.summary
    print(f"Ran {sc.name!r}: {len(r.t)} periods, {sc.robots} robots, T = {sc.control_period} s")
    print(f"{'k':<4} {'state':<10} {'final error':>14} {'max |error| after':>20}   bound")
    for st in s["states"]:
        unit = st["unit"]
        bound = "" if st["bound"] is None else f"< {st['bound']} {unit}"
        print(
            f"z{st['index']:<3} {st['name']:<10} {st['final_error']:>12.3e} {unit:<3}"
            f"{st['max_abs_error_after_settle']:>16.3e} {unit:<4} {bound}"
        )
    print("within the paper's bounds after 17.5 s:", s["within_bounds"])

    # The same errors from the arrays: z_des - z (theta_c wrapped into (-pi, pi]).
    e = r.z_des - r.z
    e[:, 3] = (e[:, 3] + np.pi) % (2 * np.pi) - np.pi
    after = r.t >= sc.settle_time - 1e-9
    assert np.allclose(np.abs(e[after]).max(axis=0), [st["max_abs_error_after_settle"] for st in s["states"]])

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no pictures (pip install matplotlib)")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 5))
    for i in range(sc.robots):
        ax.plot(r.states[:, i, 0], r.states[:, i, 1], label=f"robot {i + 1}")
        ax.plot(r.desired_points[:, i, 0], r.desired_points[:, i, 1], "--", lw=0.8, label=f"desired {i + 1}")
        ax.plot(*r.states[0, i, :2], "o", color="k", ms=4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title("Fig. 4: paths of the robots' points h")
    ax.legend()
    fig.savefig(out / "fig4_paths.png", dpi=120)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for k, name in enumerate(sc.states):
        ax = axes[0] if sc.units[k] == "m" else axes[1]
        ax.plot(r.t, e[:, k], label=name)
    axes[0].set_ylabel("distance errors [m]")
    axes[1].set_ylabel("angle error [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.axvline(sc.settle_time, color="grey", lw=0.5)
        ax.legend()
    axes[0].set_title("Fig. 5: formation errors z_des - z")
    fig.savefig(out / "fig5_errors.png", dpi=120)
    print(f"Wrote {out / 'fig4_paths.png'} and {out / 'fig5_errors.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/python-paper")))
