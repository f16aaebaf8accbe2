#!/usr/bin/env python3
"""The `formation bench` workload in numpy: the project's own baseline.

The closed loop of an n-robot chain of unicycles, vectorised over the robots, exactly
as described in the module documentation of `bench/src/lib.rs`:

  per step (dt = T = 0.01 s, control every step, held over the step):
    measure the states -> chain coordinates z1, z2 -> controller (31)
    -> linearizing input (14) -> saturation |u_ref| <= 0.75 m/s, |w_ref| <= 1.745 rad/s
    -> one classical RK4 step of model (7).
  One such step of one robot is one robot-step.

  Chain: z1 = [x1, y1, d_1, th_1, ..., d_{n-1}, th_{n-1}], link j from robot j to
  robot j+1 with h_{j+1} = h_j - d_j (cos th_j, sin th_j), th_j in [0, 2 pi).
  Desired: x1d = 0.5 + 0.05 t, y1d = 0, every d = 1.2 m, th = pi.
  Gains (K1, K2): (0.25, 1) on x1, y1 and the bearings, (0.36, 1.2) on the distances.
  Robot: Pioneer 3-DX (camera) theta, a = 0.12 m.
  Start at rest: x_i = 0.5 + 1.2 (i-1) + U(-0.3, 0.3), y_i = U(-0.3, 0.3),
  psi_i = U(-pi, pi) (numpy generator, seed 7); back there (t = 0) every 6000 steps.

Only numpy is needed (pip install numpy). Examples:
    python3 docs/bench/chain_numpy.py --check
    python3 docs/bench/chain_numpy.py --robots 100 --steps 2000      # one JSON line
    python3 docs/bench/chain_numpy.py --sizes 2 10 100 1000 --target 1.0
"""
import argparse
import json
import math
import sys
import time

import numpy as np

DT = 0.01
RESET_EVERY = 6000
A = 0.12
THETA = (0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768)
U_MAX, W_MAX = 0.75, 1.745
K_POS, K_DIST, K_BEAR = (0.25, 1.0), (0.36, 1.2), (0.25, 1.0)
D_DES, TH_DES = 1.2, math.pi
X0, VX = 0.5, 0.05


def wrap(a):
    """Angle to (-pi, pi]."""
    return a - 2.0 * math.pi * np.ceil((a - math.pi) / (2.0 * math.pi))


def layout(n, seed=7):
    """Initial state (5, n): x, y, psi, u, w."""
    g = np.random.default_rng(seed)
    state = np.zeros((5, n))
    state[0] = X0 + D_DES * np.arange(n) + g.uniform(-0.3, 0.3, n)
    state[1] = g.uniform(-0.3, 0.3, n)
    state[2] = g.uniform(-math.pi, math.pi, n)
    return state


def model(state, cmd_u, cmd_w):
    """Model (7): derivative of (x, y, psi, u, w) under the held commands."""
    t1, t2, t3, t4, t5, t6 = THETA
    _, _, psi, u, w = state
    c, s = np.cos(psi), np.sin(psi)
    return np.array([
        u * c - A * w * s,
        u * s + A * w * c,
        w,
        (t3 * w * w - t4 * u + cmd_u) / t1,
        (-t5 * u * w - t6 * w + cmd_w) / t2,
    ])


def links(state):
    """Per link: distance, bearing in [0, 2 pi), their rates; the output velocities."""
    _, _, psi, u, w = state
    c, s = np.cos(psi), np.sin(psi)
    vx, vy = u * c - A * w * s, u * s + A * w * c
    ex, ey = state[0, :-1] - state[0, 1:], state[1, :-1] - state[1, 1:]
    d = np.hypot(ex, ey)
    th = np.arctan2(ey, ex) % (2.0 * math.pi)
    evx, evy = vx[:-1] - vx[1:], vy[:-1] - vy[1:]
    d_dot = (ex * evx + ey * evy) / d
    th_dot = (ex * evy - ey * evx) / (d * d)
    return d, th, d_dot, th_dot, vx, vy, c, s


