//! # formation-python: the native module `formation._formation`
//!
//! The Python package `formation` (this folder's `formation/`) re-exports what this
//! module defines: scenarios and their runs, the control loop for real robots, the
//! identification, the analysis, Monte Carlo studies, the built-in formation maps and the
//! robot presets, with numpy arrays (float64, C order) in and out. Built by maturin
//! (`pip install ./python`), abi3: one wheel for every CPython ≥ 3.9.
//!
//! Conventions: every error is a Python exception (no panic reaches the interpreter:
//! PyO3 turns a panic in a method into `PanicException`, and the worker threads of the
//! long calls catch theirs); long calls (`Scenario.run`, `montecarlo`, `analyze`,
//! `identify`) release the GIL, and `run` and `montecarlo` stop on Ctrl-C within about
//! 20 ms plus one control period, raising `KeyboardInterrupt`
//! ([`formation_scenario::interrupt`] is the flag they poll).

use formation_core::io::read_text_limited;
use formation_core::{
    ControlLoopError, FormationError as CoreFormationError, FormationMap, LoadError, Observer,
    ObserverError, ParameterError, SimError, Snapshot, Telemetry,
};
use formation_scenario::control::{ScenarioLoop, control_loop};
use formation_scenario::montecarlo as mc;
use formation_scenario::run::{Recorder, Summary, seconds, to_json_pretty};
use formation_scenario::scenario::{LoadOptions, PAPER_SCENARIO};
use formation_scenario::{Scenario, interrupt};
use formations::{AnyFormation, FormationSpec};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyError, PyKeyboardInterrupt, PyOSError, PyPermissionError,
    PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Duration;

mod barrier;

create_exception!(
    _formation,
    ScenarioError,
    PyValueError,
    "A scenario that cannot be used: malformed text (the message starts with \
     `FILE:line:column:`) or a bad value (`FILE: invalid FIELD = VALUE: requirement`)."
);
create_exception!(
    _formation,
    ControlError,
    PyValueError,
    "A period refused by `ControlLoop.update` (wrong robot count, a value that is not \
     finite, a time that does not increase, a configuration outside the formation's domain, \
     a command that is not finite). The loop is unchanged: the next call goes on."
);
create_exception!(
    _formation,
    SimulationError,
    PyRuntimeError,
    "A run that stopped before its duration (the formation left its domain, the state \
     diverged). Its attribute `result` holds the run up to then (`completed` False)."
);
create_exception!(
    _formation,
    DomainError,
    PyValueError,
    "A configuration outside a formation map's domain (coincident robots, a degenerate \
     shape) or an input of the wrong shape for the map."
);

/// How often a waiting long call looks for Ctrl-C.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// The most robots of a [`PyFormation`] built in Python (a larger count would only
/// allocate): the bench's limit.
const MAX_FORMATION_ROBOTS: usize = 1_000_000;

/// The largest `m` of a dense Jacobian (`m × m` floats: 128 MiB at 4096).
const MAX_DENSE_DIM: usize = 4096;

/// A [`LoadError`] as a Python exception: the file's I/O errors as `OSError`
/// (`FileNotFoundError`, `PermissionError`), everything else as [`ScenarioError`].
fn load_error(e: LoadError) -> PyErr {
    let msg = e.to_string();
    if let LoadError::Io {
        source: formation_core::io::ReadError::Io(io),
        ..
    } = &e
    {
        return match io.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
            _ => PyOSError::new_err(msg),
        };
    }
    ScenarioError::new_err(msg)
}

/// Runs `work` on a worker thread with the GIL released, looking for Ctrl-C every
/// [`SIGNAL_POLL`]: on a signal the process-wide interrupt flag is raised (runs and
/// studies poll it once per control period), the worker is joined, the flag cleared and
/// the signal's exception (`KeyboardInterrupt`) raised. A panic of the worker is a
/// `RuntimeError`.
fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<()>(1);
        let handle = std::thread::Builder::new()
            .name("formation-worker".into())
            .spawn_scoped(scope, move || {
                let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
                let _ = tx.send(());
                out
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start a worker thread: {e}")))?;
        let mut signal: Option<PyErr> = None;
        let mut rx = rx;
        loop {
            let (back, done) = py.detach(move || {
                let r = rx.recv_timeout(SIGNAL_POLL);
                (rx, r)
            });
            rx = back;
            if !matches!(done, Err(std::sync::mpsc::RecvTimeoutError::Timeout)) {
                break;
            }
            if signal.is_none()
                && let Err(e) = py.check_signals()
            {
                interrupt::request();
                signal = Some(e);
            }
        }
        let joined = py.detach(move || handle.join());
        if let Some(e) = signal {
            interrupt::reset();
            return Err(e);
        }
        match joined {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(panic)) | Err(panic) => {
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown cause".into());
                Err(PyRuntimeError::new_err(format!(
                    "internal error (a bug in formation, please report it): {what}"
                )))
            }
        }
    })
}

/// `json.loads(text)`: the dict of a JSON document written by the crates (the same
/// text as the command line's files and `--json` outputs).
fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `obj` as a float64 array: itself when it is one, else `numpy.ascontiguousarray(obj,
/// "float64")` (lists, integer arrays).
fn f64_array<'py>(obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        return Ok(a);
    }
    let conv = obj
        .py()
        .import("numpy")?
        .call_method1("ascontiguousarray", (obj, "float64"))?;
    Ok(conv.extract::<PyReadonlyArrayDyn<'py, f64>>()?)
}

/// The values of `a` in C order (borrowed when contiguous).
fn c_order<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// A new float64 array of `shape` holding `data` (C order).
fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_vec(py, data);
    Ok(a.reshape(shape.to_vec())?.into_any())
}

// ---------------------------------------------------------------------------------------
// Scenario and runs
// ---------------------------------------------------------------------------------------

