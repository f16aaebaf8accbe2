"""Scenario.run against the command line's trajectory.csv and summary.json."""

import csv
import json

import numpy as np
import pytest

import formation
from conftest import SCENARIOS


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[j] for r in body] for j, name in enumerate(header)}


def assert_column(printed, values, what):
    """Every printed number reads back to exactly the array's value (the CSV prints the
    shortest round-trip digits, so equal digits means equal bits)."""
    values = np.asarray(values, dtype=float)
    assert len(printed) == len(values), what
    got = np.array([float(v) for v in printed])
    same = (got == values) | (np.isnan(got) & np.isnan(values))
    if not same.all():
        k = int(np.argmin(same))
        raise AssertionError(f"{what}: row {k}: csv {printed[k]!r} != python {values[k]!r}")


def compare_with_cli(cli, tmp_path, scenario_path, result):
    out = tmp_path / "out"
    cli("run", scenario_path, "--out", out, "--no-plots")
    cols = read_csv(out / "trajectory.csv")
    n = result.states.shape[1]
    m = result.z.shape[1]
    assert_column(cols["t"], result.t, "t")
    for i in range(n):
        for j, c in enumerate(["x", "y", "psi", "u", "w"]):
            assert_column(cols[f"{c}{i + 1}"], result.states[:, i, j], f"{c}{i + 1}")
        assert_column(cols[f"u_ref{i + 1}"], result.commands[:, i, 0], f"u_ref{i + 1}")
        assert_column(cols[f"w_ref{i + 1}"], result.commands[:, i, 1], f"w_ref{i + 1}")
        assert_column(cols[f"sat{i + 1}"], result.saturated[:, i].astype(float), f"sat{i + 1}")
        assert_column(cols[f"x{i + 1}_des"], result.desired_points[:, i, 0], f"x{i + 1}_des")
        assert_column(cols[f"y{i + 1}_des"], result.desired_points[:, i, 1], f"y{i + 1}_des")
    for k in range(m):
        assert_column(cols[f"z{k + 1}"], result.z[:, k], f"z{k + 1}")
        assert_column(cols[f"z{k + 1}_des"], result.z_des[:, k], f"z{k + 1}_des")
    with open(out / "summary.json") as f:
        assert result.summary == json.load(f)


def test_paper_run_equals_the_cli_trajectory(cli, tmp_path):
    sc = formation.Scenario.load(SCENARIOS / "paper.ron")
    r = sc.run()
    assert r.completed
    assert r.t.shape == (301,) and r.states.shape == (301, 2, 5)
    assert r.commands.shape == (301, 2, 2) and r.z.shape == (301, 4) and r.z_des.shape == (301, 4)
    assert r.saturated.shape == (301, 2) and r.saturated.dtype == np.bool_
    assert r.t.dtype == np.float64 and r.states.flags["C_CONTIGUOUS"]
    # the paper's claim holds in the simulated run
    assert r.summary["within_bounds"] is True
    assert r.summary["scenario"] == "paper"
    compare_with_cli(cli, tmp_path, SCENARIOS / "paper.ron", r)


def test_the_embedded_paper_is_the_file():
    a = formation.Scenario.paper().run()
    b = formation.Scenario.load(SCENARIOS / "paper.ron").run()
    assert np.array_equal(a.states, b.states) and np.array_equal(a.commands, b.commands)


@pytest.mark.parametrize("name", ["chain5_circle.ron", "paper-uncertain.ron"])
def test_other_scenarios_equal_the_cli(cli, tmp_path, name):
    r = formation.Scenario.load(SCENARIOS / name).run()
    compare_with_cli(cli, tmp_path, SCENARIOS / name, r)


def test_record_stride_keeps_the_csv_rows(cli, tmp_path):
    """`record: Every(7)`: the rows the CSV keeps (every 7th period and the last)."""
    text = (SCENARIOS / "paper.ron").read_text().replace(
        "bounds: Some((length: 0.05, angle: 0.03)),",
        "bounds: Some((length: 0.05, angle: 0.03)),\n    record: Every(7),",
    )
    assert "Every(7)" in text
    path = tmp_path / "every7.ron"
    path.write_text(text)
    r = formation.Scenario.load(path).run()
    # 301 periods: rows 0, 7, ..., 294 and the last (300)
    assert len(r.t) == 44
    assert r.t[-1] == pytest.approx(30.0) and r.t[1] == pytest.approx(0.7)
    compare_with_cli(cli, tmp_path, path, r)


def test_a_run_leaving_the_domain_raises_with_the_partial_result(cli, tmp_path):
    # a measured w of 1e160 under rate limits: the controller cannot compute a command
    # (the CLI's test diverging_continuous_run_with_rate_limits_stops_cleanly)
    text = (
        (SCENARIOS / "paper.ron")
        .read_text()
        .replace("initial: (x: 0.0, y: -0.3, psi: 0.0),", "initial: (x: 0.0, y: -0.3, psi: 0.0, w: 1e160),")
        .replace("control_mode: Sampled,", "control_mode: Continuous,")
        .replace(
            "limits: Some((u_max: 0.75, w_max: 1.745)),",
            "limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745))),",
        )
    )
    assert "1e160" in text and "Continuous" in text and "du_max" in text
    path = tmp_path / "collapse.ron"
    path.write_text(text)
    with pytest.raises(formation.SimulationError) as e:
        formation.Scenario.load(path).run()
    assert isinstance(e.value, RuntimeError)
    r = e.value.result
    assert not r.completed and r.summary["completed"] is False
    assert len(r.t) < 301
    p = cli("run", path, "--out", tmp_path / "out", "--no-plots", check=False)
    assert p.returncode == 2
    assert str(e.value) in p.stderr
    cols = read_csv(tmp_path / "out" / "trajectory.csv")
    assert_column(cols["x1"], r.states[:, 0, 0], "x1")
    with open(tmp_path / "out" / "summary.json") as f:
        assert r.summary == json.load(f)