def control(t, state):
    """Controller (31), the chain's mu = Jbar r + Jbar_dot z2, input (14), saturation."""
    t1, t2, t3, t4, t5, t6 = THETA
    d, th, d_dot, th_dot, vx, vy, c, s = links(state)
    # r = z1d'' + K2 (z2d - z2) + K1 (z1d - z1), z1d'' = 0
    rx = K_POS[0] * (X0 + VX * t - state[0, 0]) + K_POS[1] * (VX - vx[0])
    ry = K_POS[0] * (0.0 - state[1, 0]) + K_POS[1] * (0.0 - vy[0])
    rd = K_DIST[0] * (D_DES - d) - K_DIST[1] * d_dot
    rth = K_BEAR[0] * wrap(TH_DES - th) - K_BEAR[1] * th_dot
    # h_{j+1}'' = h_j'' - d/dt^2 [d (cos th, sin th)]
    ct, st = np.cos(th), np.sin(th)
    acc_x = rd * ct - d * st * rth - 2.0 * d_dot * th_dot * st - d * th_dot ** 2 * ct
    acc_y = rd * st + d * ct * rth + 2.0 * d_dot * th_dot * ct - d * th_dot ** 2 * st
    mu_x = rx - np.concatenate(([0.0], np.cumsum(acc_x)))
    mu_y = ry - np.concatenate(([0.0], np.cumsum(acc_y)))
    # (14): robot accelerations from the wanted output acceleration mu
    u, w = state[3], state[4]
    px = mu_x + u * w * s + A * w * w * c
    py = mu_y - u * w * c + A * w * w * s
    u_ref = t1 * (c * px + s * py) - t3 * w * w + t4 * u
    w_ref = t2 * (c * py - s * px) / A + t5 * u * w + t6 * w
    return np.clip(u_ref, -U_MAX, U_MAX), np.clip(w_ref, -W_MAX, W_MAX)


def step(t, state):
    """One control period: control, then one RK4 step of length DT."""
    cu, cw = control(t, state)
    k1 = model(state, cu, cw)
    k2 = model(state + 0.5 * DT * k1, cu, cw)
    k3 = model(state + 0.5 * DT * k2, cu, cw)
    k4 = model(state + DT * k3, cu, cw)
    return state + (DT / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def errors(t, state):
    """|x1 err|, |y1 err|, max |d err|, max |th err| (m, m, m, rad)."""
    d, th = links(state)[:2]
    return [abs(X0 + VX * t - state[0, 0]), abs(state[1, 0]),
            float(np.max(np.abs(D_DES - d))), float(np.max(np.abs(wrap(TH_DES - th))))]


def timed(n, steps):
    """Times `steps` steps (reset every RESET_EVERY); the JSON line and final errors."""
    start = layout(n)
    state = start
    for k in range(min(steps, 20)):  # warm-up
        state = step(k * DT, state)
    state = start
    t0 = time.perf_counter()
    for k in range(steps):
        j = k % RESET_EVERY
        if j == 0 and k:
            state = start
        state = step(j * DT, state)
    wall = time.perf_counter() - t0
    t_end = ((steps - 1) % RESET_EVERY + 1) * DT
    line = {"robots": n, "steps": steps, "threads": 1, "wall_s": wall,
            "robot_steps_per_s": n * steps / wall, "path": "numpy"}
    return line, errors(t_end, state)


def calibrated(n, target):
    """About `target` seconds of steps at n robots."""
    probe = max(3, min(200, 20000 // n))
    line, _ = timed(n, probe)
    return max(3, int(probe * target / max(line["wall_s"], 1e-9)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, help="one run of n robots (with --steps)")
    ap.add_argument("--steps", type=int, help="timed steps of that run")
    ap.add_argument("--sizes", type=int, nargs="+", help="a table at these n")
    ap.add_argument("--target", type=float, default=1.0, help="seconds per run of --sizes")
    ap.add_argument("--check", action="store_true", help="n = 10 for 60 s converges (< 1e-3)")
    args = ap.parse_args()
    ok = True
    if args.check:
        e = errors(0.0, layout(10))
        state = layout(10)
        for k in range(RESET_EVERY):
            state = step(k * DT, state)
        f = errors(RESET_EVERY * DT, state)
        ok = max(f) < 1e-3
        print(f"n = 10: initial errors {', '.join(f'{v:.3g}' for v in e)}; after 60 s "
              f"{', '.join(f'{v:.3e}' for v in f)} [{'PASS' if ok else 'FAIL'}]")
    if args.robots is not None:
        if args.robots < 2 or not args.steps or args.steps < 1:
            ap.error("--robots needs n >= 2 and --steps >= 1")
        line, e = timed(args.robots, args.steps)
        print(json.dumps(line))
        print("final formation error: " + ", ".join(f"{v:.3e}" for v in e), file=sys.stderr)
    for n in args.sizes or []:
        line, e = timed(n, calibrated(n, args.target))
        print(f"{n:>7} {line['steps']:>8} {line['wall_s']:>8.3f} s "
              f"{line['robot_steps_per_s']:>10.3e} robot-steps/s  max err {max(e):.2e}")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