/// A scenario (the format of `formation run FILE`, validated as the command line does).
#[pyclass(module = "formation", name = "Scenario", frozen)]
struct PyScenario {
    inner: Scenario,
    /// Where it was read from (messages).
    source: String,
}

#[pymethods]
impl PyScenario {
    /// Reads and validates a scenario file (RON), as `formation run FILE` does.
    ///
    /// Raises `FileNotFoundError`/`OSError` when the file cannot be read, and
    /// `ScenarioError` (a `ValueError`) for malformed text (`FILE:line:column: message`) or
    /// a bad value (`FILE: invalid FIELD = VALUE: requirement`). Robot `file:` paths
    /// outside the scenario's folder need `allow_outside_files=True`.
    #[staticmethod]
    #[pyo3(signature = (path, *, allow_outside_files = false))]
    fn load(py: Python<'_>, path: PathBuf, allow_outside_files: bool) -> PyResult<Self> {
        let options = LoadOptions {
            allow_outside_files,
        };
        let source = path.display().to_string();
        py.detach(|| Scenario::load_with(&path, options))
            .map(|inner| Self { inner, source })
            .map_err(load_error)
    }

    /// Parses and validates a scenario from its text; `name` names it in messages and
    /// relative robot `file:` paths are read from `base_dir`. Raises `ScenarioError`.
    #[staticmethod]
    #[pyo3(signature = (text, name = "<string>", *, base_dir = None, allow_outside_files = false))]
    fn from_str(
        text: &str,
        name: &str,
        base_dir: Option<PathBuf>,
        allow_outside_files: bool,
    ) -> PyResult<Self> {
        let options = LoadOptions {
            allow_outside_files,
        };
        Scenario::parse_with(text, name, base_dir.as_deref(), options)
            .map(|inner| Self {
                inner,
                source: name.to_string(),
            })
            .map_err(load_error)
    }

    /// The paper's Section V experiment (`scenarios/paper.ron`, embedded).
    #[staticmethod]
    fn paper() -> PyResult<Self> {
        let name = "scenarios/paper.ron (embedded)";
        Scenario::parse(PAPER_SCENARIO, name, None)
            .map(|inner| Self {
                inner,
                source: name.to_string(),
            })
            .map_err(load_error)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// Its description.
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }
    /// Where it was read from.
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }
    /// Number of robots n.
    #[getter]
    fn robots(&self) -> usize {
        self.inner.robots.len()
    }
    /// Control period T [s].
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.control_period
    }
    /// Simulated duration [s].
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration
    }
    /// Settle time [s].
    #[getter]
    fn settle_time(&self) -> f64 {
        self.inner.settle_time
    }
    /// The formation map of the scenario.
    #[getter]
    fn formation(&self) -> PyResult<PyFormation> {
        PyFormation::from_map(self.inner.formation_map())
    }
    /// Names of the formation-state components z¹ (`d12`, `x1`, …).
    #[getter]
    fn states(&self) -> Vec<String> {
        self.inner
            .formation_map()
            .components()
            .into_iter()
            .map(|c| c.name)
            .collect()
    }
    /// Units of the components (`m`, `rad`, `-`).
    #[getter]
    fn units(&self) -> Vec<&'static str> {
        self.inner
            .formation_map()
            .components()
            .iter()
            .map(|c| c.kind.unit())
            .collect()
    }

    /// Simulates the scenario (no files written) and returns a `RunResult`: `t` (T,),
    /// `states` (T, n, 5), `commands` (T, n, 2), `z`, `z_des` (T, m), `saturated` (T, n),
    /// `desired_points` (T, n, 2) and `summary` (the dict of `summary.json`), the rows of
    /// `trajectory.csv`. Releases the GIL; Ctrl-C raises `KeyboardInterrupt`; a run that
    /// leaves the formation's domain raises `SimulationError` whose `result` is the run up
    /// to then.
    fn run(&self, py: Python<'_>) -> PyResult<RunResult> {
        let sc = &self.inner;
        let out = interruptible(py, || simulate(sc))?;
        let (rows, summary, stop) = match out {
            Ok(v) => v,
            Err(e) => return Err(PyValueError::new_err(format!("{}: {e}", self.source))),
        };
        let result = rows.into_result(py, &summary)?;
        match stop {
            None => Ok(result),
            Some(SimError::Observer {
                source: ObserverError::Interrupted,
                ..
            }) => Err(PyKeyboardInterrupt::new_err(
                summary.error.unwrap_or_else(|| interrupt::MESSAGE.into()),
            )),
            Some(e) => {
                let err = SimulationError::new_err(e.to_string());
                err.value(py).setattr("result", Py::new(py, result)?)?;
                Err(err)
            }
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, robots={}, duration={}, source={:?})",
            self.inner.name,
            self.inner.robots.len(),
            self.inner.duration,
            self.source
        )
    }
}

/// The rows of a run, as `trajectory.csv` holds them (every `record`-th period and the
/// last one).
struct Rows {
    n: usize,
    m: usize,
    stride: u64,
    periods: u64,
    /// Whether the last row is kept only because it may be the last one.
    pending: bool,
    t: Vec<f64>,
    states: Vec<f64>,
    commands: Vec<f64>,
    z: Vec<f64>,
    z_des: Vec<f64>,
    saturated: Vec<bool>,
    desired: Vec<f64>,
    map: AnyFormation,
    xi: Vec<f64>,
}

impl Rows {
    fn new(map: AnyFormation, stride: u64, periods: usize) -> Self {
        let (n, m) = (map.robot_count(), map.dim());
        let rows = periods / stride.max(1) as usize + 2;
        Self {
            n,
            m,
            stride: stride.max(1),
            periods: 0,
            pending: false,
            t: Vec::with_capacity(rows),
            states: Vec::with_capacity(rows * n * 5),
            commands: Vec::with_capacity(rows * n * 2),
            z: Vec::with_capacity(rows * m),
            z_des: Vec::with_capacity(rows * m),
            saturated: Vec::with_capacity(rows * n),
            desired: Vec::with_capacity(rows * n * 2),
            map,
            xi: vec![0.0; 2 * n],
        }
    }

