"""Formation maps, presets, analysis, identification and Monte Carlo against the CLI."""

import csv
import json
import re

import numpy as np
import pytest

import formation
from conftest import SCENARIOS


def test_paper_pair_closed_form_and_round_trip():
    f = formation.Formation("PaperPair")
    assert f.robots == 2 and f.dim == 4 and f.states == ["d12", "x1", "y1", "theta_c"]
    xi = np.array([[0.5, 0.0], [1.7, 0.0]])
    z = f.forward(xi)
    # (39)-(41): d12 = |h2 - h1|, (x1, y1) = h1, theta_c = pi with robot 2 ahead along +x
    # (the paper's desired formation at t = 0: scenarios/paper.ron)
    assert np.allclose(z, [1.2, 0.5, 0.0, np.pi])
    assert np.allclose(f.inverse(z), xi)
    assert np.array_equal(f.forward(xi.reshape(4)), z)


@pytest.mark.parametrize(
    "kind,n", [("PaperPair", 2), ("Chain", 5), ("LeaderDistanceAngle", 4), ("CentroidAndSpread", 6)]
)
def test_jacobians_against_finite_differences(kind, n):
    f = formation.Formation(kind, None if kind == "PaperPair" else n)
    rng = np.random.default_rng(1)
    xi = rng.uniform(-2, 2, size=(n, 2))
    J = f.jacobian(xi)
    assert J.shape == (2 * n, 2 * n)
    h = 1e-6
    fd = np.empty_like(J)
    flat = xi.reshape(-1)
    for c in range(2 * n):
        e = np.zeros(2 * n)
        e[c] = h
        fd[:, c] = (f.forward(flat + e) - f.forward(flat - e)) / (2 * h)
    assert np.allclose(J, fd, atol=1e-6)
    # (38): Jbar J = I
    Jbar = f.jbar(f.forward(xi))
    assert np.allclose(Jbar @ J, np.eye(2 * n), atol=1e-9)
    # batches: (T, n, 2) -> (T, m) -> (T, n, 2)
    batch = rng.uniform(-2, 2, size=(7, n, 2))
    zs = f.forward(batch)
    assert zs.shape == (7, 2 * n)
    assert np.array_equal(zs[3], f.forward(batch[3]))
    assert np.allclose(f.inverse(zs), batch)


