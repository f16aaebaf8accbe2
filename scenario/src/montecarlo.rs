//! `formation montecarlo`: N randomized copies of a scenario, run in parallel.
//!
//! Run `r` draws from its own generator seeded by `mix(seed, r)` (SplitMix64), so a run's
//! result depends only on `(seed, r)` and the table is identical, bit for bit, whatever
//! the number of threads. Each copy draws, uniformly and independently, within the
//! scenario's `montecarlo` ranges: initial x, y and heading offsets per robot, a relative
//! mismatch of each plant θ_k per robot, and a scale of the disturbance amplitudes; its
//! uncertainty seed (random slip/forces, noise) is the run's seed.
//!
//! Outputs: `DIR/runs.csv` (one row per run, in run order) and `DIR/summary.json`
//! ([`MonteCarloSummary`]); error statistics are over the runs that completed. Unless
//! plots are off, also `DIR/errors_histogram.svg/.png` and `DIR/paths.svg/.png`
//! (`formation_plot::montecarlo`); for the latter the first [`PATH_RUNS`] runs record a
//! decimated path of each robot's point h (at most [`PATH_POINTS`] points per robot),
//! into buffers allocated before the run starts.
//!
//! Streaming ([`stream_runs`]): runs are handed out in order to the worker threads, and
//! each row is written (to `runs.csv`'s temporary file) as soon as every run before it is
//! done; the workers never get more than twice the thread count ahead of the rows
//! written, so the reorder buffer is bounded by the threads, not by `--runs`. What still
//! grows with the runs is [`Tally`]: `2 + 2m` numbers per completed run (m formation
//! states), for the medians and the histograms, hence [`MAX_RUNS`]. On SIGINT/SIGTERM
//! ([`crate::interrupt`]) the runs in flight are dropped, the rows of the runs done so far
//! are kept, and the summary says `"interrupted": true`. `--threads` above
//! [`thread_limit`] is lowered to it (the results do not depend on the thread count).

use crate::analyze::analyze;
use crate::run::{Recorder, RunError, Summary};
use crate::scenario::{FilterSource, FormationSource, PlantSpec, RobotSource, Scenario};
use formation_core::io::AtomicFile;
use formation_core::uncertainty::mix64;
use formation_core::{FormationMap, Observer, ObserverError, Snapshot};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};
use thiserror::Error;

/// The most runs of one study (`--runs`): the statistics keep `2 + 2m` numbers per
/// completed run (80 MB for a million runs of a four-state formation).
pub const MAX_RUNS: usize = 1_000_000;
/// The most worker threads, whatever the machine ([`thread_limit`]).
pub const MAX_THREADS: usize = 256;

/// The number of cores this process may use (1 if unknown).
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// The most worker threads used: 4 × the available cores, at most [`MAX_THREADS`].
pub fn thread_limit() -> usize {
    (4 * available_cores()).min(MAX_THREADS)
}

/// The threads used for `--threads requested` (all cores when None or 0), and the notice
/// to print when the request was lowered to [`thread_limit`].
pub fn threads_for(requested: Option<usize>) -> (usize, Option<String>) {
    let limit = thread_limit();
    match requested {
        None | Some(0) => (available_cores().min(limit), None),
        Some(k) if k > limit => (
            limit,
            Some(format!(
                "--threads {k} is more than {limit} (4 × the {} available cores, at most {MAX_THREADS}); using {limit} (the results do not depend on it)",
                available_cores()
            )),
        ),
        Some(k) => (k, None),
    }
}

/// Why a Monte Carlo study failed (a single run leaving the domain is a result, not this).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MonteCarloError {
    /// Bad options or scenario values.
    #[error("{0}")]
    Parameter(#[from] formation_core::ParameterError),
    /// Writing the outputs failed.
    #[error("cannot write {path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The thread pool could not be built.
    #[error("cannot start {threads} threads: {message}")]
    Threads {
        /// Requested threads.
        threads: usize,
        /// Why.
        message: String,
    },
}

/// One run's result (one row of `runs.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Run index (0-based; within its grid point for a sweep).
    pub run: usize,
    /// The grid point of a sweep (None for a study without `sweep`).
    pub point: Option<usize>,
    /// The run's seed `mix(seed, run)`.
    pub seed: u64,
    /// The summary (errors, indices, saturation).
    pub summary: Summary,
    /// The run left the formation map's domain.
    pub left_domain: bool,
    /// Whether `max‖z̃‖` after the settle time is within the ultimate bound (37).
    pub inside_bound: Option<bool>,
    /// The decimated path (only for the first [`PATH_RUNS`] runs, when recorded).
    pub path: Option<RunPath>,
}

/// How many runs (the first ones, in run order) record their path for `paths.svg`.
pub const PATH_RUNS: usize = 200;
/// The most points recorded per robot per run.
pub const PATH_POINTS: usize = 500;

/// One run's decimated path: every `stride`-th control period, plus the last one.
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct RunPath {
    /// Times \[s\].
    pub t: Vec<f64>,
    /// Per robot, the point h `(x, y)` \[m\] at those times.
    pub h: Vec<Vec<(f64, f64)>>,
    /// The desired formation state z¹_d at those times (units of each component).
    pub z1_desired: Vec<Vec<f64>>,
}

/// An [`Observer`] filling a [`RunPath`] whose buffers are allocated up front: it never
/// allocates while the run goes on.
#[derive(Debug)]
pub struct PathRecorder {
    path: RunPath,
    stride: usize,
    capacity: usize,
    seen: usize,
    /// Whether the last sample seen was stored.
    last_stored: bool,
    last_t: f64,
    last_h: Vec<(f64, f64)>,
    last_z: Vec<f64>,
}

impl PathRecorder {
    /// Room for a run of `periods` control periods of `robots` robots and `states`
    /// formation states, keeping at most `max_points` (≥ 2) samples.
    pub fn new(periods: usize, robots: usize, states: usize, max_points: usize) -> Self {
        let max_points = max_points.max(2);
        // Every stride-th sample plus the last: ⌈periods / stride⌉ + 1 ≤ max_points (one
        // slot more in case the run takes a period more than estimated).
        let stride = periods.div_ceil(max_points - 1).max(1);
        let capacity = periods.div_ceil(stride) + 2;
        Self {
            path: RunPath {
                t: Vec::with_capacity(capacity),
                h: vec![Vec::with_capacity(capacity); robots],
                z1_desired: (0..capacity).map(|_| vec![0.0; states]).collect(),
            },
            stride,
            capacity,
            seen: 0,
            last_stored: false,
            last_t: f64::NAN,
            last_h: vec![(f64::NAN, f64::NAN); robots],
            last_z: vec![f64::NAN; states],
        }
    }

    fn store(&mut self, t: f64) {
        let k = self.path.t.len();
        if k >= self.capacity {
            return;
        }
        self.path.t.push(t);
        for (p, &h) in self.path.h.iter_mut().zip(&self.last_h) {
            p.push(h);
        }
        self.path.z1_desired[k].copy_from_slice(&self.last_z);
    }

    /// The recorded path (with the last sample seen).
    pub fn finish(mut self) -> RunPath {
        if !self.last_stored && self.seen > 0 {
            self.store(self.last_t);
        }
        let n = self.path.t.len();
        self.path.z1_desired.truncate(n);
        self.path
    }
}

impl Observer for PathRecorder {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        self.last_t = s.t;
        for (h, tel) in self.last_h.iter_mut().zip(s.telemetry) {
            *h = (tel.x, tel.y);
        }
        self.last_z.copy_from_slice(s.z1_desired);
        self.last_stored = self.seen.is_multiple_of(self.stride);
        if self.last_stored {
            self.store(s.t);
        }
        self.seen += 1;
        Ok(())
    }
}

