//! Running a scenario and writing its results: `trajectory.csv`, `summary.json`.
//!
//! Both files are written under temporary names and put into place together when the run
//! ends ([`commit_with_summary`]): a failed write (a full disk) leaves the previous
//! outputs as they were, and `summary.json` always describes the `trajectory.csv` beside
//! it. A run stopped by SIGINT/SIGTERM ([`crate::interrupt`]) writes the trajectory up to
//! the signal with a summary saying `"completed": false`.

use crate::scenario::{Bounds, FilterSource, FormationSource, Record, RobotSource, Scenario};
use formation_core::io::{AtomicFile, JsonNum, Num, Short};
use formation_core::{
    Component, ComponentKind, FormationError, FormationMap, Observer, ObserverError, SimError,
    Snapshot,
};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a run failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RunError {
    /// Invalid configuration.
    #[error(transparent)]
    Parameter(#[from] formation_core::ParameterError),
    /// The simulation stopped (the outputs up to then were written).
    #[error("{source}")]
    Simulation {
        /// What stopped it.
        source: SimError,
        /// The summary of the partial run.
        summary: Box<Summary>,
    },
    /// Writing the outputs failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// Error statistics of one formation-state component.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StateError {
    /// 1-based index k (column `z{k}`).
    pub index: usize,
    /// Component name (e.g. `d12`).
    pub name: String,
    /// Unit (`m`, `rad`, `-`).
    pub unit: String,
    /// `z_des − z` at the final time (angles wrapped into (−π, π]).
    pub final_error: f64,
    /// Largest `|z_des − z|` at or after the settle time.
    pub max_abs_error_after_settle: f64,
    /// The bound it is judged against, if the scenario gives one.
    pub bound: Option<f64>,
    /// Whether `max_abs_error_after_settle < bound` (a NaN error is not within); None
    /// without a bound, or when the run stopped before the settle time (nothing judged).
    pub within_bound: Option<bool>,
    /// Integral of the absolute error, IAE = ∫ |e| dt [unit·s] (trapezoid rule on the
    /// control-period samples, over the whole run).
    pub iae: f64,
    /// Integral of time-weighted absolute error, ITAE = ∫ t |e| dt [unit·s²].
    pub itae: f64,
    /// Integral of the squared error, ISE = ∫ e² dt [unit²·s].
    pub ise: f64,
    /// Integral of time-weighted squared error, ITSE = ∫ t e² dt [unit²·s²].
    pub itse: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Whether the run reached its duration.
    pub completed: bool,
    /// The error that stopped it, if any.
    pub error: Option<String>,
    /// Last simulated time \[s\].
    pub final_time: f64,
    /// Settle time \[s\].
    pub settle_time: f64,
    /// Control periods logged.
    pub periods: usize,
    /// (period, robot) pairs whose command was clipped by a limit.
    pub saturated_commands: usize,
    /// Per formation-state component.
    pub states: Vec<StateError>,
    /// Whether every bounded component is within its bound (None without bounds): true
    /// only if the run reached its duration (so also the settle time) and every error
    /// judged after the settle time was inside; false otherwise, with
    /// [`within_bounds_reason`](Self::within_bounds_reason) when the run stopped early.
    pub within_bounds: Option<bool>,
    /// Why `within_bounds` is false although no judged error exceeded its bound: the run
    /// stopped before the settle time (nothing was judged) or before its duration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub within_bounds_reason: Option<String>,
    /// Control-energy index `∫ Σᵢ (u_ref,i² + ω_ref,i²) dt` of the commands sent (after
    /// saturation), exact for the zero-order hold [m²/s + rad²/s, summed numerically].
    pub control_energy: f64,
    /// `‖z̃‖ = ‖[z̃¹; z̃²]‖` (Euclidean, angles wrapped) at the final time: the norm bounded
    /// by (37).
    pub final_error_norm: f64,
    /// Largest `‖z̃‖` at or after the settle time.
    pub max_error_norm_after_settle: f64,
    /// Formation, limits and links of the run, for `formation plot DIR`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub setup: Option<crate::setup::RunSetup>,
    /// Bodies, obstacles and the safety filter (present only with the scenario's
    /// `safety` field: other summaries are unchanged).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetySummary>,
}

/// φ₁⁻¹ (28) of a run's formation, `z¹ ↦ ξ`, for `f64`.
type Inverse = Box<dyn Fn(&[f64], &mut [f64]) -> Result<(), FormationError> + Send + Sync>;

/// φ₁⁻¹ of a run's formation with its output buffer: each row's desired points (28).
struct DesiredPoints {
    inverse: Inverse,
    /// `ξ_d = φ₁⁻¹(z¹_d)`, `2n` values (allocated once).
    xi: Vec<f64>,
}

/// An observer that streams `trajectory.csv` and accumulates error statistics.
pub struct Recorder {
    csv: Option<AtomicFile>,
    /// Present when the recorder knows the formation map: the `x{i}_des, y{i}_des` columns.
    desired: Option<DesiredPoints>,
    path: PathBuf,
    components: Vec<Component>,
    /// Whether component k is an angle (its error is wrapped), from `components`.
    angles: Vec<bool>,
    settle: f64,
    /// Last time, final errors, max |error| after settle.
    last_t: f64,
    final_err: Vec<f64>,
    max_after: Vec<f64>,
    /// Samples at or after the settle time.
    judged: usize,
    periods: usize,
    saturated: usize,
    io_error: Option<std::io::Error>,
    /// IAE, ITAE, ISE, ITSE accumulators per component.
    indices: Vec<[f64; 4]>,
    /// The previous sample's time and |e| per component, for the trapezoid rule.
    prev: Option<f64>,
    prev_abs: Vec<f64>,
    /// Control energy and the previous sample's Σ(u_ref² + ω_ref²) (held over the period).
    energy: f64,
    prev_power: f64,
    final_norm: f64,
    max_norm_after: f64,
    /// Write every `stride`-th period (scenario field `record`), and the last one.
    stride: u64,
    /// The latest row, unformatted (O(n) numbers, reused for every row): with stride > 1
    /// a row that is not written costs a copy, not its formatting; `finish_parts` writes
    /// it if it is the last.
    pending: Row,
    /// Body and obstacle distances, with a scenario's `safety`.
    geometry: Option<GeometryMeter>,
}

/// Columns appended after the [`csv_header`] contract: `sat{i}` (1 when a limit clipped
/// robot i's command in that period, else 0), one per robot.
pub fn saturation_header(robots: usize) -> Vec<String> {
    (1..=robots).map(|i| format!("sat{i}")).collect()
}

/// Columns appended after [`saturation_header`] by a recorder that knows the formation
/// map ([`Recorder::for_formation`]): `x{i}_des, y{i}_des`, robot i's desired output point
/// `φ₁⁻¹(z¹_d(t))` (eq. 28) \[m\], one pair per robot. `NaN` in a row where `z¹_d(t)` lies
/// outside the domain of φ₁⁻¹.
pub fn desired_header(robots: usize) -> Vec<String> {
    (1..=robots)
        .flat_map(|i| [format!("x{i}_des"), format!("y{i}_des")])
        .collect()
}

/// The header of `trajectory.csv`: `t`, per robot `x{i},y{i},psi{i},u{i},w{i},u_ref{i},w_ref{i}`,
/// per formation state `z{k},z{k}_des`.
pub fn csv_header(robots: usize, states: usize) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    for i in 1..=robots {
        for c in ["x", "y", "psi", "u", "w", "u_ref", "w_ref"] {
            h.push(format!("{c}{i}"));
        }
    }
    for k in 1..=states {
        h.push(format!("z{k}"));
        h.push(format!("z{k}_des"));
    }
    h
}

