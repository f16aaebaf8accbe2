"""Type stubs of the `formation` package (the native module `formation._formation`)."""

import os
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PAPER_SCENARIO: str
"""The text of the embedded paper scenario (``scenarios/paper.ron``)."""

_Path = Union[str, "os.PathLike[str]"]
_Floats = npt.ArrayLike

class ScenarioError(ValueError):
    """A scenario that cannot be used: ``FILE:line:column: message`` for malformed text,
    ``FILE: invalid FIELD = VALUE: requirement`` for a bad value."""

class ControlError(ValueError):
    """A period refused by :meth:`ControlLoop.update`; the loop is unchanged."""

class SimulationError(RuntimeError):
    """A run that stopped before its duration; ``result`` holds the run up to then."""

    result: "RunResult"

class DomainError(ValueError):
    """A configuration outside a formation map's domain, or an array of the wrong shape."""

class Scenario:
    """A scenario (the format of ``formation run FILE``), validated as the CLI does."""

    @staticmethod
    def load(path: _Path, *, allow_outside_files: bool = False) -> "Scenario":
        """Reads a scenario file (RON). Raises ``FileNotFoundError``/``OSError`` when it
        cannot be read and :class:`ScenarioError` when it is malformed or a value is bad."""
    @staticmethod
    def from_str(
        text: str,
        name: str = "<string>",
        *,
        base_dir: Optional[_Path] = None,
        allow_outside_files: bool = False,
    ) -> "Scenario":
        """Parses a scenario's text; ``name`` names it in messages, relative robot files
        are read from ``base_dir``. Raises :class:`ScenarioError`."""
    @staticmethod
    def paper() -> "Scenario":
        """The paper's Section V experiment (embedded ``scenarios/paper.ron``)."""
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def source(self) -> str:
        """Where the scenario was read from (the name in messages)."""
    @property
    def robots(self) -> int:
        """Number of robots n."""
    @property
    def control_period(self) -> float:
        """Control period T [s]."""
    @property
    def duration(self) -> float:
        """Simulated duration [s]."""
    @property
    def settle_time(self) -> float:
        """Settle time [s]."""
    @property
    def formation(self) -> "Formation":
        """The scenario's formation map."""
    @property
    def states(self) -> List[str]:
        """Names of the m formation-state components (``d12``, ``x1``, ...)."""
    @property
    def units(self) -> List[str]:
        """Units of the components (``m``, ``rad``, ``-``)."""
    def run(self) -> "RunResult":
        """Simulates the scenario (no files). Releases the GIL; Ctrl-C raises
        ``KeyboardInterrupt``; a run that leaves the formation's domain raises
        :class:`SimulationError` (with ``result``)."""

class RunResult:
    """A run: the rows of ``trajectory.csv`` (T rows) and ``summary.json``."""

    t: npt.NDArray[np.float64]
    """Times [s], shape (T,)."""
    states: npt.NDArray[np.float64]
    """x, y of the point h [m], psi [rad], u [m/s], w [rad/s] per robot, shape (T, n, 5)."""
    commands: npt.NDArray[np.float64]
    """u_ref [m/s], w_ref [rad/s] sent (after the limits), shape (T, n, 2)."""
    z: npt.NDArray[np.float64]
    """Formation state z1, shape (T, m)."""
    z_des: npt.NDArray[np.float64]
    """Desired z1_d, shape (T, m)."""
    saturated: npt.NDArray[np.bool_]
    """Whether a limit clipped robot i's command, shape (T, n)."""
    desired_points: npt.NDArray[np.float64]
    """Desired points phi1^-1(z1_d) (28) [m], shape (T, n, 2)."""
    summary: Dict[str, Any]
    """``summary.json`` as a dict."""
    completed: bool
    """Whether the run reached its duration."""