/// Feeds every snapshot to the statistics recorder, then to the path recorder; stops the
/// run when `stop` says so (the recorder also stops it on an interrupt).
struct Both<'a> {
    rec: &'a mut Recorder,
    path: Option<&'a mut PathRecorder>,
    stop: &'a dyn Fn() -> bool,
}

impl Observer for Both<'_> {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        if (self.stop)() {
            return Err(ObserverError::Interrupted);
        }
        self.rec.observe(s)?;
        match self.path.as_deref_mut() {
            Some(p) => p.observe(s),
            None => Ok(()),
        }
    }
}

/// What [`run_one`] returns: the summary, whether the run left the formation's domain,
/// and the path; None when the run was stopped (by `stop` or an interrupt).
type OneRun = Option<(Summary, bool, Option<RunPath>)>;

/// Runs one scenario without files (as [`crate::run::run_scenario`] with no output
/// directory), recording its path when `record` is set.
fn run_one<F: FormationSource, R: RobotSource, S: FilterSource>(
    sc: &Scenario<F, R, S>,
    record: bool,
    stop: &dyn Fn() -> bool,
) -> Result<OneRun, formation_core::ParameterError> {
    let (mut sim, x0) = sc.build()?;
    let components = sim.controller().formation().map().components();
    let (n, m) = (sim.controller().fleet().len(), components.len());
    let io = |e: RunError| formation_core::ParameterError::new("run", &sc.name, e.to_string());
    let mut rec = Recorder::new(None, n, components, sc.settle_time).map_err(io)?;
    if let Some(meter) = crate::run::geometry_meter(sc, &sim)? {
        rec = rec.with_geometry(meter);
    }
    let mut path = record.then(|| {
        let periods = (sc.duration / sc.control_period).ceil().max(0.0) as usize + 1;
        PathRecorder::new(periods, n, m, PATH_POINTS)
    });
    let result = sim.run(
        &x0,
        &mut Both {
            rec: &mut rec,
            path: path.as_mut(),
            stop,
        },
    );
    if stop() || crate::interrupt::requested() {
        return Ok(None);
    }
    let err = result.as_ref().err();
    let mut summary = rec.finish(&sc.name, sc.bounds, err).map_err(io)?;
    summary.setup = crate::setup::RunSetup::from_scenario(sc).ok();
    crate::run::add_filter_stats(&mut summary, &sim);
    let left = matches!(err, Some(formation_core::SimError::LeftDomain { .. }));
    Ok(Some((summary, left, path.map(PathRecorder::finish))))
}

/// Median, 95th percentile (nearest rank) and maximum of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// 95th percentile, nearest-rank: the `⌈0.95 n⌉`-th smallest value.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

impl Stats {
    /// Statistics of `v` (None when empty).
    pub fn of(v: &[f64]) -> Option<Stats> {
        if v.is_empty() {
            return None;
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n);
        Some(Stats {
            median,
            p95: s[rank - 1],
            max: s[n - 1],
        })
    }
}

/// The spread of a per-run smallest distance over the runs: the smallest, the 5th
/// percentile, the median, the 95th percentile and the largest value \[m\] (percentiles
/// nearest-rank, as [`Stats`]: the `⌈0.05 n⌉`-th and `⌈0.95 n⌉`-th smallest).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DistanceStats {
    /// Smallest value \[m\].
    pub min: f64,
    /// 5th percentile \[m\].
    pub p5: f64,
    /// Median \[m\] (mean of the two middle values for an even count).
    pub median: f64,
    /// 95th percentile \[m\].
    pub p95: f64,
    /// Largest value \[m\].
    pub max: f64,
}

impl DistanceStats {
    /// Statistics of `v` (None when empty).
    pub fn of(v: &[f64]) -> Option<Self> {
        let st = Stats::of(v)?;
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let rank = ((0.05 * s.len() as f64).ceil() as usize).clamp(1, s.len());
        Some(Self {
            min: s[0],
            p5: s[rank - 1],
            median: st.median,
            p95: st.p95,
            max: st.max,
        })
    }
}

/// The `safety` part of a study's `summary.json` (a scenario with a `safety` field):
/// how many runs came to harm, over every run that started (completed or not), from the
/// same per-run measures as `runs.csv`'s [`SAFETY_COLUMNS`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StudySafety {
    /// Runs whose safety was measured (every run that started).
    pub runs_measured: usize,
    /// Runs in which two bodies touched: `min_body_distance < 0`.
    pub runs_with_contact: usize,
    /// Runs in which a body touched an obstacle: `min_obstacle_clearance < 0`.
    pub runs_with_obstacle_contact: usize,
    /// Runs in which the filter reported a deadlock (`deadlocks > 0`; none with
    /// `filter: Off`).
    pub runs_with_deadlock: usize,
    /// Runs in which the filter needed slack (`max_slack > 0`).
    pub runs_with_slack: usize,
    /// Runs that did not reach the duration (`completed` false), of all the study's runs.
    pub runs_not_completed: usize,
    /// Each run's smallest body-to-body clearance \[m\] (None for one robot).
    pub min_body_distance: Option<DistanceStats>,
    /// Each run's smallest body-to-obstacle clearance \[m\] (None without obstacles).
    pub min_obstacle_clearance: Option<DistanceStats>,
}

/// Error statistics of one formation-state component over the completed runs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ComponentStats {
    /// Component name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// |final error|.
    pub final_abs_error: Option<Stats>,
    /// Largest |error| after the settle time.
    pub max_abs_error_after_settle: Option<Stats>,
}

/// `DIR/summary.json` of a Monte Carlo study.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MonteCarloSummary {
    /// Scenario name.
    pub scenario: String,
    /// Number of runs.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Runs that reached the duration.
    pub completed: usize,
    /// Runs that left the formation's domain.
    pub left_domain: usize,
    /// Runs that stopped for another reason (divergence).
    pub failed_other: usize,
    /// Runs in which some command was clipped by a limit.
    pub saturated_runs: usize,
    /// The ultimate bound (37) on ‖z̃‖ for the largest disturbance drawn (None if unknown).
    pub ultimate_bound: Option<f64>,
    /// Fraction of the runs whose `max‖z̃‖` after settle lies within the ultimate bound
    /// (failed runs count as outside).
    pub fraction_inside_bound: Option<f64>,
    /// `‖z̃‖` at the final time.
    pub final_error_norm: Option<Stats>,
    /// Largest `‖z̃‖` after the settle time.
    pub max_error_norm_after_settle: Option<Stats>,
    /// Per component.
    pub states: Vec<ComponentStats>,
    /// Runs asked for (`--runs`); `runs` is fewer when the study was interrupted.
    pub runs_requested: usize,
    /// Whether SIGINT/SIGTERM stopped the study: `runs.csv` then holds the first `runs`
    /// runs, and the statistics are over them.
    pub interrupted: bool,
    /// For a sweep, one entry per grid point (absent for a study without `sweep`); `runs`
    /// above then counts the runs of every grid point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSummary>,
    /// For a scenario with a `safety` field, the study's safety counts (absent otherwise,
    /// so a study without `safety` writes the summary it always did).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<StudySafety>,
}

/// The `sweep` part of a sweep's `summary.json` (also written as `sweep.csv`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SweepSummary {
    /// The swept fields, in grid order (the last varies fastest).
    pub parameters: Vec<String>,
    /// Runs per grid point (`--runs`).
    pub runs_per_point: usize,
    /// One entry per grid point, in grid order.
    pub points: Vec<SweepPoint>,
}

