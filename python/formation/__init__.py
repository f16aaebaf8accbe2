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

Errors are Python exceptions: :class:`ScenarioError` (a ``ValueError``) for a scenario
that cannot be used, :class:`ControlError` (a ``ValueError``) for a refused control
period, :class:`SimulationError` (a ``RuntimeError``) for a run that left the
formation's domain, :class:`DomainError` (a ``ValueError``) for a map evaluated outside
its domain, ``OSError`` for a file that cannot be read. ``Scenario.run`` and
:func:`montecarlo` release the GIL and raise ``KeyboardInterrupt`` on Ctrl-C.
"""

from ._formation import (
    PAPER_SCENARIO,
    ControlError,
    ControlLoop,
    DomainError,
    Formation,
    RunResult,
    Scenario,
    ScenarioError,
    SimulationError,
    analyze,
    identify,
    montecarlo,
    read_text,
    robot_preset,
    robot_presets,
)

__version__ = "0.1.0"

__all__ = [
    "PAPER_SCENARIO",
    "ControlError",
    "ControlLoop",
    "DomainError",
    "Formation",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "analyze",
    "identify",
    "montecarlo",
    "read_text",
    "robot_preset",
    "robot_presets",
    "__version__",
]