class ControlLoop:
    """The scenario's controller for real robots (what ``formation control`` serves)."""

    def __init__(self, scenario: Scenario) -> None: ...
    def update(
        self,
        t: float,
        states: _Floats,
        out: Optional[npt.NDArray[np.float64]] = None,
    ) -> npt.NDArray[np.float64]:
        """One control period at time ``t`` [s] (increasing): ``states`` has shape (n, 5),
        x, y [m], psi [rad], u [m/s], w [rad/s] per robot (or (n, 6) with v [m/s]);
        returns u_ref [m/s], w_ref [rad/s] per robot, shape (n, 2) ((n, 3) with v_ref
        when a robot is omnidirectional), written into ``out`` when given. Raises
        :class:`ControlError` for a refused period (the loop is unchanged)."""
    def reset(self) -> None:
        """Forgets the previous commands and time."""
    def time_updates(self, states: _Floats, periods: int, t0: float = 0.0) -> float:
        """Benchmark helper: mean seconds of one update in Rust alone (``periods``
        updates with the same ``states``, shape (n, 5), at t0, t0 + T, ...)."""
    @property
    def robots(self) -> int: ...
    @property
    def scenario(self) -> str: ...
    @property
    def control_period(self) -> float: ...
    @property
    def states(self) -> List[str]: ...
    @property
    def units(self) -> List[str]: ...
    @property
    def time(self) -> float:
        """Time of the last accepted period [s]."""
    @property
    def saturated(self) -> npt.NDArray[np.bool_]:
        """Shape (n,)."""
    @property
    def z(self) -> npt.NDArray[np.float64]:
        """z1 of the last accepted period, shape (m,)."""
    @property
    def z_des(self) -> npt.NDArray[np.float64]:
        """z1_d of the last accepted period, shape (m,)."""
    @property
    def commands(self) -> npt.NDArray[np.float64]:
        """The last commands, shape (n, 2) (or (n, 3))."""

class Formation:
    """A built-in formation map phi1 (27), its inverse (28) and Jacobians."""

    def __init__(self, kind: str, robots: Optional[int] = None, zeta: float = 0.0) -> None:
        """``kind``: ``"PaperPair"``, ``"LeaderDistanceAngle"``, ``"Chain"`` or
        ``"CentroidAndSpread"``; ``robots`` n >= 2 (not for PaperPair); ``zeta`` the
        branch start of the angles [rad]."""
    @property
    def robots(self) -> int: ...
    @property
    def dim(self) -> int:
        """m = 2n."""
    @property
    def states(self) -> List[str]: ...
    @property
    def units(self) -> List[str]: ...
    @property
    def links(self) -> List[Tuple[int, int]]: ...
    def forward(self, xi: _Floats) -> npt.NDArray[np.float64]:
        """phi1 (27): points, shape (..., n, 2) or (..., 2n) [m] -> z1, shape (..., m)."""
    def inverse(self, z: _Floats) -> npt.NDArray[np.float64]:
        """phi1^-1 (28): z1, shape (..., m) -> points, shape (..., n, 2) [m]."""
    def jacobian(self, xi: _Floats) -> npt.NDArray[np.float64]:
        """J = d phi1 / d xi (38) at one configuration: shape (m, 2n)."""
    def jbar(self, z: _Floats) -> npt.NDArray[np.float64]:
        """Jbar = d phi1^-1 / d z1 (28) at one z1: shape (2n, m)."""

def analyze(
    scenario: Scenario,
    pibar: Optional[float] = None,
    q: Optional[Sequence[float]] = None,
) -> Dict[str, Any]:
    """The stability analysis (34)-(37), (16), (25): ``formation analyze --json`` as a
    dict. ``q``: 1 value or 2m diagonal entries of Q."""

def identify(
    t: _Floats,
    u_ref: _Floats,
    w_ref: _Floats,
    u: _Floats,
    w: _Floats,
    *,
    lambda_: Optional[float] = None,
    holdout: Optional[float] = None,
) -> Dict[str, Any]:
    """theta1..theta6 of (7) from a velocity log (1-D arrays of one length, constant
    period): ``formation identify --json`` as a dict."""

def montecarlo(
    scenario: Scenario,
    runs: int,
    seed: int = 0,
    threads: Optional[int] = None,
    progress: Optional[Callable[[int, int], Any]] = None,
) -> Dict[str, npt.NDArray[Any]]:
    """A Monte Carlo study: ``runs.csv``'s columns (in its order) as arrays. Releases the
    GIL; Ctrl-C raises ``KeyboardInterrupt``; ``progress(done, runs)`` is called as runs
    finish."""

def robot_presets() -> List[Dict[str, Any]]:
    """The robot presets (``formation robots``)."""

def robot_preset(name: str) -> Dict[str, Any]:
    """One preset by name; ``KeyError`` when unknown."""

def read_text(path: _Path) -> str:
    """A text file, at most the scenario size limit."""

_SpeedLimit = Union[str, int]