/// One grid point's results (one row of `sweep.csv`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SweepPoint {
    /// Grid point index g.
    pub point: usize,
    /// The swept parameters' values (gains as `{"Diagonal": [..]}`).
    pub values: serde_json::Map<String, serde_json::Value>,
    /// The values as written in `sweep.csv`, in the order of [`SweepSummary::parameters`].
    #[serde(skip)]
    pub texts: Vec<String>,
    /// The values as drawn on a picture's axes (a gain's index in its list).
    #[serde(skip)]
    pub coordinates: Vec<f64>,
    /// Runs done at this point.
    pub runs: usize,
    /// Runs that reached the duration.
    pub completed: usize,
    /// The ultimate bound (37) of this point's scenario (None if unknown).
    pub ultimate_bound: Option<f64>,
    /// Largest `‖z̃‖` after the settle time, over the completed runs.
    pub max_error_norm_after_settle: Option<Stats>,
    /// Fraction of the runs inside the bound (37) after settle (failed runs count as
    /// outside; None when the bound is unknown).
    pub fraction_inside_bound: Option<f64>,
    /// Fraction of the runs that left the formation's domain.
    pub fraction_left_domain: f64,
    /// Fraction of the runs in which some command was clipped.
    pub fraction_saturated: f64,
}

/// The seed of run `run`: `mix64(seed ^ mix64(run))`.
pub fn run_seed(seed: u64, run: usize) -> u64 {
    mix64(seed ^ mix64(run as u64))
}

/// The randomized copy of `base` for run `run` (see the module docs).
///
/// # Errors
/// The base's plant cannot be built.
pub fn randomized<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    seed: u64,
    run: usize,
) -> Result<Scenario<F, R, S>, formation_core::ParameterError> {
    let s = run_seed(seed, run);
    let mut rng = StdRng::seed_from_u64(s);
    let mut sc = base.clone();
    let mc = base.montecarlo.unwrap_or_default();
    let pm = |r: f64, rng: &mut StdRng| {
        if r > 0.0 {
            rng.random_range(-r..=r)
        } else {
            0.0
        }
    };
    for e in &mut sc.robots {
        e.initial.x += pm(mc.initial_position, &mut rng);
        e.initial.y += pm(mc.initial_position, &mut rng);
        e.initial.psi += pm(mc.initial_heading, &mut rng);
    }
    let mut u = sc.uncertainty.take().unwrap_or_default();
    u.seed = s;
    if mc.theta_relative > 0.0 {
        let plant = base.plant_robots()?;
        let mut thetas = Vec::with_capacity(base.robots.len());
        for i in 0..base.robots.len() {
            let th = match &plant {
                Some(p) => p[i].theta().0,
                None => base.unicycle(i)?.theta().0,
            };
            thetas.push(
                th.iter()
                    .map(|&t| t * (1.0 + pm(mc.theta_relative, &mut rng)))
                    .collect(),
            );
        }
        u.plant = Some(PlantSpec::ThetaPerRobot(thetas));
    }
    if mc.disturbance_scale > 0.0 {
        let k = 1.0 + pm(mc.disturbance_scale, &mut rng);
        u.disturbance = u.disturbance.scaled(k);
    }
    sc.uncertainty = Some(u);
    Ok(sc)
}

/// What a study runs: its grid points (one, `base` itself, for a scenario without
/// `sweep`), each with the ultimate bound (37) its runs are judged against, and `runs`
/// seeded runs per point. The global index of run `r` of point `g` is `g · runs + r`.
#[derive(Debug, Clone)]
pub struct Plan<F: FormationSource, R: RobotSource, S: FilterSource> {
    /// The scenario of each grid point.
    pub points: Vec<Scenario<F, R, S>>,
    /// The ultimate bound (37) of each grid point.
    pub bounds: Vec<Option<f64>>,
    /// The sweep (None for a plain study).
    pub sweep: Option<crate::sweep::Sweep>,
    /// Runs per grid point.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
}

impl<F: FormationSource, R: RobotSource, S: FilterSource> Plan<F, R, S> {
    /// The plan of `runs` runs per grid point of `base` (its `sweep`, if any), every grid
    /// point's scenario built and validated.
    ///
    /// # Errors
    /// A bad sweep or grid point (named), or `runs ×` grid points above [`MAX_RUNS`].
    pub fn new(base: &Scenario<F, R, S>, runs: usize, seed: u64) -> Result<Self, MonteCarloError> {
        let (points, sweep) = match &base.sweep {
            None => (vec![base.clone()], None),
            Some(spec) => {
                let grid = spec.grid()?;
                let points = (0..grid.len())
                    .map(|g| grid.apply(base, g))
                    .collect::<Result<Vec<_>, _>>()?;
                (points, Some(grid))
            }
        };
        if sweep.is_some() && points.len().saturating_mul(runs) > MAX_RUNS {
            return Err(formation_core::ParameterError::new(
                "--runs",
                runs,
                format!(
                    "{runs} runs × {} grid points must be at most {MAX_RUNS} (MAX_RUNS)",
                    points.len()
                ),
            )
            .into());
        }
        let bounds = points.iter().map(ultimate_bound).collect();
        Ok(Self {
            points,
            bounds,
            sweep,
            runs,
            seed,
        })
    }

    /// Runs of the whole study (grid points × runs).
    pub fn total(&self) -> usize {
        self.points.len() * self.runs
    }

    /// The scenario whose name, map and desired paths the study reports: grid point 0.
    pub fn first(&self) -> &Scenario<F, R, S> {
        &self.points[0]
    }

    /// The overall bound: the largest of the grid points' (None if any is unknown).
    pub fn bound(&self) -> Option<f64> {
        self.bounds
            .iter()
            .try_fold(f64::NEG_INFINITY, |m, b| b.map(|b| m.max(b)))
    }
}

/// Runs `runs` randomized copies of `base` on `threads` threads (all cores if None),
/// returning the results in run order and the ultimate bound used to judge them.
/// No paths are recorded (see [`run_all_paths`]).
///
/// # Errors
/// Invalid draws, or the threads failing to start.
pub fn run_all<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    progress: &dyn Progress,
) -> Result<(Vec<RunResult>, Option<f64>), MonteCarloError> {
    run_all_paths(base, runs, threads, seed, progress, false)
}

/// As [`run_all`]; when `paths` is set, the first [`PATH_RUNS`] runs also record their
/// decimated path ([`RunResult::path`]). Recording does not change any result. Holds
/// every result in memory: the command streams instead ([`stream_runs`]). After an
/// interrupt, returns the runs done until then.
///
/// # Errors
/// Invalid draws, or the threads failing to start.
pub fn run_all_paths<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    progress: &dyn Progress,
    paths: bool,
) -> Result<(Vec<RunResult>, Option<f64>), MonteCarloError> {
    let mut results = Vec::with_capacity(runs.min(MAX_RUNS));
    let (k, _) = threads_for(threads);
    let done = stream_runs(base, runs, k, seed, progress, paths, &mut |r| {
        results.push(r);
        Ok(())
    })?;
    Ok((results, done.bound))
}

/// How a [`stream_runs`] ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Streamed {
    /// Runs handed to the sink (the first `done` of the range asked for).
    pub done: usize,
    /// The ultimate bound (37) the runs were judged against (the largest over the grid
    /// points of a sweep).
    pub bound: Option<f64>,
    /// Whether an interrupt stopped the study before every run was done.
    pub interrupted: bool,
}

/// Runs `runs` randomized copies of `base` (per grid point, for a scenario with `sweep`)
/// on `threads` threads and hands each result to `sink` in run order
/// ([`stream_plan`] over the whole plan).
///
/// # Errors
/// A bad sweep, invalid draws, a thread failing to start, or the sink's error.
pub fn stream_runs<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    runs: usize,
    threads: usize,
    seed: u64,
    progress: &dyn Progress,
    paths: bool,
    sink: &mut dyn FnMut(RunResult) -> Result<(), MonteCarloError>,
) -> Result<Streamed, MonteCarloError> {
    let plan = Plan::new(base, runs, seed)?;
    stream_plan(&plan, 0..plan.total(), threads, progress, paths, sink)
}

