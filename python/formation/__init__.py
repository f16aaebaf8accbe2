"""formation: centralized formation control of differential-drive robots.

De La Cruz & Carelli, "Dynamic Modeling and Centralized Formation Control of Mobile
Robots" (IECON 2006), as implemented by the Rust crates of the `formation` workspace.
Equation numbers are the paper's. Arrays are float64 numpy arrays in SI units
(metres, radians, seconds); shapes are stated in each docstring.

- :class:`Scenario` -- a scenario file (``Scenario.load(path)``, ``Scenario.from_str(text)``,
  ``Scenario.paper()``); ``scenario.run()`` gives a :class:`RunResult` with the rows of
  ``trajectory.csv`` as arrays and ``summary.json`` as a dict.
- :class:`ControlLoop` -- the scenario's controller for real robots:
  ``update(t, states) -> commands`` per control period, the commands of
  ``formation control`` to the last bit.
- :func:`analyze`, :func:`identify`, :func:`montecarlo` -- ``formation analyze --json``,
  ``formation identify --json`` and ``formation montecarlo``'s ``runs.csv``.
- :class:`Formation` -- the built-in formation maps (27)-(28) with their Jacobians.
- :func:`robot_presets`, :func:`robot_preset` -- the published robots (``formation robots``).
- :func:`barrier_certificate`, :func:`create_single_integrator_barrier_certificate`,
  :func:`create_unicycle_barrier_certificate` -- velocity-level barrier certificates with
  the Robotarium's signatures (``(2, N)`` arrays, one column per robot): a Robotarium
  script switches by changing its import. :func:`create_si_to_uni_mapping` and
  :func:`create_uni_to_si_dynamics` are its near-identity maps.

Errors are Python exceptions: :class:`ScenarioError` (a ``ValueError``) for a scenario
that cannot be used, :class:`ControlError` (a ``ValueError``) for a refused control
period, :class:`SimulationError` (a ``RuntimeError``) for a run that left the
formation's domain, :class:`DomainError` (a ``ValueError``) for a map evaluated outside
its domain, ``OSError`` for a file that cannot be read. ``Scenario.run`` and
:func:`montecarlo` release the GIL and raise ``KeyboardInterrupt`` on Ctrl-C.
"""

import numpy as _np

from ._formation import (
    PAPER_SCENARIO,
    BarrierCertificate,
    ControlError,
    ControlLoop,
    DomainError,
    Formation,
    RunResult,
    Scenario,
    ScenarioError,
    SimulationError,
    analyze,
    barrier_certificate,
    create_single_integrator_barrier_certificate,
    create_unicycle_barrier_certificate,
    identify,
    montecarlo,
    read_text,
    robot_preset,
    robot_presets,
)

__version__ = "0.1.0"


def _poses(poses, name="poses"):
    p = _np.asarray(poses, dtype=_np.float64)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError(f"{name} must have shape (3, N): x [m], y [m], theta [rad] per robot, got shape {p.shape}")
    return p


def _velocities(v, n, name):
    a = _np.asarray(v, dtype=_np.float64)
    if a.ndim != 2 or a.shape[0] != 2 or a.shape[1] != n:
        raise ValueError(f"{name} must have shape (2, {n}), got shape {a.shape}")
    return a


def _positive(value, name):
    value = float(value)
    if not (_np.isfinite(value) and value > 0):
        raise ValueError(f"invalid {name} = {value}: must be finite and > 0")
    return value


def create_si_to_uni_mapping(projection_distance=0.05, angular_velocity_limit=_np.pi):
    """The Robotarium's near-identity map between unicycles and the points
    ``projection_distance`` d [m] ahead of them: returns ``(si_to_uni_dyn,
    uni_to_si_states)``.

    ``si_to_uni_dyn(dxi, poses)``: point velocities (2, N) [m/s] at poses (3, N) [m, m,
    rad] -> unicycle commands (2, N): v = e^T dxi [m/s], omega = e_perp^T dxi / d [rad/s]
    clipped to +-``angular_velocity_limit`` (e = (cos theta, sin theta)).
    ``uni_to_si_states(poses)``: the points (x, y) + d e, shape (2, N) [m].
    """
    d = _positive(projection_distance, "projection_distance")
    w_max = _positive(angular_velocity_limit, "angular_velocity_limit")

    def si_to_uni_dyn(dxi, poses):
        p = _poses(poses)
        v = _velocities(dxi, p.shape[1], "dxi")
        c, s = _np.cos(p[2]), _np.sin(p[2])
        dxu = _np.empty((2, p.shape[1]))
        dxu[0] = c * v[0] + s * v[1]
        dxu[1] = _np.clip((-s * v[0] + c * v[1]) / d, -w_max, w_max)
        return dxu

    def uni_to_si_states(poses):
        p = _poses(poses)
        return _np.vstack((p[0] + d * _np.cos(p[2]), p[1] + d * _np.sin(p[2])))

    return si_to_uni_dyn, uni_to_si_states


def create_uni_to_si_dynamics(projection_distance=0.05):
    """The Robotarium's ``create_uni_to_si_dynamics``: returns ``uni_to_si_dyn(dxu,
    poses)``, unicycle commands (2, N) [v m/s; omega rad/s] at poses (3, N) -> the
    velocities (2, N) [m/s] of the points ``projection_distance`` d [m] ahead,
    v e + d omega e_perp."""
    d = _positive(projection_distance, "projection_distance")

    def uni_to_si_dyn(dxu, poses):
        p = _poses(poses)
        u = _velocities(dxu, p.shape[1], "dxu")
        c, s = _np.cos(p[2]), _np.sin(p[2])
        return _np.vstack((c * u[0] - d * s * u[1], s * u[0] + d * c * u[1]))

    return uni_to_si_dyn


__all__ = [
    "PAPER_SCENARIO",
    "BarrierCertificate",
    "ControlError",
    "ControlLoop",
    "DomainError",
    "Formation",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "analyze",
    "barrier_certificate",
    "create_si_to_uni_mapping",
    "create_single_integrator_barrier_certificate",
    "create_uni_to_si_dynamics",
    "create_unicycle_barrier_certificate",
    "identify",
    "montecarlo",
    "read_text",
    "robot_preset",
    "robot_presets",
    "__version__",
]