impl Recorder {
    /// A recorder writing `dir/trajectory.csv` (or only statistics when `dir` is None)
    /// with the columns [`csv_header`] and [`saturation_header`]: without the formation
    /// map it cannot write the desired points ([`desired_header`]); runs use
    /// [`for_formation`](Self::for_formation). The CSV goes to a temporary file;
    /// [`finish_parts`](Self::finish_parts) hands it back uncommitted,
    /// [`finish`](Self::finish) renames it into place.
    ///
    /// Every observed period first checks [`crate::interrupt::requested`]: after a
    /// signal the recorder stops the run with [`ObserverError::Interrupted`] (the
    /// summary's error then says [`crate::interrupt::MESSAGE`]).
    ///
    /// # Errors
    /// The temporary CSV cannot be created or written.
    pub fn new(
        dir: Option<&Path>,
        robots: usize,
        components: Vec<Component>,
        settle: f64,
    ) -> Result<Self, RunError> {
        Self::create(dir, robots, components, settle, None)
    }

    /// As [`new`](Self::new) for the robots and components of `map`, and with the
    /// trailing columns [`desired_header`]: each row's `φ₁⁻¹(z¹_d(t))` (28), computed with
    /// `map` (a clone is kept; nothing is allocated per row). What `formation plot`
    /// draws the desired paths from, for any formation.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn for_formation<M: FormationMap + Clone + 'static>(
        dir: Option<&Path>,
        map: &M,
        settle: f64,
    ) -> Result<Self, RunError> {
        let (n, components) = (map.robot_count(), map.components());
        let map = map.clone();
        let desired = DesiredPoints {
            xi: vec![0.0; 2 * n],
            inverse: Box::new(move |z, xi| map.inverse::<f64>(z, xi)),
        };
        Self::create(dir, n, components, settle, Some(desired))
    }

    fn create(
        dir: Option<&Path>,
        robots: usize,
        components: Vec<Component>,
        settle: f64,
        desired: Option<DesiredPoints>,
    ) -> Result<Self, RunError> {
        let path = dir.map(|d| d.join("trajectory.csv")).unwrap_or_default();
        let csv = match dir {
            Some(_) => {
                let mut w = AtomicFile::create(&path).map_err(|source| RunError::Io {
                    path: path.clone(),
                    source,
                })?;
                let mut header = csv_header(robots, components.len());
                header.extend(saturation_header(robots));
                if desired.is_some() {
                    header.extend(desired_header(robots));
                }
                writeln!(w, "{}", header.join(",")).map_err(|source| RunError::Io {
                    path: path.clone(),
                    source,
                })?;
                Some(w)
            }
            None => None,
        };
        let m = components.len();
        Ok(Self {
            csv,
            desired,
            path,
            angles: components.iter().map(|c| c.kind.is_angle()).collect(),
            components,
            settle,
            last_t: 0.0,
            final_err: vec![f64::NAN; m],
            max_after: vec![0.0; m],
            judged: 0,
            periods: 0,
            saturated: 0,
            io_error: None,
            indices: vec![[0.0; 4]; m],
            prev: None,
            prev_abs: vec![0.0; m],
            energy: 0.0,
            prev_power: 0.0,
            final_norm: f64::NAN,
            max_norm_after: 0.0,
            stride: 1,
            pending: Row::default(),
            geometry: None,
        })
    }

    /// Writes only every k-th control period to the CSV (rows at t = 0, k·T, 2k·T, …)
    /// and always the last one (scenario field `record`); the summary's metrics are
    /// still computed on every period. `Every(0)` is taken as `Every(1)` (validation
    /// refuses it).
    #[must_use]
    pub fn with_record(mut self, record: Record) -> Self {
        self.stride = record.stride().max(1);
        self
    }

    /// Also measures the bodies' distances ([`GeometryMeter`]) into the summary's
    /// `safety`.
    #[must_use]
    pub fn with_geometry(mut self, meter: GeometryMeter) -> Self {
        self.geometry = Some(meter);
        self
    }

    /// Flushes the CSV, renames it into place, and returns the summary.
    ///
    /// # Errors
    /// Writing the CSV failed (the previous file is then left as it was).
    pub fn finish(
        self,
        scenario: &str,
        bounds: Option<Bounds>,
        error: Option<&SimError>,
    ) -> Result<Summary, RunError> {
        let (summary, csv) = self.finish_parts(scenario, bounds, error)?;
        if let Some(f) = csv {
            let path = f.target().to_path_buf();
            f.commit().map_err(|source| RunError::Io { path, source })?;
        }
        Ok(summary)
    }

    /// Flushes the CSV and returns the summary with the CSV still under its temporary
    /// name (see [`commit_with_summary`]).
    ///
    /// # Errors
    /// Writing the CSV failed.
    pub fn finish_parts(
        mut self,
        scenario: &str,
        bounds: Option<Bounds>,
        error: Option<&SimError>,
    ) -> Result<(Summary, Option<AtomicFile>), RunError> {
        let last = self.pending.held.then_some(&self.pending);
        if let Some(w) = self.csv.as_mut()
            && let Err(source) = last
                .map_or(Ok(()), |row| row.write_to(w, self.desired.as_mut()))
                .and_then(|()| w.flush())
        {
            return Err(RunError::Io {
                path: self.path,
                source,
            });
        }
        if let Some(source) = self.io_error.take() {
            return Err(RunError::Io {
                path: self.path,
                source,
            });
        }
        let reached = self.judged > 0;
        let states: Vec<StateError> = self
            .components
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let bound = bounds.and_then(|b| match c.kind {
                    ComponentKind::Length | ComponentKind::Position => Some(b.length),
                    ComponentKind::Angle { .. } => Some(b.angle),
                    ComponentKind::Dimensionless => None,
                });
                StateError {
                    index: k + 1,
                    name: c.name.clone(),
                    unit: c.kind.unit().to_string(),
                    final_error: self.final_err[k],
                    max_abs_error_after_settle: self.max_after[k],
                    bound,
                    within_bound: bound.filter(|_| reached).map(|b| self.max_after[k] < b),
                    iae: self.indices[k][0],
                    itae: self.indices[k][1],
                    ise: self.indices[k][2],
                    itse: self.indices[k][3],
                }
            })
            .collect();
        let completed = error.is_none();
        let exceeded = states.iter().any(|s| s.within_bound == Some(false));
        let within_bounds = bounds.map(|_| reached && completed && !exceeded);
        let within_bounds_reason = match (bounds, reached, completed, exceeded) {
            (None, ..) | (_, true, true, _) | (_, true, _, true) => None,
            (_, false, ..) => Some(format!(
                "the run stopped at t = {} s, before the settle time {} s, so no post-settle error was judged",
                seconds(self.last_t),
                seconds(self.settle)
            )),
            (_, true, false, false) => Some(format!(
                "the run stopped at t = {} s, before its end (the errors judged until then are within the bounds)",
                seconds(self.last_t)
            )),
        };
        let summary = Summary {
            scenario: scenario.to_string(),
            completed: error.is_none(),
            error: error.map(|e| e.to_string()),
            final_time: self.last_t,
            settle_time: self.settle,
            periods: self.periods,
            saturated_commands: self.saturated,
            states,
            within_bounds,
            within_bounds_reason,
            control_energy: self.energy,
            final_error_norm: self.final_norm,
            max_error_norm_after_settle: self.max_norm_after,
            setup: None,
            safety: self.geometry.as_ref().map(GeometryMeter::summary),
        };
        Ok((summary, self.csv))
    }
}

