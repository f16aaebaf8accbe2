#!/usr/bin/env python3
"""Closes the loop of two simulated robots through `formation control`.

A robot stack in any language talks to the formation controller over JSON lines
(see the README's "JSON-lines protocol"). This client stands in for such a stack: it
simulates two Pioneer 3-DX robots with the dynamic model (7) of De La Cruz & Carelli,

    x'   = u cos(psi) - a w sin(psi)
    y'   = u sin(psi) + a w cos(psi)
    psi' = w
    u'   = (th3/th1) w^2 - (th4/th1) u + u_ref/th1
    w'   = -(th5/th2) u w - (th6/th2) w + w_ref/th2

((x, y) is the point h at distance a ahead of the axle), sends the measured states
every control period, and holds the returned commands (u_ref, w_ref) until the next
period (zero-order hold), integrating with classical RK4.

Standard library only. Usage:

    python3 examples/python/formation_client.py --formation target/release/formation \\
        --scenario scenarios/paper.ron

Exit status 0 if every formation error stays within the bounds after the settle time,
1 if not, 2 on a protocol failure.
"""

import argparse
import json
import math
import subprocess
import sys

# The paper's Pioneer 3-DX with omnidirectional camera (Section V): th1..th6, a = 0.12 m.
THETA = (0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768)
A = 0.12


def derivative(s, cmd, theta=THETA, a=A):
    """Model (7) with no slip: s = [x, y, psi, u, w], cmd = (u_ref, w_ref)."""
    th1, th2, th3, th4, th5, th6 = theta
    x, y, psi, u, w = s
    c, sn = math.cos(psi), math.sin(psi)
    return [
        u * c - a * w * sn,
        u * sn + a * w * c,
        w,
        (th3 * w * w - th4 * u + cmd[0]) / th1,
        (-th5 * u * w - th6 * w + cmd[1]) / th2,
    ]


def rk4(s, cmd, dt):
    """One classical Runge-Kutta step of model (7) with the command held."""
    k1 = derivative(s, cmd)
    k2 = derivative([v + 0.5 * dt * k for v, k in zip(s, k1)], cmd)
    k3 = derivative([v + 0.5 * dt * k for v, k in zip(s, k2)], cmd)
    k4 = derivative([v + dt * k for v, k in zip(s, k3)], cmd)
    return [v + dt / 6.0 * (p + 2.0 * q + 2.0 * r + w)
            for v, p, q, r, w in zip(s, k1, k2, k3, k4)]


def wrap(angle):
    """Wraps an angle into (-pi, pi]."""
    r = math.fmod(angle + math.pi, 2.0 * math.pi)
    if r <= 0.0:
        r += 2.0 * math.pi
    return r - math.pi


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--formation", default="formation", help="the formation binary")
    ap.add_argument("--scenario", default="scenarios/paper.ron", help="scenario file")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    ap.add_argument("--substeps", type=int, default=10, help="RK4 steps per period")
    ap.add_argument("--settle", type=float, default=17.5, help="settle time [s]")
    ap.add_argument("--bound-m", type=float, default=0.05, help="bound on m errors")
    ap.add_argument("--bound-rad", type=float, default=0.03, help="bound on rad errors")
    ap.add_argument("--json", action="store_true", help="print a JSON result line")
    args = ap.parse_args()

    # Both robots start at rest, heading +x, where the paper scenario starts them.
    states = [[0.0, -0.3, 0.0, 0.0, 0.0], [-1.0, 1.5, 0.0, 0.0, 0.0]]
    commands = [(0.0, 0.0), (0.0, 0.0)]

    proc = subprocess.Popen(
        [args.formation, "control", args.scenario],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
    ready = json.loads(proc.stdout.readline())
    if not ready.get("ready") or ready["robots"] != len(states):
        print(f"unexpected ready line: {ready}", file=sys.stderr)
        return 2
    period = ready["control_period"]
    units = ready["units"]
    names = ready["states"]
    worst = [0.0] * len(names)
    errors_seen = 0
    periods = int(round(args.duration / period))
    reply = None
    for k in range(periods + 1):
        t = k * period
        request = {"t": t, "robots": [dict(zip(("x", "y", "psi", "u", "w"), s))
                                       for s in states]}
        proc.stdin.write(json.dumps(request) + "\n")
        proc.stdin.flush()
        reply = json.loads(proc.stdout.readline())
        if "error" in reply:
            # keep the previous commands, as a robot would
            errors_seen += 1
            print(f"t = {t:.2f} s: {reply['error']}", file=sys.stderr)
        else:
            commands = [(c["u_ref"], c["w_ref"]) for c in reply["commands"]]
            for i, (z, zd) in enumerate(zip(reply["z"], reply["z_des"])):
                e = wrap(zd - z) if units[i] == "rad" else zd - z
                if t >= args.settle - 1e-9:
                    worst[i] = max(worst[i], abs(e))
        if k == periods:
            break
        dt = period / args.substeps
        for _ in range(args.substeps):
            states = [rk4(s, c, dt) for s, c in zip(states, commands)]
    proc.stdin.close()
    status = proc.wait(timeout=10)
    if status != 0:
        print(f"formation control exited with status {status}", file=sys.stderr)
        return 2

    ok = all(w < (args.bound_rad if u == "rad" else args.bound_m)
             for w, u in zip(worst, units))
    for name, unit, w in zip(names, units, worst):
        print(f"{name:<8} max |error| after {args.settle} s: {w:.3e} {unit}")
    print("converged: all errors within the bounds" if ok else "NOT within the bounds")
    if args.json:
        print(json.dumps({
            "t": periods * period,
            "robots": [dict(zip(("x", "y", "psi", "u", "w"), s)) for s in states],
            "max_abs_error_after_settle": worst,
            "error_lines": errors_seen,
            "converged": ok,
        }))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