/// Runs the plan's runs whose global index lies in `range` on `threads` threads (at
/// least 1, at most the runs) and hands each result to `sink` in index order, as soon as
/// the runs before it are done. At most `2 × threads` results wait for an earlier run,
/// so the memory does not grow with the runs. Runs of global index below [`PATH_RUNS`]
/// record their path when `paths` is set. On an interrupt ([`crate::interrupt`]) the
/// runs in flight are dropped and the stream ends after the last run whose predecessors
/// are all done.
///
/// # Errors
/// Invalid draws, a thread failing to start, or the sink's error (the runs then stop).
pub fn stream_plan<F: FormationSource, R: RobotSource, S: FilterSource>(
    plan: &Plan<F, R, S>,
    range: std::ops::Range<usize>,
    threads: usize,
    progress: &dyn Progress,
    paths: bool,
    sink: &mut dyn FnMut(RunResult) -> Result<(), MonteCarloError>,
) -> Result<Streamed, MonteCarloError> {
    let (first, end) = (range.start, range.end.max(range.start));
    let runs = end - first;
    let per = plan.runs.max(1);
    let swept = plan.sweep.is_some();
    let seed = plan.seed;
    let threads = threads.clamp(1, runs.max(1));
    let window = 2 * threads;
    progress.start(runs);
    let abort = AtomicBool::new(false);
    let stop = || abort.load(Ordering::SeqCst) || crate::interrupt::requested();
    // (next global index to hand out, global index of the next row to write)
    let window_state = Mutex::new((first, first));
    let moved = Condvar::new();
    type Msg = (usize, Result<RunResult, formation_core::ParameterError>);
    let mut failure: Option<MonteCarloError> = None;
    let mut written = first;
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel::<Msg>();
        for w in 0..threads {
            let tx = tx.clone();
            let (stop, window_state, moved) = (&stop, &window_state, &moved);
            let worker = move || {
                loop {
                    let i = {
                        let mut g = window_state.lock().unwrap_or_else(PoisonError::into_inner);
                        loop {
                            if stop() || g.0 >= end {
                                break None;
                            }
                            if g.0 < g.1 + window {
                                g.0 += 1;
                                break Some(g.0 - 1);
                            }
                            g = moved
                                .wait_timeout(g, std::time::Duration::from_millis(50))
                                .unwrap_or_else(PoisonError::into_inner)
                                .0;
                        }
                    };
                    let Some(i) = i else { break };
                    let (g, r) = (i / per, i % per);
                    let bound = plan.bounds[g];
                    let out = randomized(&plan.points[g], seed, r)
                        .and_then(|sc| run_one(&sc, paths && i < PATH_RUNS, stop));
                    let msg = match out {
                        Ok(None) => break,
                        Ok(Some((summary, left_domain, path))) => {
                            let inside_bound = bound.map(|b| {
                                summary.completed && summary.max_error_norm_after_settle <= b
                            });
                            Ok(RunResult {
                                run: r,
                                point: swept.then_some(g),
                                seed: run_seed(seed, r),
                                summary,
                                left_domain,
                                inside_bound,
                                path,
                            })
                        }
                        Err(e) => Err(e),
                    };
                    if tx.send((i, msg)).is_err() {
                        break;
                    }
                }
            };
            let spawned = std::thread::Builder::new()
                .name(format!("montecarlo-{w}"))
                .spawn_scoped(scope, worker);
            if let Err(e) = spawned {
                abort.store(true, Ordering::SeqCst);
                failure = Some(MonteCarloError::Threads {
                    threads,
                    message: e.to_string(),
                });
                break;
            }
        }
        drop(tx);
        let mut pending: BTreeMap<usize, RunResult> = BTreeMap::new();
        for (i, msg) in rx {
            match msg {
                Ok(res) if failure.is_none() => {
                    pending.insert(i, res);
                }
                Ok(_) => {}
                Err(e) => {
                    failure.get_or_insert(e.into());
                    abort.store(true, Ordering::SeqCst);
                }
            }
            while failure.is_none()
                && let Some(res) = pending.remove(&written)
            {
                match sink(res) {
                    Ok(()) => {
                        written += 1;
                        progress.advance(written - first);
                    }
                    Err(e) => {
                        failure = Some(e);
                        abort.store(true, Ordering::SeqCst);
                    }
                }
            }
            window_state
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .1 = written;
            moved.notify_all();
        }
    });
    progress.finish();
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(Streamed {
        done: written - first,
        bound: plan.bound(),
        interrupted: written < end,
    })
}

/// The ultimate bound (37) for the largest disturbance the draws allow.
fn ultimate_bound<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
) -> Option<f64> {
    let mut sc = base.clone();
    let s = base.montecarlo.map(|m| m.disturbance_scale).unwrap_or(0.0);
    if let Some(u) = sc.uncertainty.as_mut() {
        u.disturbance = u.disturbance.scaled(1.0 + s);
    }
    analyze(&sc, None, None).ok()?.ultimate_bound
}

/// What the summary and the histograms need of the runs, kept as they stream by: counts,
/// and `2 + 2m` numbers per completed run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    components: Vec<(String, String)>,
    runs: usize,
    completed: usize,
    left_domain: usize,
    saturated: usize,
    inside: usize,
    norm_final: Vec<f64>,
    norm_after: Vec<f64>,
    state_final: Vec<Vec<f64>>,
    state_after: Vec<Vec<f64>>,
    safety: SafetyTally,
}

/// The safety measures of the runs, kept as they stream by.
#[derive(Debug, Clone, Default, PartialEq)]
struct SafetyTally {
    measured: usize,
    contact: usize,
    obstacle_contact: usize,
    deadlock: usize,
    slack: usize,
    body: Vec<f64>,
    obstacle: Vec<f64>,
}

impl SafetyTally {
    fn add(&mut self, c: &SafetyCells) {
        self.measured += 1;
        if let Some(d) = c.min_body_distance {
            self.contact += usize::from(d < 0.0);
            self.body.push(d);
        }
        if let Some(d) = c.min_obstacle_clearance {
            self.obstacle_contact += usize::from(d < 0.0);
            self.obstacle.push(d);
        }
        self.deadlock += usize::from(c.deadlocks.is_some_and(|d| d > 0));
        self.slack += usize::from(c.max_slack.is_some_and(|s| s > 0.0));
    }
}

impl Tally {
    /// The tally of `results`.
    pub fn of(results: &[RunResult]) -> Self {
        let mut t = Self::default();
        for r in results {
            t.add(r);
        }
        t
    }

    /// Counts one run (the components are named after the first run's states, unless
    /// given by [`Tally::with_components`]).
    pub fn add(&mut self, r: &RunResult) {
        let s = &r.summary;
        if self.runs == 0 && self.components.is_empty() {
            self.components = s
                .states
                .iter()
                .map(|st| (st.name.clone(), st.unit.clone()))
                .collect();
        }
        self.add_row(&RowStats::of(r));
    }

    /// An empty tally whose components are `components` (`(name, unit)`).
    pub fn with_components(components: Vec<(String, String)>) -> Self {
        Self {
            components,
            ..Self::default()
        }
    }

    /// Counts one run given by what the statistics use of it (a row of `runs.csv` read
    /// back, [`RowStats::parse`]).
    pub fn add_row(&mut self, r: &RowStats) {
        let m = self.components.len();
        if self.state_final.len() != m {
            self.state_final = vec![Vec::new(); m];
            self.state_after = vec![Vec::new(); m];
        }
        self.runs += 1;
        if let Some(c) = &r.safety {
            self.safety.add(c);
        }
        self.left_domain += usize::from(r.left_domain);
        self.saturated += usize::from(r.saturated);
        self.inside += usize::from(r.inside_bound == Some(true));
        if r.completed {
            self.completed += 1;
            self.norm_final.push(r.final_error_norm);
            self.norm_after.push(r.max_error_norm_after_settle);
            for (k, &(f, a)) in r.states.iter().enumerate().take(m) {
                self.state_final[k].push(f);
                self.state_after[k].push(a);
            }
        }
    }