class BarrierCertificate:
    """A velocity-level barrier certificate with the Robotarium's call signature (from
    :func:`create_single_integrator_barrier_certificate` or
    :func:`create_unicycle_barrier_certificate`)."""

    def __call__(self, dxi: _Floats, x: _Floats) -> npt.NDArray[np.float64]:
        """Single integrators: ``dxi`` (2, N) [m/s], ``x`` (2, N) [m] -> safe (2, N) [m/s].
        Unicycles: ``dxu`` (2, N) [v m/s; omega rad/s], ``x`` (3, N) [m, m, rad] -> safe
        (2, N) [v; omega]. Raises ``ValueError`` (shape, non-finite value) or
        ``RuntimeError`` (solver failure); warns ``RuntimeWarning`` when a pair had to be
        relaxed. The inputs are not modified."""
    @property
    def report(self) -> Optional[Dict[str, Any]]:
        """The last call: active, pairs, slack [m/s], relaxed, worst_pair, min_distance
        [m], closest_pair, inside, scaled, correction [m/s], iterations, rebuilt,
        almost_solved, seconds."""
    @property
    def point_distance(self) -> float:
        """The distance kept between the points [m] (unicycles: safety_radius + 2 d)."""
    @property
    def sensing_range(self) -> float:
        """Pairs farther apart [m] are left out (by default: none of them can bind)."""
    @property
    def max_safe_period(self) -> float:
        """The longest period [s] at which held velocities stay safe at every sample."""
    @property
    def kind(self) -> str:
        """``"single_integrator"`` or ``"unicycle"``."""

def barrier_certificate(
    dxi: _Floats,
    x: _Floats,
    *,
    safety_radius: float = 0.17,
    barrier_gain: float = 100.0,
    magnitude_limit: float = 0.2,
    projection_distance: float = 0.05,
    barrier: str = "cubic",
    speed_limit: Optional[_SpeedLimit] = None,
    sensing_range: Optional[float] = None,
    right_hand_bias: float = 0.0,
    warn: bool = True,
) -> npt.NDArray[np.float64]:
    """Safe velocities (2, N) [m/s] for the nominal ``dxi`` (2, N) of the points ``x``
    (2, N) [m] (or (3, N) unicycle poses, the points ``projection_distance`` ahead, kept
    ``safety_radius + 2 projection_distance`` apart): the least change keeping
    ``-2 dp^T dv <= barrier_gain h^3`` for every pair, ``h = |dp|^2 - safety_radius^2``,
    nominals scaled to ``magnitude_limit`` [m/s], outputs within the octagon of that
    radius."""

def create_single_integrator_barrier_certificate(
    barrier_gain: float = 100.0,
    safety_radius: float = 0.17,
    magnitude_limit: float = 0.2,
    *,
    barrier: str = "cubic",
    speed_limit: Optional[_SpeedLimit] = None,
    sensing_range: Optional[float] = None,
    right_hand_bias: float = 0.0,
    warn: bool = True,
) -> BarrierCertificate:
    """The Robotarium's factory: a callable ``f(dxi, x)`` on (2, N) arrays that reuses its
    solver from call to call."""

def create_unicycle_barrier_certificate(
    barrier_gain: float = 100.0,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
    *,
    angular_velocity_limit: Optional[float] = None,
    barrier: str = "cubic",
    speed_limit: Optional[_SpeedLimit] = None,
    sensing_range: Optional[float] = None,
    right_hand_bias: float = 0.0,
    warn: bool = True,
) -> BarrierCertificate:
    """The Robotarium's factory: a callable ``f(dxu, x)`` with dxu (2, N) [v; omega] and
    x (3, N) poses; axles kept ``safety_radius`` apart."""

def create_si_to_uni_mapping(
    projection_distance: float = 0.05,
    angular_velocity_limit: float = ...,
) -> Tuple[
    Callable[[_Floats, _Floats], npt.NDArray[np.float64]],
    Callable[[_Floats], npt.NDArray[np.float64]],
]:
    """``(si_to_uni_dyn(dxi, poses), uni_to_si_states(poses))``: the Robotarium's
    near-identity map (omega clipped to angular_velocity_limit [rad/s])."""

def create_uni_to_si_dynamics(
    projection_distance: float = 0.05,
) -> Callable[[_Floats, _Floats], npt.NDArray[np.float64]]:
    """``uni_to_si_dyn(dxu, poses)``: unicycle commands -> point velocities (2, N)."""
