"""The barrier certificates with the Robotarium's signatures: shapes, errors, the closed
form of two robots, the pass-through, equality with the Rust certificate (the fixture its
test writes), and safety over simulated swaps of single integrators and unicycles."""

import csv
import warnings

import numpy as np
import pytest

import formation
from conftest import REPO

FIXTURE = REPO / "python" / "tests" / "data" / "barrier_cases.csv"


def circle(n, radius):
    a = 2 * np.pi * np.arange(n) / n
    return np.vstack((radius * np.cos(a), radius * np.sin(a)))


def min_distance(x):
    d = x[:, :, None] - x[:, None, :]
    dist = np.hypot(d[0], d[1])
    dist[np.diag_indices(x.shape[1])] = np.inf
    return dist.min()


def worst_barrier(x, v, radius=0.17, gain=100.0, power=3):
    """max over all pairs of -2 dp^T dv - gain h^power (<= 0: every barrier holds)."""
    dp = x[:, :, None] - x[:, None, :]
    dv = v[:, :, None] - v[:, None, :]
    h = dp[0] ** 2 + dp[1] ** 2 - radius**2
    lhs = -2 * (dp[0] * dv[0] + dp[1] * dv[1])
    m = lhs - gain * h**power
    iu = np.triu_indices(x.shape[1], 1)
    return m[iu].max()


def test_shapes_and_defaults():
    x = circle(8, 0.5)
    dxi = -x
    out = formation.barrier_certificate(dxi, x)
    assert out.shape == (2, 8) and out.dtype == np.float64
    cert = formation.create_single_integrator_barrier_certificate()
    assert isinstance(cert, formation.BarrierCertificate)
    assert cert.kind == "single_integrator" and cert.point_distance == 0.17
    np.testing.assert_array_equal(cert(dxi, x), out)
    # lists and integer arrays are accepted; one robot and none too
    assert formation.barrier_certificate([[0], [0]], [[1], [2]]).shape == (2, 1)
    assert formation.barrier_certificate(np.zeros((2, 0)), np.zeros((2, 0))).shape == (2, 0)
    uni = formation.create_unicycle_barrier_certificate()
    assert uni.kind == "unicycle"
    assert uni.point_distance == pytest.approx(0.12 + 2 * 0.05)
    assert 0.4 < cert.sensing_range < 0.45
    assert cert.max_safe_period > 0.033


def test_the_inputs_are_not_modified():
    x = circle(6, 0.3)
    dxi = -5 * x  # above the magnitude limit: the Robotarium scales dxi in place
    before = dxi.copy()
    formation.create_single_integrator_barrier_certificate()(dxi, x)
    np.testing.assert_array_equal(dxi, before)


@pytest.mark.parametrize(
    "dxi, x, needle",
    [
        (np.zeros((3, 4)), np.zeros((2, 4)), "dxi must have shape (2, N)"),
        (np.zeros((2, 4)), np.zeros((4, 4)), "x must have shape (2, N) positions"),
        (np.zeros(4), np.zeros((2, 4)), "got shape (4,)"),
        (np.zeros((2, 3)), np.ones((2, 4)), "dxi has 3 robots"),
    ],
)
def test_shape_errors_name_the_argument_and_the_shape(dxi, x, needle):
    with pytest.raises(ValueError) as e:
        formation.barrier_certificate(dxi, x)
    assert needle in str(e.value)


