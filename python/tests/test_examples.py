"""The examples in examples/python run, and the rclpy-shaped loop reproduces the Rust run."""

import importlib.util
import sys

import numpy as np

import formation
from conftest import REPO

EXAMPLES = REPO / "examples" / "python"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_ros_shaped_loop_reproduces_the_rust_run():
    """Python robots (RK4 of (7) at the scenario's dt) driven through ControlLoop by
    odometry messages follow the Rust simulator's trajectory to rounding: the loop is
    the simulator's control stage, the message conversions (axle centre <-> h) are exact
    enough, and nothing is lost between the topics."""
    ros = load("ros_loop")
    sc = formation.Scenario.paper()
    node, history = ros.simulate(sc)
    run = sc.run()
    assert history.shape == run.states.shape
    assert np.abs(history - run.states).max() < 1e-12
    assert ros.main() == 0


def test_paper_example_runs(tmp_path, capsys):
    paper = load("paper")
    assert paper.main(tmp_path) == 0
    out = capsys.readouterr().out
    assert "within the paper's bounds after 17.5 s: True" in out
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "matplotlib is not installed" in out
    else:
        assert (tmp_path / "fig4_paths.png").stat().st_size > 10_000
        assert (tmp_path / "fig5_errors.png").stat().st_size > 10_000


def test_barrier_swap_example_runs(capsys):
    """The Robotarium-style swap: every robot arrives with the bias, none comes within
    the safety radius; the printout has its table."""
    ex = load("barrier_swap")
    r = ex.swap(8, bias=0.05, seconds=40.0)
    assert r["arrived"] is not None and r["froze"] is None
    assert r["min_distance"] >= 0.17 - 1e-7
    assert ex.main(["--robots", "8", "--seconds", "20"]) == 0
    out = capsys.readouterr().out
    assert "all arrived" in out and "call median/p99 [ms]" in out