impl Observer for Recorder {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        if crate::interrupt::requested() {
            return Err(ObserverError::Interrupted);
        }
        self.last_t = s.t;
        self.periods += 1;
        if let Some(g) = self.geometry.as_mut() {
            g.observe(s.t, s.telemetry);
        }
        self.saturated += s.saturated.iter().filter(|&&b| b).count();
        let after = s.t >= self.settle - 1e-9;
        self.judged += usize::from(after);
        let m = self.components.len();
        let (z1, z1_desired) = (&s.z1[..m], &s.z1_desired[..m]);
        let (z2, z2_desired) = (&s.z2[..m], &s.z2_desired[..m]);
        // the errors z̃¹ of (31), then one pass per quantity, so that the loops vectorize
        formation_core::component_errors(&self.angles, z1_desired, z1, &mut self.final_err);
        // A NaN error is kept (f64::max would drop it), so it is never "within".
        if after {
            for (max_after, &e) in self.max_after.iter_mut().zip(&self.final_err) {
                *max_after = nan_max(*max_after, e.abs());
            }
        }
        // |z̃|² in component order (one chain of additions, as before)
        let mut norm2 = 0.0;
        for (&e, (&z2d, &z2)) in self.final_err.iter().zip(z2_desired.iter().zip(z2)) {
            let e2 = z2d - z2;
            norm2 += e * e + e2 * e2;
        }
        // the trapezoidal IAE, ITAE, ISE, ITSE of each component since the last period
        let dt = self.prev.map(|t0| s.t - t0);
        let rows = self.indices.iter_mut().zip(&mut self.prev_abs);
        match (dt, self.prev) {
            (Some(dt), Some(t0)) => {
                for ((acc, prev_abs), &e) in rows.zip(&self.final_err) {
                    let (a0, a) = (*prev_abs, e.abs());
                    acc[0] += 0.5 * dt * (a0 + a);
                    acc[1] += 0.5 * dt * (t0 * a0 + s.t * a);
                    acc[2] += 0.5 * dt * (a0 * a0 + a * a);
                    acc[3] += 0.5 * dt * (t0 * a0 * a0 + s.t * a * a);
                    *prev_abs = a;
                }
            }
            _ => {
                for ((_, prev_abs), &e) in rows.zip(&self.final_err) {
                    *prev_abs = e.abs();
                }
            }
        }
        let norm = norm2.sqrt();
        self.final_norm = norm;
        if after {
            self.max_norm_after = nan_max(self.max_norm_after, norm);
        }
        if let Some(dt) = dt {
            self.energy += self.prev_power * dt;
        }
        self.prev_power = s
            .commands
            .iter()
            .map(|c| c.u_ref * c.u_ref + c.w_ref * c.w_ref + c.v_ref * c.v_ref)
            .sum();
        self.prev = Some(s.t);
        if let Some(w) = self.csv.as_mut() {
            let row = &mut self.pending;
            row.fill(s, self.components.len());
            // every stride-th row now; the others are kept until the next (the last is
            // written by finish_parts)
            row.held = !((self.periods - 1) as u64).is_multiple_of(self.stride);
            let r = if row.held {
                Ok(())
            } else {
                row.write_to(w, self.desired.as_mut())
            };
            if let Err(e) = r {
                let msg = format!("cannot write {}: {e}", self.path.display());
                let failed = ObserverError::failed(std::io::Error::new(e.kind(), msg));
                self.io_error = Some(e);
                return Err(failed);
            }
        }
        Ok(())
    }
}