    /// Runs counted.
    pub fn runs(&self) -> usize {
        self.runs
    }

    /// `(name, unit)` of each formation-state component.
    pub fn components(&self) -> &[(String, String)] {
        &self.components
    }

    /// `max‖z̃‖` after the settle time of each completed run, in run order.
    pub fn norm_after(&self) -> &[f64] {
        &self.norm_after
    }

    /// Largest `|z̃_k|` after the settle time of each completed run (`k` 0-based).
    pub fn state_after(&self, k: usize) -> &[f64] {
        self.state_after.get(k).map_or(&[], Vec::as_slice)
    }

    /// The summary of the runs counted, `requested` having been asked for.
    pub fn summary<F: FormationSource, R: RobotSource, S: FilterSource>(
        &self,
        base: &Scenario<F, R, S>,
        seed: u64,
        bound: Option<f64>,
        requested: usize,
        interrupted: bool,
    ) -> MonteCarloSummary {
        let states = self
            .components
            .iter()
            .enumerate()
            .map(|(k, (name, unit))| ComponentStats {
                name: name.clone(),
                unit: unit.clone(),
                final_abs_error: Stats::of(&self.state_final[k]),
                max_abs_error_after_settle: Stats::of(&self.state_after[k]),
            })
            .collect();
        MonteCarloSummary {
            scenario: base.name.clone(),
            runs: self.runs,
            seed,
            completed: self.completed,
            left_domain: self.left_domain,
            failed_other: self.runs - self.completed - self.left_domain,
            saturated_runs: self.saturated,
            ultimate_bound: bound,
            fraction_inside_bound: bound.map(|_| self.inside as f64 / self.runs.max(1) as f64),
            final_error_norm: Stats::of(&self.norm_final),
            max_error_norm_after_settle: Stats::of(&self.norm_after),
            states,
            runs_requested: requested,
            interrupted,
            sweep: None,
            safety: base.safety.as_ref().map(|_| {
                let t = &self.safety;
                StudySafety {
                    runs_measured: t.measured,
                    runs_with_contact: t.contact,
                    runs_with_obstacle_contact: t.obstacle_contact,
                    runs_with_deadlock: t.deadlock,
                    runs_with_slack: t.slack,
                    runs_not_completed: self.runs - self.completed,
                    min_body_distance: DistanceStats::of(&t.body),
                    min_obstacle_clearance: DistanceStats::of(&t.obstacle),
                }
            }),
        }
    }
}

/// What the statistics use of one run: the fixed-size part of its `runs.csv` row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowStats {
    /// The run reached the duration.
    pub completed: bool,
    /// The run left the formation's domain.
    pub left_domain: bool,
    /// Some command was clipped.
    pub saturated: bool,
    /// Inside the bound (37) after settle (None when the bound is unknown).
    pub inside_bound: Option<bool>,
    /// `‖z̃‖` at the final time.
    pub final_error_norm: f64,
    /// Largest `‖z̃‖` after the settle time.
    pub max_error_norm_after_settle: f64,
    /// Per component: `|final error|` and the largest `|error|` after settle.
    pub states: Vec<(f64, f64)>,
    /// The run's safety measures ([`SAFETY_COLUMNS`]; None without them).
    pub safety: Option<SafetyCells>,
}

impl RowStats {
    /// What the statistics use of `r`.
    pub fn of(r: &RunResult) -> Self {
        let s = &r.summary;
        Self {
            completed: s.completed,
            left_domain: r.left_domain,
            saturated: s.saturated_commands > 0,
            inside_bound: r.inside_bound,
            final_error_norm: s.final_error_norm,
            max_error_norm_after_settle: s.max_error_norm_after_settle,
            states: s
                .states
                .iter()
                .map(|st| (st.final_error.abs(), st.max_abs_error_after_settle))
                .collect(),
            safety: SafetyCells::of(r),
        }
    }

    /// Reads the statistics of a `runs.csv` row back (`header` its file's header; the
    /// numbers are written as Rust prints them, so they read back exactly). Columns
    /// other than those used are ignored.
    ///
    /// # Errors
    /// A missing column or a value that does not parse, named.
    pub fn parse(header: &csv::StringRecord, row: &csv::StringRecord) -> Result<Self, String> {
        let col = |name: &str| -> Result<&str, String> {
            let k = header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| format!("no column {name:?}"))?;
            row.get(k)
                .ok_or_else(|| format!("column {name:?} is missing from the row"))
        };
        let flag = |name: &str| -> Result<bool, String> {
            col(name)?.parse().map_err(|_| {
                format!(
                    "{name} = {:?} is not true or false",
                    col(name).unwrap_or("")
                )
            })
        };
        let num = |name: &str| -> Result<f64, String> {
            let t = col(name)?;
            t.parse()
                .map_err(|_| format!("{name} = {t:?} is not a number"))
        };
        let saturated: u64 = col("saturated_commands")?
            .parse()
            .map_err(|_| "saturated_commands is not a whole number".to_string())?;
        let inside = col("inside_bound")?;
        let inside_bound = match inside {
            "" => None,
            _ => Some(flag("inside_bound")?),
        };
        let mut states = Vec::new();
        for k in 1.. {
            let f = format!("z{k}_final_error");
            if !header.iter().any(|h| h == f) {
                break;
            }
            states.push((
                num(&f)?.abs(),
                num(&format!("z{k}_max_abs_error_after_settle"))?,
            ));
        }
        // the safety cells, when the file has them and the run measured them (a run that
        // could not start leaves them all empty)
        let has = |name: &str| header.iter().any(|h| h == name);
        let safety = if SAFETY_COLUMNS.iter().all(|c| has(c)) && !col("collision")?.is_empty() {
            let opt = |name: &str| -> Result<Option<f64>, String> {
                match col(name)? {
                    "" => Ok(None),
                    _ => num(name).map(Some),
                }
            };
            let deadlocks = match col("deadlocks")? {
                "" => None,
                t => Some(
                    t.parse()
                        .map_err(|_| format!("deadlocks = {t:?} is not a whole number"))?,
                ),
            };
            Some(SafetyCells {
                min_body_distance: opt("min_body_distance")?,
                collision: flag("collision")?,
                min_obstacle_clearance: opt("min_obstacle_clearance")?,
                deadlocks,
                max_slack: opt("max_slack")?,
            })
        } else {
            None
        };
        Ok(Self {
            completed: flag("completed")?,
            left_domain: flag("left_domain")?,
            saturated: saturated > 0,
            inside_bound,
            final_error_norm: num("final_error_norm")?,
            max_error_norm_after_settle: num("max_error_norm_after_settle")?,
            states,
            safety,
        })
    }
}

/// The per-grid-point counts of a sweep, kept as the runs stream by.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SweepTally {
    points: Vec<PointTally>,
}

#[derive(Debug, Clone, Default, PartialEq)]
struct PointTally {
    runs: usize,
    completed: usize,
    left_domain: usize,
    saturated: usize,
    inside: usize,
    after: Vec<f64>,
}

impl SweepTally {
    /// Room for `points` grid points.
    pub fn new(points: usize) -> Self {
        Self {
            points: vec![PointTally::default(); points],
        }
    }

    /// Counts one run of grid point `g` (ignored when `g` is out of range).
    pub fn add(&mut self, g: usize, r: &RowStats) {
        let Some(p) = self.points.get_mut(g) else {
            return;
        };
        p.runs += 1;
        p.left_domain += usize::from(r.left_domain);
        p.saturated += usize::from(r.saturated);
        p.inside += usize::from(r.inside_bound == Some(true));
        if r.completed {
            p.completed += 1;
            p.after.push(r.max_error_norm_after_settle);
        }
    }