    fn push(&mut self, s: &Snapshot<'_>) {
        if self.pending {
            let k = self.t.len() - 1;
            self.t.truncate(k);
            self.states.truncate(k * self.n * 5);
            self.commands.truncate(k * self.n * 2);
            self.z.truncate(k * self.m);
            self.z_des.truncate(k * self.m);
            self.saturated.truncate(k * self.n);
            self.desired.truncate(k * self.n * 2);
        }
        self.t.push(s.t);
        for (tel, c) in s.telemetry.iter().zip(s.commands) {
            self.states
                .extend_from_slice(&[tel.x, tel.y, tel.psi, tel.u, tel.w]);
            self.commands.extend_from_slice(&[c.u_ref, c.w_ref]);
        }
        self.z.extend_from_slice(s.z1);
        self.z_des.extend_from_slice(s.z1_desired);
        self.saturated.extend_from_slice(s.saturated);
        if self.map.inverse::<f64>(s.z1_desired, &mut self.xi).is_err() {
            self.xi.fill(f64::NAN);
        }
        self.desired.extend_from_slice(&self.xi);
        self.pending = !self.periods.is_multiple_of(self.stride);
        self.periods += 1;
    }

    fn into_result(self, py: Python<'_>, summary: &Summary) -> PyResult<RunResult> {
        let (t, n, m) = (self.t.len(), self.n, self.m);
        Ok(RunResult {
            t: array(py, self.t, &[t])?.unbind(),
            states: array(py, self.states, &[t, n, 5])?.unbind(),
            commands: array(py, self.commands, &[t, n, 2])?.unbind(),
            z: array(py, self.z, &[t, m])?.unbind(),
            z_des: array(py, self.z_des, &[t, m])?.unbind(),
            saturated: array(py, self.saturated, &[t, n])?.unbind(),
            desired_points: array(py, self.desired, &[t, n, 2])?.unbind(),
            summary: json_loads(py, &to_json_pretty(summary))?.unbind(),
            completed: summary.completed,
        })
    }
}

/// The run's recorder (its statistics make the summary) and the rows.
struct Tee<'a> {
    rec: &'a mut Recorder,
    rows: &'a mut Rows,
}

impl Observer for Tee<'_> {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        self.rec.observe(s)?;
        self.rows.push(s);
        Ok(())
    }
}

/// Runs `sc` as `formation run` does (`run_scenario` without files): the rows, the
/// summary (`summary.json`) and what stopped the run early, if anything.
fn simulate(
    sc: &Scenario,
) -> Result<(Rows, Summary, Option<SimError>), formation_scenario::RunError> {
    let (mut sim, x0) = sc.build()?;
    let map = sim.controller().formation().map().clone();
    let mut rec = Recorder::for_formation(None, &map, sc.settle_time)?.with_record(sc.record);
    let periods = (sc.duration / sc.control_period).ceil().clamp(0.0, 1e9) as usize + 1;
    let mut rows = Rows::new(map, sc.record.stride(), periods);
    let result = sim.run(
        &x0,
        &mut Tee {
            rec: &mut rec,
            rows: &mut rows,
        },
    );
    let err = result.err();
    let (mut summary, _) = rec.finish_parts(&sc.name, sc.bounds, err.as_ref())?;
    if let Some(SimError::Observer {
        source: ObserverError::Interrupted,
        ..
    }) = &err
    {
        summary.error = Some(format!(
            "{} at t = {} s",
            interrupt::MESSAGE,
            seconds(summary.final_time)
        ));
    }
    summary.setup = formation_scenario::setup::RunSetup::from_scenario(sc).ok();
    Ok((rows, summary, err))
}

/// The result of `Scenario.run()`: the rows of `trajectory.csv` as arrays (T rows: every
/// `record`-th control period and the last one) and the summary.
#[pyclass(module = "formation", name = "RunResult", frozen)]
struct RunResult {
    /// Times of the rows [s], shape (T,).
    #[pyo3(get)]
    t: Py<PyAny>,
    /// Each robot's `x, y` of the point h [m], heading ψ [rad], `u` [m/s], `ω` [rad/s]
    /// (the plant's true state), shape (T, n, 5).
    #[pyo3(get)]
    states: Py<PyAny>,
    /// Commands sent, `u_ref` [m/s], `ω_ref` [rad/s] (after the limits), shape (T, n, 2).
    #[pyo3(get)]
    commands: Py<PyAny>,
    /// Formation state z¹, shape (T, m).
    #[pyo3(get)]
    z: Py<PyAny>,
    /// Desired z¹_d, shape (T, m).
    #[pyo3(get)]
    z_des: Py<PyAny>,
    /// Whether a limit clipped robot i's command, shape (T, n), bool.
    #[pyo3(get)]
    saturated: Py<PyAny>,
    /// Each robot's desired point φ₁⁻¹(z¹_d) (28) [m], shape (T, n, 2) (the CSV's
    /// `x{i}_des, y{i}_des`; NaN outside the map's domain).
    #[pyo3(get)]
    desired_points: Py<PyAny>,
    /// `summary.json` as a dict.
    #[pyo3(get)]
    summary: Py<PyAny>,
    /// Whether the run reached its duration.
    #[pyo3(get)]
    completed: bool,
}

#[pymethods]
impl RunResult {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape: Vec<usize> = self.states.bind(py).getattr("shape")?.extract()?;
        Ok(format!(
            "RunResult(rows={}, robots={}, completed={})",
            shape.first().copied().unwrap_or(0),
            shape.get(1).copied().unwrap_or(0),
            if self.completed { "True" } else { "False" }
        ))
    }
}

// ---------------------------------------------------------------------------------------
// The control loop
// ---------------------------------------------------------------------------------------