def test_formation_errors():
    f = formation.Formation("PaperPair")
    with pytest.raises(formation.DomainError, match="coincide"):
        f.forward([[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(formation.DomainError, match="shape"):
        f.forward(np.zeros(3))
    with pytest.raises(ValueError, match="robots"):
        formation.Formation("Chain")
    with pytest.raises(ValueError, match="robots"):
        formation.Formation("Chain", 1)
    with pytest.raises(ValueError, match="unknown formation"):
        formation.Formation("Star", 3)
    with pytest.raises(ValueError, match="at most"):
        formation.Formation("Chain", 10**12)
    big = formation.Formation("Chain", 5000)
    with pytest.raises(ValueError, match="dense Jacobian"):
        big.jacobian(np.zeros((5000, 2)))
    # forward works at that size (one point per robot along x)
    pts = np.stack([np.arange(5000.0), np.zeros(5000)], axis=1)
    assert big.forward(pts).shape == (10000,)


def test_scenario_formation_is_the_scenarios():
    sc = formation.Scenario.load(SCENARIOS / "chain5_circle.ron")
    assert sc.formation.robots == sc.robots == 5
    r = sc.run()
    assert np.allclose(sc.formation.forward(r.states[-1, :, :2]), r.z[-1], atol=1e-12)


def test_presets_equal_formation_robots(cli):
    text = cli("robots").stdout
    presets = formation.robot_presets()
    assert len(presets) >= 2
    printed = {}
    for line in text.splitlines()[1:]:
        m = re.match(r"(\S+)\s.*\[([^\]]+)\]\s*$", line)
        if m:
            printed[m.group(1)] = [float(v) for v in m.group(2).split(",")]
    assert set(printed) == {p["name"] for p in presets}
    for p in presets:
        # the table prints 5 significant digits
        assert np.allclose(p["theta"], printed[p["name"]], rtol=1e-4, atol=0), p["name"]
        assert p["theta"].shape == (6,)
        assert formation.robot_preset(p["name"])["name"] == p["name"]
    cam = formation.robot_preset("pioneer3dx-camera")
    assert cam["limits"]["u_max"] > 0
    with pytest.raises(KeyError, match="pioneer3dx-camera"):
        formation.robot_preset("no-such-robot")


def test_analyze_equals_the_cli_json(cli):
    sc = formation.Scenario.load(SCENARIOS / "paper.ron")
    want = json.loads(cli("analyze", SCENARIOS / "paper.ron", "--json").stdout)
    assert formation.analyze(sc) == want
    want = json.loads(
        cli("analyze", SCENARIOS / "paper.ron", "--json", "--pibar", "0.01", "--q", "2").stdout
    )
    assert formation.analyze(sc, pibar=0.01, q=[2.0]) == want
    with pytest.raises(ValueError, match="pibar"):
        formation.analyze(sc, pibar=-1.0)
    with pytest.raises(ValueError, match="q"):
        formation.analyze(sc, q=[1.0, 2.0, 3.0])


def read_log(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ["t", "u_ref", "w_ref", "u", "w"]}


def test_identify_equals_the_cli_json(cli, tmp_path):
    log = tmp_path / "log.csv"
    cli("excite", "--robot", "pioneer3dx-camera", "--duration", "60", "--out", log, "--noise", "0.001,0.002")
    want = json.loads(cli("identify", log, "--json").stdout)
    c = read_log(log)
    got = formation.identify(c["t"], c["u_ref"], c["w_ref"], c["u"], c["w"])
    assert got == want
    want = json.loads(cli("identify", log, "--json", "--lambda", "2", "--holdout", "0.3").stdout)
    assert formation.identify(c["t"], c["u_ref"], c["w_ref"], c["u"], c["w"], lambda_=2.0, holdout=0.3) == want
    with pytest.raises(ValueError):
        formation.identify(c["t"][:5], c["u_ref"][:5], c["w_ref"][:5], c["u"][:5], c["w"][:5])
    with pytest.raises(ValueError):
        formation.identify(c["t"], c["u_ref"][:-1], c["w_ref"], c["u"], c["w"])
    with pytest.raises(ValueError, match="lambda"):
        formation.identify(c["t"], c["u_ref"], c["w_ref"], c["u"], c["w"], lambda_=-1.0)


def test_montecarlo_equals_runs_csv(cli, tmp_path):
    path = SCENARIOS / "paper-uncertain.ron"
    sc = formation.Scenario.load(path)
    cols = formation.montecarlo(sc, runs=6, seed=11, threads=2)
    cli("montecarlo", path, "--runs", 6, "--seed", 11, "--threads", 1, "--out", tmp_path, "--no-plots")
    with open(tmp_path / "runs.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert list(cols) == header
    for j, name in enumerate(header):
        col = cols[name]
        assert len(col) == 6, name
        for k, r in enumerate(body):
            printed = r[j]
            if col.dtype == np.bool_:
                assert printed == ("true" if col[k] else "false"), (name, k)
            elif printed == "":
                assert np.isnan(col[k]), (name, k)
            elif np.issubdtype(col.dtype, np.integer):
                assert int(printed) == int(col[k]), (name, k)
            else:
                v = float(printed)
                assert v == col[k] or (np.isnan(v) and np.isnan(col[k])), (name, k, printed, col[k])
    progress = []
    formation.montecarlo(sc, runs=3, seed=11, progress=lambda d, n: progress.append((d, n)))
    assert progress == [(1, 3), (2, 3), (3, 3)]


def test_montecarlo_errors():
    sc = formation.Scenario.load(SCENARIOS / "paper-uncertain.ron")
    with pytest.raises(ValueError, match="runs"):
        formation.montecarlo(sc, runs=0)
    with pytest.raises(ValueError, match="threads"):
        formation.montecarlo(sc, runs=2, threads=0)

    class Stop(Exception):
        pass

    def stop(done, runs):
        raise Stop("from the callback")

    with pytest.raises(Stop):
        formation.montecarlo(sc, runs=20, progress=stop)
    # the flag the callback raised is cleared: the next study runs to the end
    assert len(formation.montecarlo(sc, runs=2)["run"]) == 2