def test_values_that_are_not_finite_are_refused():
    x = circle(4, 1.0)
    x[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"x of shape \(2, 4\) holds NaN at \[1, 2\] \(robot 2\)"):
        formation.barrier_certificate(np.zeros((2, 4)), x)
    dxi = np.zeros((2, 4))
    dxi[0, 3] = np.inf
    with pytest.raises(ValueError, match=r"dxi of shape .*\(robot 3\)"):
        formation.create_single_integrator_barrier_certificate()(dxi, circle(4, 1.0))


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="barrier_gain"):
        formation.create_single_integrator_barrier_certificate(barrier_gain=-1)
    with pytest.raises(ValueError, match="safety_radius"):
        formation.barrier_certificate(np.zeros((2, 2)), np.eye(2), safety_radius=0.0)
    with pytest.raises(ValueError, match="magnitude_limit"):
        formation.create_unicycle_barrier_certificate(magnitude_limit=float("inf"))
    with pytest.raises(ValueError, match="projection_distance"):
        formation.create_unicycle_barrier_certificate(projection_distance=0)
    with pytest.raises(ValueError, match="barrier"):
        formation.create_single_integrator_barrier_certificate(barrier="quartic")
    with pytest.raises(ValueError, match="speed_limit"):
        formation.create_single_integrator_barrier_certificate(speed_limit="circle")
    with pytest.raises(ValueError, match="sensing_range"):
        formation.create_single_integrator_barrier_certificate(sensing_range=0.2)
    with pytest.raises(TypeError):
        formation.create_single_integrator_barrier_certificate(speed_limit=2.5)
    uni = formation.create_unicycle_barrier_certificate()
    with pytest.raises(ValueError, match=r"x must have shape \(3, N\)"):
        uni(np.zeros((2, 3)), np.zeros((2, 3)))


def test_a_safe_nominal_passes_unchanged():
    rng = np.random.default_rng(4)
    x = np.vstack(np.meshgrid(np.arange(4.0), np.arange(3.0))).reshape(2, -1)
    dxi = rng.uniform(-0.1, 0.1, size=x.shape)
    cert = formation.create_single_integrator_barrier_certificate()
    out = cert(dxi, x)
    np.testing.assert_array_equal(out, dxi)
    assert cert.report["active"] is False


def test_two_robots_head_on_get_the_closed_form_projection():
    rng = np.random.default_rng(8)
    for _ in range(20):
        l = rng.uniform(0.18, 0.4)
        phi = rng.uniform(0, 2 * np.pi)
        e = np.array([np.cos(phi), np.sin(phi)])
        x = np.column_stack(([0.1, 0.2], np.array([0.1, 0.2]) + l * e))
        s = rng.uniform(0.05, 0.15)
        dxi = np.column_stack((s * e, -s * e))
        out = formation.barrier_certificate(dxi, x, magnitude_limit=10.0)
        dp = x[:, 0] - x[:, 1]
        a = np.concatenate((-2 * dp, 2 * dp))
        b = 100.0 * (dp @ dp - 0.17**2) ** 3
        vh = dxi.T.reshape(-1)
        lam = max(0.0, (a @ vh - b) / (a @ a))
        np.testing.assert_allclose(out.T.reshape(-1), vh - lam * a, atol=1e-7)


def load_fixture():
    cases = {}
    with open(FIXTURE) as f:
        for row in csv.DictReader(f):
            cases.setdefault((int(row["case"]), row["kind"]), []).append(row)
    return cases


def test_equal_to_the_rust_certificate():
    """The outputs of formation-safety's certificates on the fixture its test
    (safety/tests/velocity.rs) writes and checks: the module is the Rust function."""
    cases = load_fixture()
    assert len(cases) == 3
    for (case, kind), rows in cases.items():
        col = lambda *names: np.array([[float(r[k]) for r in rows] for k in names])
        x, theta = col("x", "y"), col("theta")[0]
        dx, want = col("dx", "dy"), col("out_x", "out_y")
        if kind == "si":
            got = formation.create_single_integrator_barrier_certificate()(dx, x)
            np.testing.assert_allclose(formation.barrier_certificate(dx, x), got, rtol=0, atol=1e-12)
        else:
            poses = np.vstack((x, theta))
            got = formation.create_unicycle_barrier_certificate()(dx, poses)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=f"case {case}")
        assert np.abs(got - dx).max() > 1e-3, "the case exercises the QP"


def test_unicycle_poses_in_barrier_certificate_are_the_points_ahead():
    rng = np.random.default_rng(2)
    poses = np.vstack((circle(6, 0.35), rng.uniform(-np.pi, np.pi, 6)))
    dxi = -poses[:2]
    _, to_points = formation.create_si_to_uni_mapping(projection_distance=0.05)
    a = formation.barrier_certificate(dxi, poses, projection_distance=0.05)
    b = formation.barrier_certificate(dxi, to_points(poses), safety_radius=0.17 + 0.1)
    np.testing.assert_array_equal(a, b)