/// The scenario's controller as a loop for real robots (what `formation control` serves).
#[pyclass(module = "formation", name = "ControlLoop")]
struct PyControlLoop {
    inner: ScenarioLoop,
    /// The measured states of a call (allocated once).
    buf: Vec<Telemetry>,
    /// Whether a robot has a lateral velocity (commands have 3 columns then).
    lateral: bool,
    name: String,
}

/// The message of a loop error (the loop's own, which numbers robots from 1).
fn control_error(e: &ControlLoopError) -> PyErr {
    ControlError::new_err(e.to_string())
}

#[pymethods]
impl PyControlLoop {
    #[new]
    fn new(scenario: &PyScenario) -> PyResult<Self> {
        let inner = control_loop(&scenario.inner)
            .map_err(|e| ScenarioError::new_err(format!("{}: {e}", scenario.source)))?;
        let lateral = inner
            .controller()
            .fleet()
            .robots()
            .iter()
            .any(|r| r.lateral());
        let n = inner.robots();
        Ok(Self {
            inner,
            buf: vec![Telemetry::default(); n],
            lateral,
            name: scenario.inner.name.clone(),
        })
    }

    /// One control period: the commands for the measured `states` at time `t` [s] (later
    /// than the last accepted period's). `states` has shape (n, 5): x, y of the point h
    /// [m], psi [rad], u [m/s], w [rad/s] per robot, in the formation's order (or (n, 6)
    /// with the lateral velocity v [m/s]). Returns u_ref [m/s], w_ref [rad/s] per robot,
    /// shape (n, 2) ((n, 3) with v_ref when a robot is omnidirectional), written into
    /// `out` when given: the commands `formation control` replies, to the last bit.
    /// Raises `ControlError` for a refused period (the loop is then unchanged).
    #[pyo3(signature = (t, states, out = None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        states: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyArray2<f64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.buf.len();
        let arr = match states.extract::<PyReadonlyArray2<'py, f64>>() {
            Ok(a) => a,
            Err(_) => py
                .import("numpy")?
                .call_method1("ascontiguousarray", (states, "float64"))?
                .extract::<PyReadonlyArray2<'py, f64>>()
                .map_err(|_| {
                    PyValueError::new_err(format!(
                        "states must be a 2-D array of shape ({n}, 5): x, y, psi, u, w per robot"
                    ))
                })?,
        };
        let shape = arr.shape();
        let (rows, cols) = (shape[0], shape[1]);
        if rows != n {
            return Err(control_error(&ControlLoopError::RobotCount {
                expected: n,
                got: rows,
            }));
        }
        if cols != 5 && cols != 6 {
            return Err(PyValueError::new_err(format!(
                "states has shape ({rows}, {cols}); expected ({n}, 5): x [m], y [m], psi [rad], u [m/s], w [rad/s] per robot (or ({n}, 6) with the lateral velocity v [m/s])"
            )));
        }
        let view = arr.as_array();
        for (i, b) in self.buf.iter_mut().enumerate() {
            *b = Telemetry {
                x: view[[i, 0]],
                y: view[[i, 1]],
                psi: view[[i, 2]],
                u: view[[i, 3]],
                w: view[[i, 4]],
                v: if cols == 6 { view[[i, 5]] } else { 0.0 },
            };
        }
        let k = if self.lateral { 3 } else { 2 };
        let target = match out {
            Some(o) => {
                if o.shape() != [n, k] {
                    return Err(PyValueError::new_err(format!(
                        "out has shape {:?}; expected ({n}, {k})",
                        o.shape()
                    )));
                }
                o
            }
            None => PyArray2::zeros(py, [n, k], false),
        };
        let commands = self
            .inner
            .update(t, &self.buf)
            .map_err(|e| control_error(&e))?;
        let mut w = target.try_readwrite()?;
        let mut o = w.as_array_mut();
        for (i, c) in commands.iter().enumerate() {
            o[[i, 0]] = c.u_ref;
            o[[i, 1]] = c.w_ref;
            if k == 3 {
                o[[i, 2]] = c.v_ref;
            }
        }
        drop(w);
        Ok(target)
    }

    /// Benchmark helper: `periods` updates in Rust alone with the same measured `states`
    /// (shape (n, 5)) at `t0, t0 + T, …`; returns the mean seconds per update (the cost
    /// of `update` without Python). The loop keeps the last period's state.
    #[pyo3(signature = (states, periods, t0 = 0.0))]
    fn time_updates(
        &mut self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        periods: usize,
        t0: f64,
    ) -> PyResult<f64> {
        if periods == 0 {
            return Err(PyValueError::new_err("invalid periods = 0: must be >= 1"));
        }
        let out = self.update(py, t0, states, None)?;
        drop(out);
        let period = self.inner.config().control_period;
        let (inner, buf) = (&mut self.inner, &self.buf);
        let result = py.detach(|| {
            let start = std::time::Instant::now();
            for k in 1..=periods {
                inner.update(t0 + k as f64 * period, buf)?;
            }
            Ok::<_, ControlLoopError>(start.elapsed().as_secs_f64() / periods as f64)
        });
        result.map_err(|e| control_error(&e))
    }

    /// Forgets the past: no previous commands, no previous time.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Number of robots n.
    #[getter]
    fn robots(&self) -> usize {
        self.buf.len()
    }
    /// The scenario's name.
    #[getter]
    fn scenario(&self) -> &str {
        &self.name
    }
    /// Control period T [s].
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.config().control_period
    }
    /// Names of the formation-state components.
    #[getter]
    fn states(&self) -> Vec<String> {
        self.inner
            .components()
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }
    /// Units of the components.
    #[getter]
    fn units(&self) -> Vec<&'static str> {
        self.inner
            .components()
            .iter()
            .map(|c| c.kind.unit())
            .collect()
    }
    /// Time of the last accepted period [s] (0 before the first).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }
    /// Whether a limit clipped each robot's last command, shape (n,).
    #[getter]
    fn saturated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.inner.saturated())
    }
    /// z¹ of the last accepted period, shape (m,).
    #[getter]
    fn z<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.z1())
    }
    /// z¹_d of the last accepted period, shape (m,).
    #[getter]
    fn z_des<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.z1_desired())
    }
    /// The commands of the last accepted period, shape (n, 2) (or (n, 3)).
    #[getter]
    fn commands<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let k = if self.lateral { 3 } else { 2 };
        let data: Vec<f64> = self
            .inner
            .commands()
            .iter()
            .flat_map(|c| [c.u_ref, c.w_ref, c.v_ref].into_iter().take(k))
            .collect();
        array(py, data, &[self.buf.len(), k])
    }

    fn __repr__(&self) -> String {
        format!(
            "ControlLoop(scenario={:?}, robots={}, control_period={})",
            self.name,
            self.buf.len(),
            self.inner.config().control_period
        )
    }
}