/// A time in messages: rounded to the millisecond (`2346.2`, not `2346.2000000000003`),
/// in exponent form when huge ([`Num`]).
pub fn seconds(t: f64) -> Num {
    let r = (t * 1e3).round() / 1e3;
    Num(if r.is_finite() { r } else { t })
}

/// The larger of `a` and `b`, NaN if either is (`f64::max` would drop a NaN).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// One CSV row (no allocation: numbers are written straight into the buffer), with the
/// desired points `φ₁⁻¹(z¹_d)` when the map is known (`NaN` outside its domain).
/// One row of `trajectory.csv` as numbers ([`csv_header`]'s order): `t`, each robot's
/// pose, velocities and commands, each component's `z¹` and `z¹_d`, then the `sat{i}`
/// flags, then the desired points (when the map is known).
#[derive(Debug, Default)]
struct Row {
    /// `t`, the robots' columns and the `z¹, z¹_d` pairs.
    values: Vec<f64>,
    saturated: Vec<bool>,
    /// `z¹_d`, turned into the desired points only when the row is written.
    z1_desired: Vec<f64>,
    /// Filled and not yet written.
    held: bool,
}

impl Row {
    /// The row of snapshot `s` (`m` formation components).
    fn fill(&mut self, s: &Snapshot<'_>, m: usize) {
        // overwritten in place (sized once): stores only, no length or capacity update
        let n = s.telemetry.len().min(s.commands.len());
        let v = &mut self.values;
        v.resize(1 + 7 * n + 2 * m, 0.0);
        v[0] = s.t;
        let (robots, formation) = v[1..].split_at_mut(7 * n);
        for (row, (tel, c)) in robots
            .chunks_exact_mut(7)
            .zip(s.telemetry.iter().zip(s.commands))
        {
            row.copy_from_slice(&[tel.x, tel.y, tel.psi, tel.u, tel.w, c.u_ref, c.w_ref]);
        }
        let z = s.z1[..m].iter().zip(&s.z1_desired[..m]);
        for (row, (&z1, &z1d)) in formation.chunks_exact_mut(2).zip(z) {
            row.copy_from_slice(&[z1, z1d]);
        }
        self.saturated.clear();
        self.saturated.extend_from_slice(s.saturated);
        self.z1_desired.clear();
        self.z1_desired.extend_from_slice(&s.z1_desired[..m]);
    }

    /// Writes the row, shortest round-trip floats ([`Short`]), and its line end; the
    /// desired points by `desired`'s inverse map (NaN where z¹_d is outside its domain).
    fn write_to<W: Write>(
        &self,
        w: &mut W,
        desired: Option<&mut DesiredPoints>,
    ) -> std::io::Result<()> {
        for (k, &v) in self.values.iter().enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            Short(v).write_to(w)?;
        }
        for &sat in &self.saturated {
            w.write_all(if sat { b",1" } else { b",0" })?;
        }
        if let Some(d) = desired {
            if (d.inverse)(&self.z1_desired, &mut d.xi).is_err() {
                d.xi.fill(f64::NAN);
            }
            for &v in &d.xi {
                w.write_all(b",")?;
                Short(v).write_to(w)?;
            }
        }
        writeln!(w)
    }
}

/// What a finished (or stopped) run produced.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The summary (also in `summary.json`).
    pub summary: Summary,
    /// Where the outputs are.
    pub out_dir: Option<PathBuf>,
}

