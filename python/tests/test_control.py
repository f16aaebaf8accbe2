"""ControlLoop.update against `formation control` over a whole run, and its errors."""

import json
import math

import numpy as np
import pytest

import formation
from conftest import SCENARIOS

FIELDS = ["x", "y", "psi", "u", "w"]


def requests_of(result):
    lines = []
    for k, t in enumerate(result.t):
        robots = [dict(zip(FIELDS, map(float, s))) for s in result.states[k]]
        lines.append(json.dumps({"t": float(t), "robots": robots}))
    return lines


@pytest.mark.parametrize("name", ["paper.ron", "chain5_circle.ron"])
def test_update_equals_formation_control_over_a_run(cli, name):
    sc = formation.Scenario.load(SCENARIOS / name)
    run = sc.run()
    lines = requests_of(run)
    p = cli("control", SCENARIOS / name, input="\n".join(lines) + "\n")
    replies = [json.loads(l) for l in p.stdout.splitlines()]
    assert replies[0]["ready"] is True and replies[0]["robots"] == sc.robots
    replies = replies[1:]
    assert len(replies) == len(lines)
    loop = formation.ControlLoop(sc)
    for k, reply in enumerate(replies):
        cmd = loop.update(float(run.t[k]), run.states[k])
        want = np.array([[c["u_ref"], c["w_ref"]] for c in reply["commands"]])
        assert cmd.shape == (sc.robots, 2) and cmd.dtype == np.float64
        # bit for bit: JSON carries shortest round-trip digits
        assert np.array_equal(cmd, want), (k, cmd, want)
        assert list(loop.saturated) == reply["saturated"]
        assert np.array_equal(loop.z, reply["z"]) and np.array_equal(loop.z_des, reply["z_des"])
        assert loop.time == reply["t"]
    # the loop is the simulator's control stage: the run's own commands again
    assert np.array_equal(
        np.array([[[c["u_ref"], c["w_ref"]] for c in r["commands"]] for r in replies]), run.commands
    )


def test_out_argument_and_input_forms():
    sc = formation.Scenario.paper()
    a, b = formation.ControlLoop(sc), formation.ControlLoop(sc)
    states = np.array([[0.0, -0.3, 0.0, 0.0, 0.0], [-1.0, 1.5, 0.0, 0.0, 0.0]])
    out = np.empty((2, 2))
    r = a.update(0.0, states, out=out)
    assert r is out
    # a list, a Fortran-ordered array and an (n, 6) array give the same commands
    assert np.array_equal(b.update(0.0, states.tolist()), out)
    c = formation.ControlLoop(sc)
    assert np.array_equal(c.update(0.0, np.asfortranarray(states)), out)
    d = formation.ControlLoop(sc)
    six = np.hstack([states, np.zeros((2, 1))])
    assert np.array_equal(d.update(0.0, six), out)
    assert a.commands.tolist() == out.tolist()


def test_refused_periods_raise_and_change_nothing():
    sc = formation.Scenario.paper()
    loop, fresh = formation.ControlLoop(sc), formation.ControlLoop(sc)
    s0 = np.array([[0.0, -0.3, 0.0, 0.0, 0.0], [-1.0, 1.5, 0.0, 0.0, 0.0]])
    s1 = s0 + 0.01
    loop.update(0.0, s0)
    fresh.update(0.0, s0)
    with pytest.raises(formation.ControlError, match="robot"):
        loop.update(0.1, s0[:1])
    bad = s1.copy()
    bad[1, 4] = math.nan
    with pytest.raises(formation.ControlError, match="not finite"):
        loop.update(0.1, bad)
    with pytest.raises(formation.ControlError, match="does not increase"):
        loop.update(0.0, s1)
    same = s1.copy()
    same[1, :2] = same[0, :2]
    with pytest.raises(formation.ControlError, match="domain"):
        loop.update(0.1, same)
    with pytest.raises(ValueError, match=r"\(2, 5\)"):
        loop.update(0.1, np.zeros((2, 4)))
    with pytest.raises(ValueError):
        loop.update(0.1, np.zeros((2, 2), dtype=float), out=np.zeros((3, 2)))
    with pytest.raises(ValueError):
        loop.update(0.1, "not an array")
    # none of the refused calls changed the loop: the next period is the fresh loop's
    assert np.array_equal(loop.update(0.1, s1), fresh.update(0.1, s1))
    assert issubclass(formation.ControlError, ValueError)


def test_reset_accepts_an_earlier_time():
    sc = formation.Scenario.paper()
    loop = formation.ControlLoop(sc)
    s = np.array([[0.0, -0.3, 0.0, 0.0, 0.0], [-1.0, 1.5, 0.0, 0.0, 0.0]])
    first = loop.update(5.0, s).copy()
    loop.reset()
    assert np.array_equal(loop.update(5.0, s), first)
    assert loop.robots == 2 and loop.control_period == 0.1
    assert loop.states == ["d12", "x1", "y1", "theta_c"]