// ---------------------------------------------------------------------------------------
// Analysis, identification, Monte Carlo
// ---------------------------------------------------------------------------------------

/// The stability analysis (34)-(37), (16), (25) of a scenario: the dict of
/// `formation analyze FILE --json [--pibar X] [--q Q]`. `pibar` ≥ 0 bounds the
/// disturbance Π; `q` is 1 value or the 2m diagonal entries of Q (36). Raises
/// `ValueError` for a bad option or a failed analysis.
#[pyfunction]
#[pyo3(signature = (scenario, pibar = None, q = None))]
fn analyze<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    pibar: Option<f64>,
    q: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyAny>> {
    let sc = &scenario.inner;
    let q = q
        .map(|v| {
            let text: Vec<String> = v.iter().map(|x| x.to_string()).collect();
            formation_scenario::analyze::parse_q(&text.join(","), sc.formation_map().dim())
        })
        .transpose()
        .map_err(|e| PyValueError::new_err(e.to_string().replace("--q", "q")))?;
    let a = py
        .detach(|| formation_scenario::analyze::analyze(sc, pibar, q.as_ref()))
        .map_err(|e| {
            PyValueError::new_err(format!("{}: {}", scenario.source, e).replace("--pibar", "pibar"))
        })?;
    let text = serde_json::to_string_pretty(&a)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot serialize the analysis: {e}")))?;
    json_loads(py, &text)
}

/// θ₁..θ₆ of the model (7) identified from a velocity log: the dict of
/// `formation identify LOG --json [--lambda L] [--holdout F]`. The five arrays are 1-D
/// of one length, sampled at a constant period (t [s], u_ref, u [m/s], w_ref, w
/// [rad/s]), commands held between samples. Raises `ValueError` for a bad log or option.
#[pyfunction]
#[pyo3(signature = (t, u_ref, w_ref, u, w, *, lambda_ = None, holdout = None))]
#[allow(clippy::too_many_arguments)]
fn identify<'py>(
    py: Python<'py>,
    t: &Bound<'py, PyAny>,
    u_ref: &Bound<'py, PyAny>,
    w_ref: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    w: &Bound<'py, PyAny>,
    lambda_: Option<f64>,
    holdout: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let column = |name: &str, obj: &Bound<'py, PyAny>| -> PyResult<Vec<f64>> {
        let a = f64_array(obj)?;
        if a.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "{name} must be a 1-D array, got shape {:?}",
                a.shape()
            )));
        }
        Ok(c_order(&a).into_owned())
    };
    let log = robots::VelocityLog {
        t: column("t", t)?,
        u_ref: column("u_ref", u_ref)?,
        w_ref: column("w_ref", w_ref)?,
        u: column("u", u)?,
        w: column("w", w)?,
        extra: Vec::new(),
    };
    let defaults = robots::IdentifyOptions::default();
    let opts = robots::IdentifyOptions {
        lambda: lambda_.unwrap_or(defaults.lambda),
        holdout: holdout.unwrap_or(defaults.holdout),
        ..defaults
    };
    let id = py
        .detach(|| {
            log.validate("the log")
                .map_err(|e| e.to_string())
                .and_then(|()| robots::identify(&log, &opts).map_err(|e| e.to_string()))
        })
        .map_err(PyValueError::new_err)?;
    let text = serde_json::to_string(&id)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot serialize the result: {e}")))?;
    json_loads(py, &text)
}

/// Hands the study's progress to a Python callable `progress(done, runs)`; an exception
/// it raises stops the study and is raised by `montecarlo`.
struct PyProgress {
    callback: Option<Py<PyAny>>,
    runs: std::sync::atomic::AtomicUsize,
    error: std::sync::Mutex<Option<PyErr>>,
}

impl mc::Progress for PyProgress {
    fn start(&self, runs: usize) {
        self.runs.store(runs, std::sync::atomic::Ordering::Relaxed);
    }
    fn advance(&self, done: usize) {
        let Some(cb) = &self.callback else { return };
        let runs = self.runs.load(std::sync::atomic::Ordering::Relaxed);
        let r = Python::attach(|py| cb.call1(py, (done, runs)).map(drop));
        if let Err(e) = r {
            let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
            if slot.is_none() {
                *slot = Some(e);
                interrupt::request();
            }
        }
    }
}

/// One study's columns (`runs.csv`).
struct Columns {
    run: Vec<u64>,
    seed: Vec<u64>,
    completed: Vec<bool>,
    left_domain: Vec<bool>,
    saturated_commands: Vec<u64>,
    final_error_norm: Vec<f64>,
    max_error_norm_after_settle: Vec<f64>,
    inside_bound: Vec<Option<bool>>,
    control_energy: Vec<f64>,
    /// Per component: final error, max |error| after settle, IAE.
    states: Vec<[Vec<f64>; 3]>,
    /// The grid point of each run (a sweep's last column).
    point: Vec<u64>,
    /// The safety columns (a scenario with `safety`): NaN where runs.csv is empty.
    min_body_distance: Vec<f64>,
    collision: Vec<bool>,
    min_obstacle_clearance: Vec<f64>,
    deadlocks: Vec<f64>,
    max_slack: Vec<f64>,
}