    /// The sweep's summary: `sweep`'s grid, the bound of each point, `runs` per point.
    pub fn summary(
        &self,
        sweep: &crate::sweep::Sweep,
        bounds: &[Option<f64>],
        runs: usize,
    ) -> SweepSummary {
        let points = self
            .points
            .iter()
            .enumerate()
            .map(|(g, p)| {
                let vals = sweep.point(g);
                let bound = bounds.get(g).copied().flatten();
                let frac = |k: usize| k as f64 / p.runs.max(1) as f64;
                SweepPoint {
                    point: g,
                    values: sweep
                        .axes
                        .iter()
                        .zip(&vals)
                        .map(|(a, v)| (a.name.to_string(), v.json()))
                        .collect(),
                    texts: vals.iter().map(|v| v.text()).collect(),
                    coordinates: vals.iter().map(|v| v.coordinate()).collect(),
                    runs: p.runs,
                    completed: p.completed,
                    ultimate_bound: bound,
                    max_error_norm_after_settle: Stats::of(&p.after),
                    fraction_inside_bound: bound.map(|_| frac(p.inside)),
                    fraction_left_domain: frac(p.left_domain),
                    fraction_saturated: frac(p.saturated),
                }
            })
            .collect();
        SweepSummary {
            parameters: sweep.axes.iter().map(|a| a.name.to_string()).collect(),
            runs_per_point: runs,
            points,
        }
    }
}

/// The header of `sweep.csv`: `point`, the swept fields, then the statistics.
pub fn sweep_header(s: &SweepSummary) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    h.extend(s.parameters.iter().cloned());
    h.extend(
        [
            "runs",
            "completed",
            "ultimate_bound",
            "median_max_error_norm_after_settle",
            "p95_max_error_norm_after_settle",
            "max_max_error_norm_after_settle",
            "fraction_inside_bound",
            "fraction_left_domain",
            "fraction_saturated",
        ]
        .map(String::from),
    );
    h
}

/// The rows of `sweep.csv` ([`sweep_header`]); an unknown value is an empty field.
pub fn sweep_records(s: &SweepSummary) -> Vec<Vec<String>> {
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    s.points
        .iter()
        .map(|p| {
            let st = p.max_error_norm_after_settle;
            let mut r = vec![p.point.to_string()];
            r.extend(p.texts.iter().cloned());
            r.extend([
                p.runs.to_string(),
                p.completed.to_string(),
                opt(p.ultimate_bound),
                opt(st.map(|s| s.median)),
                opt(st.map(|s| s.p95)),
                opt(st.map(|s| s.max)),
                opt(p.fraction_inside_bound),
                p.fraction_left_domain.to_string(),
                p.fraction_saturated.to_string(),
            ]);
            r
        })
        .collect()
}

/// Writes `dir/sweep.csv` (renamed into place when complete).
///
/// # Errors
/// The file cannot be written.
pub fn write_sweep_csv(dir: &Path, s: &SweepSummary) -> Result<(), MonteCarloError> {
    let path = dir.join("sweep.csv");
    let file = AtomicFile::create(&path).map_err(|e| io_error(&path, &e))?;
    let mut w = csv::Writer::from_writer(file);
    w.write_record(sweep_header(s))
        .map_err(|e| io_error(&path, &e))?;
    for r in sweep_records(s) {
        w.write_record(r).map_err(|e| io_error(&path, &e))?;
    }
    let file = w.into_inner().map_err(|e| io_error(&path, e.error()))?;
    file.commit().map_err(|e| io_error(&path, &e))
}

/// Statistics of the runs (all of those asked for: not interrupted).
pub fn summarize<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    seed: u64,
    results: &[RunResult],
    bound: Option<f64>,
) -> MonteCarloSummary {
    Tally::of(results).summary(base, seed, bound, results.len(), false)
}

/// Which optional columns a study's `runs.csv` has.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunColumns {
    /// The sweep's grid point (last column `point`).
    pub sweep: bool,
    /// The safety measures of a scenario with a `safety` field ([`SAFETY_COLUMNS`]).
    pub safety: bool,
}

impl RunColumns {
    /// The columns of a study of the plan's grid points.
    pub fn of<F: FormationSource, R: RobotSource, S: FilterSource>(plan: &Plan<F, R, S>) -> Self {
        Self {
            sweep: plan.sweep.is_some(),
            safety: plan.points.iter().any(|p| p.safety.is_some()),
        }
    }
}

/// The safety columns of `runs.csv` (a scenario with a `safety` field), after the
/// components' and before the sweep's `point`: the smallest body-to-body clearance over
/// the run \[m\] (empty for one robot), whether two bodies ever overlapped, the smallest
/// body-to-obstacle clearance \[m\] (empty without obstacles), the deadlocks detected and
/// the largest slack of the filter [m/s²] (empty with `filter: Off`).
pub const SAFETY_COLUMNS: [&str; 5] = [
    "min_body_distance",
    "collision",
    "min_obstacle_clearance",
    "deadlocks",
    "max_slack",
];

/// A run's values of [`SAFETY_COLUMNS`], in that order (`None` where `runs.csv` leaves the
/// cell empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyCells {
    /// Smallest body-to-body clearance \[m\] (None for one robot).
    pub min_body_distance: Option<f64>,
    /// Whether two bodies ever overlapped.
    pub collision: bool,
    /// Smallest body-to-obstacle clearance \[m\] (None without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// Deadlocks detected (None with `filter: Off`).
    pub deadlocks: Option<usize>,
    /// The filter's largest slack [m/s²] (None with `filter: Off`).
    pub max_slack: Option<f64>,
}

impl SafetyCells {
    /// The run's safety measures (None for a run without them: no `safety` field, or a
    /// run that could not start).
    pub fn of(r: &RunResult) -> Option<Self> {
        let g = r.summary.safety.as_ref()?;
        let filter = g.filter_stats.as_ref();
        Some(Self {
            min_body_distance: g.min_body_distance,
            collision: g.collision,
            min_obstacle_clearance: g.min_obstacle_clearance,
            deadlocks: filter.map(|f| f.deadlocks.len()),
            max_slack: filter.map(|f| f.max_slack),
        })
    }
}