/// Runs `scenario`, writing `trajectory.csv` and `summary.json` into `out_dir` (created
/// if needed) when given. On a simulation failure the outputs up to the failure are
/// still written and the error carries the partial summary; so on an interrupt
/// ([`crate::interrupt`]: the summary's error says so, `"completed": false`).
///
/// The files are put into place only when the run ends ([`commit_with_summary`]): on a
/// write failure the previous outputs are left as they were; the pictures of a previous
/// run in `out_dir` ([`RUN_FIGURES`]) are removed with them, as they no longer describe
/// its trajectory.
///
/// Any formation source works (a user's own formation too): the CSV's desired points
/// (`x{i}_des, y{i}_des`) and the summary's `setup` (limits and the map's links) are all
/// that the pictures need, whatever the formation's type.
pub fn run_scenario<F: FormationSource, R: RobotSource, S: FilterSource>(
    scenario: &Scenario<F, R, S>,
    out_dir: Option<&Path>,
) -> Result<RunReport, RunError> {
    let (mut sim, x0) = scenario.build()?;
    if let Some(d) = out_dir {
        std::fs::create_dir_all(d).map_err(|source| RunError::Io {
            path: d.to_path_buf(),
            source,
        })?;
    }
    let map = sim.controller().formation().map();
    let mut rec =
        Recorder::for_formation(out_dir, map, scenario.settle_time)?.with_record(scenario.record);
    if let Some(meter) = geometry_meter(scenario, &sim)? {
        rec = rec.with_geometry(meter);
    }
    let result = sim.run(&x0, &mut rec);
    let err = result.as_ref().err();
    let (mut summary, csv) = rec.finish_parts(&scenario.name, scenario.bounds, err)?;
    add_filter_stats(&mut summary, &sim);
    if let Some(SimError::Observer {
        source: ObserverError::Interrupted,
        ..
    }) = err
    {
        summary.error = Some(format!(
            "{} at t = {} s",
            crate::interrupt::MESSAGE,
            seconds(summary.final_time)
        ));
    }
    summary.setup = crate::setup::RunSetup::from_scenario(scenario).ok();
    if let (Some(d), Some(csv)) = (out_dir, csv) {
        let text = to_json_pretty(&summary) + "\n";
        commit_with_summary(csv, &d.join("summary.json"), &text, &RUN_FIGURES)
            .map_err(|(path, source)| RunError::Io { path, source })?;
    }
    match result {
        Ok(_) => Ok(RunReport {
            summary,
            out_dir: out_dir.map(Path::to_path_buf),
        }),
        Err(source) => Err(RunError::Simulation {
            source,
            summary: Box::new(summary),
        }),
    }
}

/// The [`GeometryMeter`] of a scenario with a `safety` field (None without), for its
/// simulator `sim`.
///
/// # Errors
/// A body that cannot be built (as [`Scenario::body`]).
pub fn geometry_meter<F: FormationSource, R: RobotSource, S: FilterSource, M>(
    scenario: &Scenario<F, R, S>,
    sim: &formation_core::Simulator<robots::AnyRobot, M>,
) -> Result<Option<GeometryMeter>, formation_core::ParameterError>
where
    M: FormationMap,
{
    let Some(spec) = &scenario.safety else {
        return Ok(None);
    };
    let bodies = (0..scenario.robots.len())
        .map(|i| scenario.body(i))
        .collect::<Result<Vec<_>, _>>()?;
    let filter = sim
        .control_loop()
        .safety()
        .map_or("off", |s| s.filter_name())
        .to_string();
    Ok(Some(GeometryMeter::new(filter, bodies, spec.obstacles())))
}

/// Adds the filter's record of `sim`'s run (if it has a safety stage) to `summary`'s
/// `safety`.
pub fn add_filter_stats<M: FormationMap>(
    summary: &mut Summary,
    sim: &formation_core::Simulator<robots::AnyRobot, M>,
) {
    if let (Some(s), Some(stage)) = (summary.safety.as_mut(), sim.control_loop().safety()) {
        s.add_filter(stage.monitor());
    }
}

/// `serde_json`'s pretty printer with the floats written as [`JsonNum`]: shortest
/// round-trip digits, with an exponent when that is shorter (so the floats of
/// `summary.json` are written as those of `trajectory.csv`).
struct ShortFloats(serde_json::ser::PrettyFormatter<'static>);

impl serde_json::ser::Formatter for ShortFloats {
    fn write_f64<W: ?Sized + Write>(&mut self, w: &mut W, value: f64) -> std::io::Result<()> {
        write!(w, "{}", JsonNum(value))
    }
    fn write_f32<W: ?Sized + Write>(&mut self, w: &mut W, value: f32) -> std::io::Result<()> {
        // f32 → f64 is exact; the shortest f64 digits of it read back to the same f32.
        write!(w, "{}", JsonNum(f64::from(value)))
    }
    fn begin_array<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.begin_array(w)
    }
    fn end_array<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.end_array(w)
    }
    fn begin_array_value<W: ?Sized + Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        self.0.begin_array_value(w, first)
    }
    fn end_array_value<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.end_array_value(w)
    }
    fn begin_object<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.begin_object(w)
    }
    fn end_object<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.end_object(w)
    }
    fn begin_object_key<W: ?Sized + Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        self.0.begin_object_key(w, first)
    }
    fn begin_object_value<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.begin_object_value(w)
    }
    fn end_object_value<W: ?Sized + Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.0.end_object_value(w)
    }
}

/// `value` as pretty JSON (as `serde_json::to_string_pretty`), with every float in
/// shortest round-trip form with an exponent when that is shorter ([`JsonNum`]: `5e-324`,
/// `1e-7`, `0.1`, `30.0`; NaN and ±∞ as `null`). Used for `summary.json`.
///
/// # Panics
/// Never for the project's types (they serialize to JSON without error: no map with
/// non-string keys).
pub fn to_json_pretty<T: Serialize + ?Sized>(value: &T) -> String {
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(
        &mut out,
        ShortFloats(serde_json::ser::PrettyFormatter::new()),
    );
    value
        .serialize(&mut ser)
        .expect("the value serializes to JSON");
    String::from_utf8(out).expect("serde_json writes UTF-8")
}