impl Columns {
    fn push(&mut self, r: &mc::RunResult) {
        let s = &r.summary;
        self.run.push(r.run as u64);
        self.seed.push(r.seed);
        self.completed.push(s.completed);
        self.left_domain.push(r.left_domain);
        self.saturated_commands.push(s.saturated_commands as u64);
        self.final_error_norm.push(s.final_error_norm);
        self.max_error_norm_after_settle
            .push(s.max_error_norm_after_settle);
        self.inside_bound.push(r.inside_bound);
        self.control_energy.push(s.control_energy);
        if self.states.len() < s.states.len() {
            self.states.resize_with(s.states.len(), Default::default);
        }
        for (c, st) in self.states.iter_mut().zip(&s.states) {
            c[0].push(st.final_error);
            c[1].push(st.max_abs_error_after_settle);
            c[2].push(st.iae);
        }
        self.point.push(r.point.unwrap_or(0) as u64);
        let c = mc::SafetyCells::of(r);
        let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
        self.min_body_distance
            .push(nan(c.and_then(|c| c.min_body_distance)));
        self.collision.push(c.is_some_and(|c| c.collision));
        self.min_obstacle_clearance
            .push(nan(c.and_then(|c| c.min_obstacle_clearance)));
        self.deadlocks
            .push(nan(c.and_then(|c| c.deadlocks).map(|d| d as f64)));
        self.max_slack.push(nan(c.and_then(|c| c.max_slack)));
    }
}

/// A Monte Carlo study (`formation montecarlo FILE --runs N --seed S --threads K`): a
/// dict of numpy columns equal to `runs.csv`'s, in its order (integers as int64/uint64,
/// booleans as bool; `inside_bound` is float NaN when the study has no ultimate bound).
/// The results do not depend on `threads`. `progress(done, runs)` is called as runs
/// finish; an exception it raises stops the study and is raised. Releases the GIL;
/// Ctrl-C raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (scenario, runs, seed = 0, threads = None, progress = None))]
fn montecarlo<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    runs: usize,
    seed: u64,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    if runs == 0 {
        return Err(PyValueError::new_err("invalid runs = 0: must be >= 1"));
    }
    if runs > mc::MAX_RUNS {
        return Err(PyValueError::new_err(format!(
            "invalid runs = {runs}: must be at most {} (MAX_RUNS: the statistics keep a few numbers per run)",
            mc::MAX_RUNS
        )));
    }
    if threads == Some(0) {
        return Err(PyValueError::new_err("invalid threads = 0: must be >= 1"));
    }
    let (threads, _) = mc::threads_for(threads);
    let sc = &scenario.inner;
    let components: Vec<(String, String)> = sc
        .formation_map()
        .components()
        .into_iter()
        .map(|c| (c.name, c.kind.unit().to_string()))
        .collect();
    let m = components.len();
    let bar = PyProgress {
        callback: progress,
        runs: std::sync::atomic::AtomicUsize::new(runs),
        error: std::sync::Mutex::new(None),
    };
    let (streamed, cols) = {
        let bar = &bar;
        interruptible(py, move || {
            let mut cols = Columns {
                run: Vec::with_capacity(runs),
                seed: Vec::with_capacity(runs),
                completed: Vec::with_capacity(runs),
                left_domain: Vec::with_capacity(runs),
                saturated_commands: Vec::with_capacity(runs),
                final_error_norm: Vec::with_capacity(runs),
                max_error_norm_after_settle: Vec::with_capacity(runs),
                inside_bound: Vec::with_capacity(runs),
                control_energy: Vec::with_capacity(runs),
                states: (0..m).map(|_| Default::default()).collect(),
                point: Vec::with_capacity(runs),
                min_body_distance: Vec::with_capacity(runs),
                collision: Vec::with_capacity(runs),
                min_obstacle_clearance: Vec::with_capacity(runs),
                deadlocks: Vec::with_capacity(runs),
                max_slack: Vec::with_capacity(runs),
            };
            let r = mc::stream_runs(sc, runs, threads, seed, bar, false, &mut |r| {
                cols.push(&r);
                Ok(())
            });
            (r, cols)
        })?
    };
    if let Some(e) = bar.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
        interrupt::reset();
        return Err(e);
    }
    let streamed =
        streamed.map_err(|e| PyValueError::new_err(format!("{}: {e}", scenario.source)))?;
    if streamed.interrupted {
        return Err(PyKeyboardInterrupt::new_err(format!(
            "{}: {} of {runs} runs done",
            interrupt::MESSAGE,
            streamed.done
        )));
    }
    let sweep = sc.sweep.is_some();
    let safety = sc.safety.is_some();
    let header = mc::runs_header(&components, mc::RunColumns { sweep, safety });
    let d = PyDict::new(py);
    let k = cols.run.len();
    let mut h = header.into_iter();
    let mut put = |value: Bound<'py, PyAny>| -> PyResult<()> {
        let name = h
            .next()
            .ok_or_else(|| PyRuntimeError::new_err("runs.csv header shorter than its columns"))?;
        d.set_item(name, value)
    };
    put(array(py, cols.run, &[k])?)?;
    put(array(py, cols.seed, &[k])?)?;
    put(array(py, cols.completed, &[k])?)?;
    put(array(py, cols.left_domain, &[k])?)?;
    put(array(py, cols.saturated_commands, &[k])?)?;
    put(array(py, cols.final_error_norm, &[k])?)?;
    put(array(py, cols.max_error_norm_after_settle, &[k])?)?;
    if streamed.bound.is_some() {
        let v: Vec<bool> = cols
            .inside_bound
            .iter()
            .map(|b| b.unwrap_or(false))
            .collect();
        put(array(py, v, &[k])?)?;
    } else {
        put(array(py, vec![f64::NAN; k], &[k])?)?;
    }
    put(array(py, cols.control_energy, &[k])?)?;
    for [a, b, c] in cols.states {
        put(array(py, a, &[k])?)?;
        put(array(py, b, &[k])?)?;
        put(array(py, c, &[k])?)?;
    }
    if safety {
        put(array(py, cols.min_body_distance, &[k])?)?;
        put(array(py, cols.collision, &[k])?)?;
        put(array(py, cols.min_obstacle_clearance, &[k])?)?;
        put(array(py, cols.deadlocks, &[k])?)?;
        put(array(py, cols.max_slack, &[k])?)?;
    }
    if sweep {
        put(array(py, cols.point, &[k])?)?;
    }
    Ok(d)
}