def test_the_near_identity_maps_are_inverse():
    rng = np.random.default_rng(5)
    poses = np.vstack((rng.uniform(-1, 1, (2, 10)), rng.uniform(-np.pi, np.pi, 10)))
    dxu = np.vstack((rng.uniform(-0.2, 0.2, 10), rng.uniform(-3, 3, 10)))
    si_to_uni, _ = formation.create_si_to_uni_mapping(angular_velocity_limit=10.0)
    uni_to_si = formation.create_uni_to_si_dynamics()
    np.testing.assert_allclose(si_to_uni(uni_to_si(dxu, poses), poses), dxu, atol=1e-13)
    clipped, _ = formation.create_si_to_uni_mapping()
    assert np.abs(clipped(uni_to_si(dxu, poses), poses)[1]).max() <= np.pi


def test_a_relaxed_pair_is_reported_and_warned_about():
    x = np.array([[0.0, 0.05, 1.0], [0.0, 0.0, 0.0]])
    cert = formation.create_single_integrator_barrier_certificate(barrier="linear")
    with pytest.warns(RuntimeWarning, match="robots 0 and 1"):
        out = cert(np.zeros((2, 3)), x)
    r = cert.report
    assert r["relaxed"] == 1 and r["worst_pair"] == (0, 1) and r["slack"] > 0
    assert r["inside"] == 1 and np.isfinite(out).all()
    assert out[0, 0] < -0.19 and out[0, 1] > 0.19  # parting at full speed, not stopped
    quiet = formation.create_single_integrator_barrier_certificate(barrier="linear", warn=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet(np.zeros((2, 3)), x)
    assert set(r) >= {"active", "pairs", "slack", "min_distance", "iterations", "seconds"}


def si_swap(n, radius, bias, seconds=60.0, period=0.033):
    """Robotarium-like single integrators: dxi = goal - x (gain 1), the certificate,
    x += T dxi. Returns (min distance over the run, time all arrived within 0.02 m)."""
    cert = formation.create_single_integrator_barrier_certificate(right_hand_bias=bias)
    x = circle(n, radius)
    goal = -x
    worst = min_distance(x)
    for k in range(int(seconds / period)):
        dxi = cert(goal - x, x)
        assert worst_barrier(x, dxi) < 1e-7
        x = x + period * dxi
        worst = min(worst, min_distance(x))
        if np.hypot(*(x - goal)).max() < 0.02:
            return worst, (k + 1) * period
    return worst, None


def test_a_swap_of_single_integrators_stays_apart_and_completes():
    worst, done = si_swap(8, 0.8, bias=0.05)
    assert worst >= 0.17 - 1e-7
    assert done is not None and done < 40.0
    worst, _ = si_swap(12, 0.8, bias=0.0, seconds=10.0)
    assert worst >= 0.17 - 1e-7


def test_a_swap_of_unicycles_keeps_the_axles_apart():
    n, d = 8, 0.05
    cert = formation.create_unicycle_barrier_certificate(
        projection_distance=d, angular_velocity_limit=3.0, right_hand_bias=0.05
    )
    si_to_uni, to_points = formation.create_si_to_uni_mapping(projection_distance=d, angular_velocity_limit=100.0)
    a = 2 * np.pi * np.arange(n) / n
    poses = np.vstack((0.8 * np.cos(a), 0.8 * np.sin(a), a + np.pi))
    goal = -poses[:2].copy()
    worst = np.inf
    for _ in range(int(40 / 0.033)):
        dxu = cert(si_to_uni(goal - to_points(poses), poses), poses)
        assert np.abs(dxu[1]).max() <= 3.0 + 1e-7
        for _ in range(10):  # the unicycle over the hold
            h = 0.0033
            th = poses[2] + 0.5 * h * dxu[1]
            poses = poses + h * np.vstack((dxu[0] * np.cos(th), dxu[0] * np.sin(th), dxu[1]))
        worst = min(worst, min_distance(poses[:2]))
    assert worst >= 0.12 - 1e-3
    assert np.hypot(*(to_points(poses) - goal)).max() < 0.05