/// The pictures of a run (`formation plot`), removed when a new trajectory replaces the
/// one they show.
pub const RUN_FIGURES: [&str; 7] = [
    "trajectory.svg",
    "trajectory.png",
    "errors.svg",
    "errors.png",
    "commands.svg",
    "commands.png",
    "replay.gif",
];

/// Puts `data` (complete, under its temporary name) and a summary of it into place, so
/// that the summary beside the data always describes it:
///
/// 1. the summary is written to its own temporary file;
/// 2. the previous summary (if any) is moved aside to a hidden backup;
/// 3. `data` is renamed into place (on failure the backup is moved back: the previous
///    outputs are intact);
/// 4. the files named in `stale` (pictures of the previous data) are removed;
/// 5. the summary is renamed into place and the backup removed.
///
/// A crash between 3 and 5 leaves the new data with no summary beside it (and a hidden
/// backup), never the old summary beside the new data.
///
/// # Errors
/// The file that could not be written, with the error.
pub fn commit_with_summary(
    mut data: AtomicFile,
    summary_path: &Path,
    summary_text: &str,
    stale: &[&str],
) -> Result<(), (PathBuf, std::io::Error)> {
    let spath = || summary_path.to_path_buf();
    let dpath = data.target().to_path_buf();
    let mut summary = AtomicFile::create(summary_path).map_err(|e| (spath(), e))?;
    summary
        .write_all(summary_text.as_bytes())
        .and_then(|()| summary.flush())
        .map_err(|e| (spath(), e))?;
    data.flush().map_err(|e| (dpath.clone(), e))?;
    let name = summary_path
        .file_name()
        .unwrap_or_default()
        .to_string_lossy();
    let backup = summary_path.with_file_name(format!(".{name}.old-{}", std::process::id()));
    let backed_up = match std::fs::rename(summary_path, &backup) {
        Ok(()) => true,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err((spath(), e)),
    };
    if let Err(e) = data.commit() {
        if backed_up {
            let _ = std::fs::rename(&backup, summary_path);
        }
        return Err((dpath, e));
    }
    if let Some(dir) = dpath.parent() {
        for f in stale {
            let _ = std::fs::remove_file(dir.join(f));
        }
    }
    let result = summary.commit().map_err(|e| (spath(), e));
    if backed_up {
        let _ = std::fs::remove_file(&backup);
    }
    result
}

/// The table printed after a run: per state, final error, max |error| after settle, and
/// the bound; then one line judging the bounds (when the scenario gives any).
pub fn format_table(s: &Summary) -> String {
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        out,
        "{:<4} {:<10} {:>14} {:>22} {:>12} {:>6}",
        "k", "state", "final error", "max |error| after", "bound", "ok"
    );
    let _ = writeln!(
        out,
        "{:<4} {:<10} {:>14} {:>22}",
        "",
        "",
        "",
        format!("t >= {} s", Num(s.settle_time))
    );
    // Whether any sample lay at or after the settle time (the last one is the latest).
    let judged = s.periods > 0 && s.final_time >= s.settle_time - 1e-9;
    for st in &s.states {
        let bound = st
            .bound
            .map(|b| format!("< {} {}", Num(b), st.unit))
            .unwrap_or_else(|| "-".into());
        let ok = match (st.within_bound, st.bound) {
            (Some(true), _) => "yes",
            (Some(false), _) => "NO",
            (None, Some(_)) => "not judged",
            (None, None) => "-",
        };
        let after = if judged {
            format!("{:>19.3e} {:<2}", st.max_abs_error_after_settle, st.unit)
        } else {
            format!("{:>19} {:<2}", "-", "")
        };
        let _ = writeln!(
            out,
            "z{:<3} {:<10} {:>11.3e} {:<2} {after} {:>12} {:>6}",
            st.index, st.name, st.final_error, st.unit, bound, ok
        );
    }
    if let Some(v) = verdict(s) {
        let _ = writeln!(out, "{v}");
    }
    if let Some(safety) = &s.safety {
        out.push_str(&safety.format());
    }
    out
}

/// The line judging the bounds: all within, some exceeded, or why not within although
/// nothing exceeded (the run stopped early). None without bounds.
pub fn verdict(s: &Summary) -> Option<String> {
    Some(match (s.within_bounds?, &s.within_bounds_reason) {
        (true, _) => "All post-settle errors are within the bounds.".to_string(),
        (false, None) => "Some post-settle errors exceed the bounds.".to_string(),
        (false, Some(why)) => format!("Not within the bounds: {why}."),
    })
}

/// Measures a run's geometry on the plant's true states: the smallest body-to-body
/// clearance over all pairs and the smallest body-to-obstacle clearance, each period
/// (`O(n² + n·obstacles)`, no allocation).
#[derive(Debug, Clone)]
pub struct GeometryMeter {
    filter: String,
    bodies: Vec<formation_core::safety::Body>,
    obstacles: Vec<formation_core::safety::Obstacle>,
    min_body: f64,
    min_body_time: Option<f64>,
    min_body_robots: Option<[usize; 2]>,
    contact_periods: usize,
    min_obstacle: f64,
    min_obstacle_time: Option<f64>,
    min_obstacle_pair: Option<[usize; 2]>,
    obstacle_contact_periods: usize,
}

impl GeometryMeter {
    /// A meter for robots with `bodies` (one per robot) among `obstacles` (moving discs
    /// as at t = 0), for a run filtered by `filter` (its name, or "off").
    pub fn new(
        filter: impl Into<String>,
        bodies: Vec<formation_core::safety::Body>,
        obstacles: Vec<formation_core::safety::Obstacle>,
    ) -> Self {
        Self {
            filter: filter.into(),
            bodies,
            obstacles,
            min_body: f64::INFINITY,
            min_body_time: None,
            min_body_robots: None,
            contact_periods: 0,
            min_obstacle: f64::INFINITY,
            min_obstacle_time: None,
            min_obstacle_pair: None,
            obstacle_contact_periods: 0,
        }
    }