// ---------------------------------------------------------------------------------------
// Formation maps and robot presets
// ---------------------------------------------------------------------------------------

/// A built-in formation map φ₁ (27) with its inverse (28) and Jacobians.
#[pyclass(module = "formation", name = "Formation", frozen)]
struct PyFormation {
    map: AnyFormation,
}

/// A [`CoreFormationError`] (outside the domain) as [`DomainError`].
fn domain_error(e: &CoreFormationError) -> PyErr {
    DomainError::new_err(e.to_string())
}

impl PyFormation {
    fn from_map(map: AnyFormation) -> PyResult<Self> {
        Ok(Self { map })
    }

    /// Refuses a dense Jacobian larger than [`MAX_DENSE_DIM`].
    fn check_dense(&self) -> PyResult<()> {
        let m = self.map.dim();
        if m > MAX_DENSE_DIM {
            return Err(PyValueError::new_err(format!(
                "a dense Jacobian of a formation of {} robots would be {m} × {m}; at most {MAX_DENSE_DIM} × {MAX_DENSE_DIM} (use forward/inverse differences on a smaller formation)",
                self.map.robot_count()
            )));
        }
        Ok(())
    }

    /// `values` (shape `(..., n, 2)` or `(..., 2n)` when `points`, else `(..., m)`) as
    /// rows of `width` values, with the batch shape.
    fn rows(
        &self,
        a: &PyReadonlyArrayDyn<'_, f64>,
        points: bool,
    ) -> PyResult<(Vec<usize>, Vec<f64>)> {
        let (n, m) = (self.map.robot_count(), self.map.dim());
        let shape = a.shape();
        let batch = if points && shape.len() >= 2 && shape[shape.len() - 2..] == [n, 2] {
            shape[..shape.len() - 2].to_vec()
        } else if shape.last() == Some(&m) {
            shape[..shape.len() - 1].to_vec()
        } else {
            let want = if points {
                format!("(..., {n}, 2) or (..., {m})")
            } else {
                format!("(..., {m})")
            };
            return Err(DomainError::new_err(format!(
                "an array of shape {shape:?} given; the formation of {n} robots needs shape {want}"
            )));
        };
        Ok((batch, c_order(a).into_owned()))
    }
}