/// The header of `runs.csv`: the fixed columns, three per formation component, then the
/// optional ones of `columns` ([`SAFETY_COLUMNS`], and `point` for a sweep).
pub fn runs_header(components: &[(String, String)], columns: RunColumns) -> Vec<String> {
    let mut h: Vec<String> = [
        "run",
        "seed",
        "completed",
        "left_domain",
        "saturated_commands",
        "final_error_norm",
        "max_error_norm_after_settle",
        "inside_bound",
        "control_energy",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for (k, _) in components.iter().enumerate() {
        let k = k + 1;
        h.push(format!("z{k}_final_error"));
        h.push(format!("z{k}_max_abs_error_after_settle"));
        h.push(format!("z{k}_iae"));
    }
    if columns.safety {
        h.extend(SAFETY_COLUMNS.iter().map(|c| c.to_string()));
    }
    if columns.sweep {
        h.push("point".into());
    }
    h
}

/// One row of `runs.csv` ([`runs_header`] with the same `columns`).
pub fn runs_record(r: &RunResult, columns: RunColumns) -> Vec<String> {
    let s = &r.summary;
    let mut rec = vec![
        r.run.to_string(),
        r.seed.to_string(),
        s.completed.to_string(),
        r.left_domain.to_string(),
        s.saturated_commands.to_string(),
        s.final_error_norm.to_string(),
        s.max_error_norm_after_settle.to_string(),
        r.inside_bound.map(|b| b.to_string()).unwrap_or_default(),
        s.control_energy.to_string(),
    ];
    for st in &s.states {
        rec.push(st.final_error.to_string());
        rec.push(st.max_abs_error_after_settle.to_string());
        rec.push(st.iae.to_string());
    }
    if columns.safety {
        let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
        match SafetyCells::of(r) {
            Some(c) => {
                rec.push(opt(c.min_body_distance));
                rec.push(c.collision.to_string());
                rec.push(opt(c.min_obstacle_clearance));
                rec.push(c.deadlocks.map(|d| d.to_string()).unwrap_or_default());
                rec.push(opt(c.max_slack));
            }
            // a run that could not start measured nothing
            None => rec.extend(std::iter::repeat_n(String::new(), SAFETY_COLUMNS.len())),
        }
    }
    if columns.sweep {
        rec.push(r.point.map(|g| g.to_string()).unwrap_or_default());
    }
    rec
}

/// The pictures of a study (and a sweep's table), removed when a new `runs.csv`
/// replaces the one they show.
pub const STUDY_FIGURES: [&str; 7] = [
    "errors_histogram.svg",
    "errors_histogram.png",
    "paths.svg",
    "paths.png",
    "sweep.csv",
    "sweep.svg",
    "sweep.png",
];

fn io_error(path: &Path, e: &dyn std::fmt::Display) -> MonteCarloError {
    MonteCarloError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// `runs.csv` being written: a CSV writer over its temporary file; the header is written
/// with the first row (its components), or from the scenario when no run was done.
pub(crate) struct RunsCsv {
    path: PathBuf,
    writer: csv::Writer<AtomicFile>,
    header: bool,
    columns: RunColumns,
}

impl RunsCsv {
    /// `dir/name` under its temporary name (`dir` created if missing).
    pub(crate) fn create_named(
        dir: &Path,
        name: &str,
        columns: RunColumns,
    ) -> Result<Self, MonteCarloError> {
        std::fs::create_dir_all(dir).map_err(|e| io_error(dir, &e))?;
        let path = dir.join(name);
        let file = AtomicFile::create(&path).map_err(|e| io_error(&path, &e))?;
        Ok(Self {
            writer: csv::Writer::from_writer(file),
            path,
            header: false,
            columns,
        })
    }

    fn create(dir: &Path, columns: RunColumns) -> Result<Self, MonteCarloError> {
        Self::create_named(dir, "runs.csv", columns)
    }

    pub(crate) fn header(
        &mut self,
        components: &[(String, String)],
    ) -> Result<(), MonteCarloError> {
        if !self.header {
            self.header = true;
            self.writer
                .write_record(runs_header(components, self.columns))
                .map_err(|e| io_error(&self.path, &e))?;
        }
        Ok(())
    }

    pub(crate) fn row(&mut self, r: &RunResult) -> Result<(), MonteCarloError> {
        if !self.header {
            let c: Vec<(String, String)> = r
                .summary
                .states
                .iter()
                .map(|s| (s.name.clone(), s.unit.clone()))
                .collect();
            self.header(&c)?;
        }
        self.writer
            .write_record(runs_record(r, self.columns))
            .map_err(|e| io_error(&self.path, &e))
    }

    /// Writes a record read from another `runs.csv` (a shard's), header or row, as is.
    pub(crate) fn raw(&mut self, record: &csv::StringRecord) -> Result<(), MonteCarloError> {
        self.header = true;
        self.writer
            .write_record(record)
            .map_err(|e| io_error(&self.path, &e))
    }

    /// The file, flushed, still under its temporary name.
    pub(crate) fn finish(
        mut self,
        components: &[(String, String)],
    ) -> Result<AtomicFile, MonteCarloError> {
        self.header(components)?;
        let path = self.path;
        self.writer
            .into_inner()
            .map_err(|e| io_error(&path, e.error()))
    }

    /// Puts `runs.csv` and `summary.json` into place together
    /// ([`crate::run::commit_with_summary`]); `components` name the header's columns when
    /// no row was written.
    pub(crate) fn commit(
        self,
        components: &[(String, String)],
        dir: &Path,
        summary: &MonteCarloSummary,
    ) -> Result<(), MonteCarloError> {
        let file = self.finish(components)?;
        crate::run::commit_with_summary(
            file,
            &dir.join("summary.json"),
            &summary_text(summary),
            &STUDY_FIGURES,
        )
        .map_err(|(path, e)| io_error(&path, &e))?;
        if let Some(sw) = &summary.sweep {
            write_sweep_csv(dir, sw)?;
        }
        Ok(())
    }
}

/// The text of `summary.json`.
pub fn summary_text(summary: &MonteCarloSummary) -> String {
    serde_json::to_string_pretty(summary).expect("summary serializes") + "\n"
}

/// The components of `base`'s formation map, as `(name, unit)`.
pub fn components_of<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
) -> Vec<(String, String)> {
    base.formation_map()
        .components()
        .into_iter()
        .map(|c| (c.name, c.kind.unit().to_string()))
        .collect()
}

/// Writes `dir/runs.csv` and `dir/summary.json` (both renamed into place when complete;
/// on a failure the previous files are left as they were).
///
/// # Errors
/// The directory or a file cannot be written.
pub fn write_outputs(
    dir: &Path,
    results: &[RunResult],
    summary: &MonteCarloSummary,
) -> Result<(), MonteCarloError> {
    let columns = RunColumns {
        sweep: results.iter().any(|r| r.point.is_some()),
        safety: results.iter().any(|r| r.summary.safety.is_some()),
    };
    let mut csv = RunsCsv::create(dir, columns)?;
    for r in results {
        csv.row(r)?;
    }
    csv.commit(&[], dir, summary)
}

fn fmt_stats(s: Option<Stats>) -> String {
    match s {
        Some(s) => format!("{:>12.4e} {:>12.4e} {:>12.4e}", s.median, s.p95, s.max),
        None => format!("{:>12} {:>12} {:>12}", "-", "-", "-"),
    }
}

/// The printed summary.
pub fn format_summary(s: &MonteCarloSummary) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "Monte Carlo of {:?}: {} runs (seed {}), {} completed, {} left the formation's domain, {} failed otherwise, {} saturated",
        s.scenario, s.runs, s.seed, s.completed, s.left_domain, s.failed_other, s.saturated_runs
    );
    if s.interrupted {
        let _ = writeln!(
            o,
            "interrupted: {} of the {} runs asked for were done; the statistics are over them",
            s.runs, s.runs_requested
        );
    }
    let _ = writeln!(
        o,
        "{:<34} {:>12} {:>12} {:>12}",
        "error (completed runs)", "median", "p95", "max"
    );
    let _ = writeln!(o, "{:<34} {}", "‖z̃‖ final", fmt_stats(s.final_error_norm));
    let _ = writeln!(
        o,
        "{:<34} {}",
        "max ‖z̃‖ after settle",
        fmt_stats(s.max_error_norm_after_settle)
    );
    for st in &s.states {
        let _ = writeln!(
            o,
            "{:<34} {}",
            format!("|{}| final [{}]", st.name, st.unit),
            fmt_stats(st.final_abs_error)
        );
        let _ = writeln!(
            o,
            "{:<34} {}",
            format!("max |{}| after settle [{}]", st.name, st.unit),
            fmt_stats(st.max_abs_error_after_settle)
        );
    }
    if let Some(g) = &s.safety {
        let _ = writeln!(
            o,
            "safety ({} runs measured): {} with a body contact, {} with an obstacle contact, {} deadlocked, {} used slack; {} did not complete",
            g.runs_measured,
            g.runs_with_contact,
            g.runs_with_obstacle_contact,
            g.runs_with_deadlock,
            g.runs_with_slack,
            g.runs_not_completed
        );
        let _ = writeln!(
            o,
            "{:<34} {:>12} {:>12} {:>12} {:>12} {:>12}",
            "smallest clearance per run [m]", "min", "p5", "median", "p95", "max"
        );
        for (name, d) in [
            ("body to body", g.min_body_distance),
            ("body to obstacle", g.min_obstacle_clearance),
        ] {
            let cells = match d {
                Some(d) => format!(
                    "{:>12.4e} {:>12.4e} {:>12.4e} {:>12.4e} {:>12.4e}",
                    d.min, d.p5, d.median, d.p95, d.max
                ),
                None => format!(
                    "{:>12} {:>12} {:>12} {:>12} {:>12}",
                    "-", "-", "-", "-", "-"
                ),
            };
            let _ = writeln!(o, "{name:<34} {cells}");
        }
    }
    match (s.ultimate_bound, s.fraction_inside_bound) {
        (Some(b), Some(f)) => {
            let _ = writeln!(
                o,
                "ultimate bound (37) on ‖z̃‖: {b:.4e}; runs inside after settle: {:.1} %",
                100.0 * f
            );
        }
        _ => {
            let _ = writeln!(
                o,
                "ultimate bound (37): unknown (random slip has no bounded rate)"
            );
        }
    }
    o
}