    /// Measures one period's true telemetry (output points `x, y`, headings `ψ`) at `t`.
    pub fn observe(&mut self, t: f64, telemetry: &[formation_core::Telemetry]) {
        use formation_core::nalgebra::Vector2;
        use formation_core::safety::body_clearance;
        let n = telemetry.len().min(self.bodies.len());
        let mut contact = false;
        for i in 0..n {
            let (a, ba) = (&telemetry[i], &self.bodies[i]);
            let ha = Vector2::new(a.x, a.y);
            for j in i + 1..n {
                let (b, bb) = (&telemetry[j], &self.bodies[j]);
                let c = body_clearance(ha, a.psi, ba, Vector2::new(b.x, b.y), b.psi, bb);
                contact |= c < 0.0;
                if c < self.min_body {
                    self.min_body = c;
                    self.min_body_time = Some(t);
                    self.min_body_robots = Some([i + 1, j + 1]);
                }
            }
        }
        self.contact_periods += usize::from(contact);
        let mut touch = false;
        for i in 0..n {
            let a = &telemetry[i];
            let ha = Vector2::new(a.x, a.y);
            for (k, o) in self.obstacles.iter().enumerate() {
                let c = o.at(t).body_clearance(ha, a.psi, &self.bodies[i]);
                touch |= c < 0.0;
                if c < self.min_obstacle {
                    self.min_obstacle = c;
                    self.min_obstacle_time = Some(t);
                    self.min_obstacle_pair = Some([i + 1, k + 1]);
                }
            }
        }
        self.obstacle_contact_periods += usize::from(touch);
    }

    /// The summary of what was measured (the filter's part empty: see
    /// [`SafetySummary::add_filter`]).
    pub fn summary(&self) -> SafetySummary {
        let finite = |v: f64| v.is_finite().then_some(v);
        SafetySummary {
            filter: self.filter.clone(),
            body_radii: self.bodies.iter().map(|b| b.radius).collect(),
            body_offsets: self.bodies.iter().map(|b| b.offset).collect(),
            obstacles: self.obstacles.clone(),
            min_body_distance: finite(self.min_body),
            min_body_distance_time: self.min_body_time,
            min_body_distance_robots: self.min_body_robots,
            collision: self.contact_periods > 0,
            contact_periods: self.contact_periods,
            min_obstacle_clearance: finite(self.min_obstacle),
            min_obstacle_clearance_time: self.min_obstacle_time,
            min_obstacle_clearance_robot_obstacle: self.min_obstacle_pair,
            obstacle_contact: self.obstacle_contact_periods > 0,
            obstacle_contact_periods: self.obstacle_contact_periods,
            filter_stats: None,
        }
    }
}

/// `summary.json`'s `safety` (present when the scenario has a `safety` field).
/// Distances are clearances between the body discs \[m\] (negative: overlap), measured
/// on the plant's true states every control period; robots and obstacles 1-based.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SafetySummary {
    /// The filter's name (`cbf`), or `off`.
    pub filter: String,
    /// Each robot's body radius \[m\].
    pub body_radii: Vec<f64>,
    /// Each robot's output-point offset `a` \[m\] (the body disc is centred `a` behind
    /// `h`).
    pub body_offsets: Vec<f64>,
    /// The scenario's obstacles (a polygon as its edges; a moving disc where it is at
    /// t = 0), for the pictures.
    pub obstacles: Vec<formation_core::safety::Obstacle>,
    /// Smallest body-to-body clearance over all pairs \[m\] (None for one robot).
    pub min_body_distance: Option<f64>,
    /// When \[s\].
    pub min_body_distance_time: Option<f64>,
    /// Which two robots.
    pub min_body_distance_robots: Option<[usize; 2]>,
    /// Whether two bodies ever overlapped (`min_body_distance < 0`).
    pub collision: bool,
    /// Periods in which some two bodies overlapped.
    pub contact_periods: usize,
    /// Smallest body-to-obstacle clearance \[m\] (None without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// When \[s\].
    pub min_obstacle_clearance_time: Option<f64>,
    /// Which robot and obstacle.
    pub min_obstacle_clearance_robot_obstacle: Option<[usize; 2]>,
    /// Whether a body ever overlapped an obstacle.
    pub obstacle_contact: bool,
    /// Periods in which some body overlapped an obstacle.
    pub obstacle_contact_periods: usize,
    /// What the filter did (None with `filter: Off`).
    #[serde(flatten)]
    pub filter_stats: Option<FilterStats>,
}

/// Periods per QP status.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct QpStatuses {
    /// `υ_nom` passed unchanged (no solve).
    pub inactive: usize,
    /// Solved to the tolerance.
    pub solved: usize,
    /// Solved to reduced accuracy.
    pub almost_solved: usize,
}

/// A run of periods in which the barriers needed slack.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SlackRecord {
    /// First period \[s\].
    pub start: f64,
    /// Last period \[s\].
    pub end: f64,
    /// Largest slack [m/s²].
    pub max_slack: f64,
    /// The robots (1-based) of the barrier binding then.
    pub robots: Vec<usize>,
    /// The obstacle (1-based) when that barrier was a robot's with an obstacle.
    pub obstacle: Option<usize>,
}

/// A detected deadlock.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DeadlockRecord {
    /// When the stall began \[s\].
    pub start: f64,
    /// When it was reported \[s\].
    pub detected: f64,
    /// The robots (1-based) still and held back by the filter.
    pub robots: Vec<usize>,
    /// `‖z¹_d − z¹‖` then.
    pub formation_error: f64,
}