#[pymethods]
impl PyFormation {
    /// A built-in formation: `kind` is `"PaperPair"`, `"LeaderDistanceAngle"`, `"Chain"`
    /// or `"CentroidAndSpread"` (the scenario's `formation:` names).
    #[new]
    #[pyo3(signature = (kind, robots = None, zeta = 0.0))]
    fn new(kind: &str, robots: Option<usize>, zeta: f64) -> PyResult<Self> {
        let need = |kind: &str| {
            let n = robots.ok_or_else(|| {
                PyValueError::new_err(format!("formation {kind} needs `robots` (n >= 2)"))
            })?;
            if n > MAX_FORMATION_ROBOTS {
                return Err(PyValueError::new_err(format!(
                    "invalid robots = {n}: must be at most {MAX_FORMATION_ROBOTS}"
                )));
            }
            Ok(n)
        };
        let spec = match kind {
            "PaperPair" => {
                if let Some(n) = robots.filter(|&n| n != 2) {
                    return Err(PyValueError::new_err(format!(
                        "invalid robots = {n}: PaperPair has 2 robots"
                    )));
                }
                FormationSpec::PaperPair { zeta }
            }
            "LeaderDistanceAngle" => FormationSpec::LeaderDistanceAngle {
                robots: need(kind)?,
                zeta,
            },
            "Chain" => FormationSpec::Chain {
                robots: need(kind)?,
                zeta,
            },
            "CentroidAndSpread" => FormationSpec::CentroidAndSpread {
                robots: need(kind)?,
                zeta,
            },
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown formation {other:?}: expected PaperPair, LeaderDistanceAngle, Chain or CentroidAndSpread"
                )));
            }
        };
        let map = spec
            .build()
            .map_err(|e: ParameterError| PyValueError::new_err(e.to_string()))?;
        Ok(Self { map })
    }

    /// Number of robots n.
    #[getter]
    fn robots(&self) -> usize {
        self.map.robot_count()
    }
    /// Dimension m = 2n of ξ and z¹.
    #[getter]
    fn dim(&self) -> usize {
        self.map.dim()
    }
    /// Names of the components of z¹.
    #[getter]
    fn states(&self) -> Vec<String> {
        self.map.components().into_iter().map(|c| c.name).collect()
    }
    /// Units of the components (`m`, `rad`, `-`).
    #[getter]
    fn units(&self) -> Vec<&'static str> {
        self.map
            .components()
            .iter()
            .map(|c| c.kind.unit())
            .collect()
    }
    /// Robot pairs (1-based) the formation links.
    #[getter]
    fn links(&self) -> Vec<(usize, usize)> {
        self.map.links().into_iter().map(|[i, j]| (i, j)).collect()
    }

    /// φ₁ (27): robots' points ξ, shape (..., n, 2) or (..., 2n) [m] → z¹, shape (..., m).
    fn forward<'py>(&self, py: Python<'py>, xi: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let a = f64_array(xi)?;
        let (batch, data) = self.rows(&a, true)?;
        let m = self.map.dim();
        let mut out = vec![0.0; data.len()];
        for (x, z) in data.chunks_exact(m).zip(out.chunks_exact_mut(m)) {
            self.map
                .forward::<f64>(x, z)
                .map_err(|e| domain_error(&e))?;
        }
        let mut shape = batch;
        shape.push(m);
        array(py, out, &shape)
    }

    /// φ₁⁻¹ (28): z¹, shape (..., m) → the robots' points, shape (..., n, 2) [m].
    fn inverse<'py>(&self, py: Python<'py>, z: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let a = f64_array(z)?;
        let (batch, data) = self.rows(&a, false)?;
        let m = self.map.dim();
        let mut out = vec![0.0; data.len()];
        for (z, x) in data.chunks_exact(m).zip(out.chunks_exact_mut(m)) {
            self.map
                .inverse::<f64>(z, x)
                .map_err(|e| domain_error(&e))?;
        }
        let mut shape = batch;
        shape.extend([self.map.robot_count(), 2]);
        array(py, out, &shape)
    }

    /// J(ξ) = ∂φ₁/∂ξ (38) at one configuration ξ, shape (n, 2) or (2n,) → (m, 2n),
    /// columns in ξ's order `x1, y1, x2, y2, …` (exact, by dual numbers).
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        xi: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.check_dense()?;
        let a = f64_array(xi)?;
        let (batch, data) = self.rows(&a, true)?;
        if !batch.is_empty() {
            return Err(DomainError::new_err(
                "jacobian takes one configuration: shape (n, 2) or (2n,)",
            ));
        }
        let j = self.map.jacobian(&data).map_err(|e| domain_error(&e))?;
        let m = self.map.dim();
        let out: Vec<f64> = (0..m)
            .flat_map(|r| (0..m).map(move |c| (r, c)))
            .map(|(r, c)| j[(r, c)])
            .collect();
        array(py, out, &[m, m])
    }

    /// J̄(z¹) = ∂φ₁⁻¹/∂z¹ (28) at one z¹, shape (m,) → (2n, m) (exact, by dual numbers).
    fn jbar<'py>(&self, py: Python<'py>, z: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.check_dense()?;
        let a = f64_array(z)?;
        let (batch, data) = self.rows(&a, false)?;
        if !batch.is_empty() {
            return Err(DomainError::new_err("jbar takes one z: shape (m,)"));
        }
        let j = self.map.jbar(&data).map_err(|e| domain_error(&e))?;
        let m = self.map.dim();
        let out: Vec<f64> = (0..m)
            .flat_map(|r| (0..m).map(move |c| (r, c)))
            .map(|(r, c)| j[(r, c)])
            .collect();
        array(py, out, &[m, m])
    }

    fn __repr__(&self) -> String {
        format!(
            "Formation(robots={}, states={:?})",
            self.map.robot_count(),
            self.states()
        )
    }
}

/// A preset as a dict: name, description, theta (6,), source, limits.
fn preset_dict<'py>(py: Python<'py>, p: &robots::Preset) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", p.name)?;
    d.set_item("description", p.description)?;
    d.set_item("theta", PyArray1::from_slice(py, &p.theta.0))?;
    d.set_item("source", p.source)?;
    let l = PyDict::new(py);
    l.set_item("u_max", p.limits.u_max)?;
    l.set_item("w_max", p.limits.w_max)?;
    l.set_item("v_max", p.limits.v_max)?;
    l.set_item("du_max", p.limits.du_max)?;
    l.set_item("dw_max", p.limits.dw_max)?;
    d.set_item("limits", l)?;
    Ok(d)
}

/// The robot presets (`formation robots`): a list of dicts.
#[pyfunction]
fn robot_presets(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let items = robots::presets()
        .iter()
        .map(|p| preset_dict(py, p))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

/// One robot preset by name (KeyError naming the presets when unknown).
#[pyfunction]
fn robot_preset<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    match robots::preset(name) {
        Some(p) => preset_dict(py, p),
        None => {
            let names: Vec<&str> = robots::presets().iter().map(|p| p.name).collect();
            Err(PyKeyError::new_err(format!(
                "unknown robot preset {name:?}; the presets are {}",
                names.join(", ")
            )))
        }
    }
}

/// The text of a scenario file, read with the scenario's size limit (for tools that want
/// the text beside the parsed scenario).
#[pyfunction]
fn read_text(path: PathBuf) -> PyResult<String> {
    read_text_limited(Path::new(&path), formation_core::io::MAX_TEXT_BYTES).map_err(|source| {
        load_error(LoadError::Io {
            file: path.display().to_string(),
            source,
        })
    })
}

/// The module `formation._formation`.
#[pymodule]
fn _formation(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyScenario>()?;
    m.add_class::<RunResult>()?;
    m.add_class::<PyControlLoop>()?;
    m.add_class::<PyFormation>()?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(identify, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo, m)?)?;
    m.add_function(wrap_pyfunction!(robot_presets, m)?)?;
    m.add_function(wrap_pyfunction!(robot_preset, m)?)?;
    m.add_function(wrap_pyfunction!(read_text, m)?)?;
    m.add_class::<barrier::PyBarrierCertificate>()?;
    m.add_function(wrap_pyfunction!(barrier::barrier_certificate, m)?)?;
    m.add_function(wrap_pyfunction!(
        barrier::create_single_integrator_barrier_certificate,
        m
    )?)?;
    m.add_function(wrap_pyfunction!(
        barrier::create_unicycle_barrier_certificate,
        m
    )?)?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("ControlError", py.get_type::<ControlError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("DomainError", py.get_type::<DomainError>())?;
    m.add("PAPER_SCENARIO", PAPER_SCENARIO)?;
    Ok(())
}