/// A Monte Carlo study told to its caller as it goes (the command line draws a progress
/// bar from it; [`NoProgress`] ignores it). Called from the thread that calls
/// [`stream_runs`].
pub trait Progress {
    /// The study of `runs` runs starts.
    fn start(&self, _runs: usize) {}
    /// `done` runs (runs `0..done`) are finished and handed on.
    fn advance(&self, _done: usize) {}
    /// The study ended (every run done, interrupted or failed).
    fn finish(&self) {}
}

/// Progress that nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// A finished (or interrupted) study written to its folder: the summary, and what its
/// pictures need (`formation_plot::montecarlo::plot_study`).
#[derive(Debug, Clone)]
pub struct Study {
    /// What was written to `summary.json`.
    pub summary: MonteCarloSummary,
    /// The streamed statistics (histograms of the final and post-settle errors).
    pub tally: Tally,
    /// The decimated paths of the first [`PATH_RUNS`] runs, when paths were asked for.
    pub paths: Vec<RunPath>,
}

/// `formation montecarlo` without pictures and without progress: runs the study and
/// writes `runs.csv` and `summary.json` into `out` (see [`study`]).
///
/// # Errors
/// See [`study`].
pub fn montecarlo<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
) -> Result<MonteCarloSummary, MonteCarloError> {
    study(base, runs, threads, seed, out, false, &NoProgress).map(|s| s.summary)
}

/// Checks `--runs` and `--threads`.
///
/// # Errors
/// `runs` of 0 or above [`MAX_RUNS`], `threads` of 0.
pub fn check_options(runs: usize, threads: Option<usize>) -> Result<(), MonteCarloError> {
    if runs == 0 {
        return Err(formation_core::ParameterError::new("--runs", 0, "must be >= 1").into());
    }
    if runs > MAX_RUNS {
        return Err(formation_core::ParameterError::new(
            "--runs",
            runs,
            format!(
                "must be at most {MAX_RUNS} (MAX_RUNS: the statistics keep a few numbers per run)"
            ),
        )
        .into());
    }
    if threads == Some(0) {
        return Err(formation_core::ParameterError::new("--threads", 0, "must be >= 1").into());
    }
    Ok(())
}

/// The summary of a whole study from its tallies (one process or merged shards: the
/// same numbers give the same bytes).
pub fn study_summary<F: FormationSource, R: RobotSource, S: FilterSource>(
    plan: &Plan<F, R, S>,
    tally: &Tally,
    points: &SweepTally,
    interrupted: bool,
) -> MonteCarloSummary {
    let mut summary = tally.summary(
        plan.first(),
        plan.seed,
        plan.bound(),
        plan.total(),
        interrupted,
    );
    summary.sweep = plan
        .sweep
        .as_ref()
        .map(|sw| points.summary(sw, &plan.bounds, plan.runs));
    summary
}

/// Runs `runs` randomized copies of `base` (per grid point of its `sweep`, if any),
/// streaming each row into `out/runs.csv`, then writes `out/summary.json` (and, for a
/// sweep, `out/sweep.csv`); with `paths`, keeps the decimated paths of the first
/// [`PATH_RUNS`] runs for the pictures. After an interrupt the runs done so far are
/// written and the summary says `"interrupted": true`.
///
/// # Errors
/// `runs` of 0 or above [`MAX_RUNS`], `threads` of 0, a bad sweep, invalid draws, the
/// threads failing to start, or the outputs not being written (the previous outputs then
/// stay).
pub fn study<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
    paths: bool,
    progress: &dyn Progress,
) -> Result<Study, MonteCarloError> {
    check_options(runs, threads)?;
    let plan = Plan::new(base, runs, seed)?;
    let (threads, _) = threads_for(threads);
    let mut csv = RunsCsv::create(out, RunColumns::of(&plan))?;
    let mut tally = Tally::default();
    let mut points = SweepTally::new(plan.points.len());
    let mut kept: Vec<RunPath> = Vec::new();
    let done = stream_plan(
        &plan,
        0..plan.total(),
        threads,
        progress,
        paths,
        &mut |mut r| {
            csv.row(&r)?;
            tally.add(&r);
            if let Some(g) = r.point {
                points.add(g, &RowStats::of(&r));
            }
            if let Some(p) = r.path.take().filter(|_| kept.len() < PATH_RUNS) {
                kept.push(p);
            }
            Ok(())
        },
    )?;
    let summary = study_summary(&plan, &tally, &points, done.interrupted);
    csv.commit(&components_of(plan.first()), out, &summary)?;
    Ok(Study {
        summary,
        tally,
        paths: kept,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_stats_are_nearest_rank_over_the_sorted_sample() {
        // 1..=40 in a scrambled order: p5 is the 2nd smallest, p95 the 38th
        let v: Vec<f64> = (0..40).map(|k| f64::from((k * 17) % 40 + 1)).collect();
        let d = DistanceStats::of(&v).unwrap();
        assert_eq!(
            (d.min, d.p5, d.median, d.p95, d.max),
            (1.0, 2.0, 20.5, 38.0, 40.0)
        );
        let one = DistanceStats::of(&[-0.25]).unwrap();
        assert_eq!(
            (one.min, one.p5, one.median, one.p95, one.max),
            (-0.25, -0.25, -0.25, -0.25, -0.25)
        );
        assert!(DistanceStats::of(&[]).is_none());
    }

    #[test]
    fn a_rows_safety_cells_read_back_as_written() {
        let components = vec![("d12".to_string(), "m".to_string())];
        let columns = RunColumns {
            sweep: false,
            safety: true,
        };
        let header = csv::StringRecord::from(runs_header(&components, columns));
        let fixed = "0,1,true,false,0,0.1,0.2,,3.5,0.01,0.02,0.03";
        for (cells, want) in [
            (
                "-0.0125,true,0.30000000000000004,2,1e-7",
                Some(SafetyCells {
                    min_body_distance: Some(-0.0125),
                    collision: true,
                    min_obstacle_clearance: Some(0.30000000000000004),
                    deadlocks: Some(2),
                    max_slack: Some(1e-7),
                }),
            ),
            (
                ",false,,,",
                Some(SafetyCells {
                    min_body_distance: None,
                    collision: false,
                    min_obstacle_clearance: None,
                    deadlocks: None,
                    max_slack: None,
                }),
            ),
            // a run that could not start measured nothing
            (",,,,", None),
        ] {
            let line = format!("{fixed},{cells}");
            let row = csv::StringRecord::from(line.split(',').collect::<Vec<_>>());
            let got = RowStats::parse(&header, &row).unwrap();
            assert_eq!(got.safety, want, "{line}");
            let mut t = Tally::with_components(components.clone());
            t.add_row(&got);
            assert_eq!(t.safety.measured, usize::from(want.is_some()));
            assert_eq!(
                t.safety.contact,
                usize::from(want.is_some_and(|c| c.min_body_distance.is_some_and(|d| d < 0.0)))
            );
        }
        let bad = csv::StringRecord::from(
            format!("{fixed},0.1,false,,x,0")
                .split(',')
                .collect::<Vec<_>>(),
        );
        let e = RowStats::parse(&header, &bad).unwrap_err();
        assert!(e.contains("deadlocks"), "{e}");
    }
}