/// The filter's part of [`SafetySummary`] (flattened into it).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FilterStats {
    /// Periods filtered.
    pub filter_periods: usize,
    /// Periods in which the filter changed the commands.
    pub active_periods: usize,
    /// Periods per QP status.
    pub qp_status: QpStatuses,
    /// Largest slack σ [m/s²] (0: every barrier was met as asked).
    pub max_slack: f64,
    /// When \[s\].
    pub max_slack_time: Option<f64>,
    /// Periods with positive slack.
    pub slack_periods: usize,
    /// The slack episodes (the honest-failure record).
    pub slack_episodes: Vec<SlackRecord>,
    /// The deadlocks.
    pub deadlocks: Vec<DeadlockRecord>,
    /// Episodes and deadlocks beyond the first 64 of each, counted only.
    pub dropped_records: usize,
    /// `∫ ‖υ − υ_nom‖ dt` [m/s]: the cost of safety.
    pub correction_integral: f64,
    /// Barriers whose start condition failed, summed over the periods.
    pub start_condition_violations: usize,
    /// Median filter time per period \[s\] (±1 %).
    pub filter_time_median: Option<f64>,
    /// 99th percentile of the filter time per period \[s\] (±1 %).
    pub filter_time_p99: Option<f64>,
}

fn constraint_robots(c: Option<formation_core::safety::Constraint>) -> (Vec<usize>, Option<usize>) {
    use formation_core::safety::Constraint;
    match c {
        Some(Constraint::Pair { first, second }) => (vec![first + 1, second + 1], None),
        Some(Constraint::Obstacle { robot, obstacle }) => (vec![robot + 1], Some(obstacle + 1)),
        None => (Vec::new(), None),
    }
}

impl SafetySummary {
    /// Adds what the filter did over the run.
    pub fn add_filter(&mut self, m: &formation_core::SafetyMonitor) {
        let (median, p99) = m.time_quantiles().unzip();
        self.filter_stats = Some(FilterStats {
            filter_periods: m.periods,
            active_periods: m.active_periods,
            qp_status: QpStatuses {
                inactive: m.statuses[0],
                solved: m.statuses[1],
                almost_solved: m.statuses[2],
            },
            max_slack: m.max_slack,
            max_slack_time: m.max_slack_time,
            slack_periods: m.slack_periods,
            slack_episodes: m
                .slack_episodes
                .iter()
                .map(|e| {
                    let (robots, obstacle) = constraint_robots(e.binding);
                    SlackRecord {
                        start: e.start,
                        end: e.end,
                        max_slack: e.max_slack,
                        robots,
                        obstacle,
                    }
                })
                .collect(),
            deadlocks: m
                .deadlocks
                .iter()
                .map(|d| DeadlockRecord {
                    start: d.start,
                    detected: d.detected,
                    robots: d.robots.iter().map(|r| r + 1).collect(),
                    formation_error: d.error,
                })
                .collect(),
            dropped_records: m.dropped,
            correction_integral: m.correction_integral,
            start_condition_violations: m.start_condition_violations,
            filter_time_median: median,
            filter_time_p99: p99,
        });
    }

    /// The lines printed after a run's table.
    pub fn format(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::new();
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(out, "safety (filter: {}):", self.filter);
        let _ = writeln!(
            out,
            "  min body-to-body distance {} m at t = {} s (robots {}){}",
            opt(self.min_body_distance),
            opt(self.min_body_distance_time),
            self.min_body_distance_robots
                .map_or_else(|| "-".into(), |[a, b]| format!("{a} and {b}")),
            if self.collision {
                format!(": COLLISION in {} periods", self.contact_periods)
            } else {
                String::new()
            }
        );
        if let Some(c) = self.min_obstacle_clearance {
            let _ = writeln!(
                out,
                "  min obstacle clearance {c:.3} m at t = {} s{}",
                opt(self.min_obstacle_clearance_time),
                if self.obstacle_contact {
                    format!(": CONTACT in {} periods", self.obstacle_contact_periods)
                } else {
                    String::new()
                }
            );
        }
        if let Some(f) = &self.filter_stats {
            let _ = writeln!(
                out,
                "  filter active in {} of {} periods (QP solved {}, almost {}), cost ∫|υ−υ_nom|dt = {:.3} m/s",
                f.active_periods,
                f.filter_periods,
                f.qp_status.solved,
                f.qp_status.almost_solved,
                f.correction_integral
            );
            let _ = writeln!(
                out,
                "  largest slack {:.3e} m/s² ({} periods with slack), filter time median {} µs, p99 {} µs",
                f.max_slack,
                f.slack_periods,
                f.filter_time_median
                    .map_or_else(|| "-".into(), |v| format!("{:.0}", v * 1e6)),
                f.filter_time_p99
                    .map_or_else(|| "-".into(), |v| format!("{:.0}", v * 1e6)),
            );
            for e in &f.slack_episodes {
                let _ = writeln!(
                    out,
                    "  SLACK {:.3e} m/s² from t = {:.2} to {:.2} s, robots {:?}{}",
                    e.max_slack,
                    e.start,
                    e.end,
                    e.robots,
                    e.obstacle
                        .map_or_else(String::new, |k| format!(", obstacle {k}"))
                );
            }
            for d in &f.deadlocks {
                let _ = writeln!(
                    out,
                    "  DEADLOCK from t = {:.2} s (detected {:.2} s), robots {:?}, formation error {:.3}",
                    d.start, d.detected, d.robots, d.formation_error
                );
            }
        }
        out
    }
}
