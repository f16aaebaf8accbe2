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
//! ([`crate::plot::montecarlo`]); for the latter the first [`PATH_RUNS`] runs record a
//! decimated path of each robot's point h (at most [`PATH_POINTS`] points per robot),
//! into buffers allocated before the run starts.

use crate::analyze::analyze;
use crate::run::{Recorder, RunError, Summary};
use crate::scenario::{PlantSpec, Scenario};
use formation_core::uncertainty::mix64;
use formation_core::{FormationMap, Observer, Snapshot};
use indicatif::{ProgressBar, ProgressStyle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a Monte Carlo study failed (a single run leaving the domain is a result, not this).
#[derive(Debug, Error)]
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
    /// Run index (0-based).
    pub run: usize,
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
#[derive(Debug, Clone, PartialEq, Default)]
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
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), String> {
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

/// Feeds every snapshot to the statistics recorder, then to the path recorder.
struct Both<'a> {
    rec: &'a mut Recorder,
    path: Option<&'a mut PathRecorder>,
}

impl Observer for Both<'_> {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), String> {
        self.rec.observe(s)?;
        match self.path.as_deref_mut() {
            Some(p) => p.observe(s),
            None => Ok(()),
        }
    }
}

/// Runs one scenario without files (as [`crate::run::run_scenario`] with no output
/// directory), recording its path when `record` is set. Returns the summary, whether
/// the run left the formation's domain, and the path.
fn run_one(
    sc: &Scenario,
    record: bool,
) -> Result<(Summary, bool, Option<RunPath>), formation_core::ParameterError> {
    let (mut sim, x0) = sc.build()?;
    let components = sim.controller().formation().map().components();
    let (n, m) = (sim.controller().fleet().len(), components.len());
    let io = |e: RunError| formation_core::ParameterError::new("run", &sc.name, e.to_string());
    let mut rec = Recorder::new(None, n, components, sc.settle_time).map_err(io)?;
    let mut path = record.then(|| {
        let periods = (sc.duration / sc.control_period).ceil().max(0.0) as usize + 1;
        PathRecorder::new(periods, n, m, PATH_POINTS)
    });
    let result = sim.run(
        &x0,
        &mut Both {
            rec: &mut rec,
            path: path.as_mut(),
        },
    );
    let err = result.as_ref().err();
    let mut summary = rec.finish(&sc.name, sc.bounds, err).map_err(io)?;
    summary.setup = crate::plot::RunSetup::from_scenario(sc).ok();
    let left = matches!(err, Some(formation_core::SimError::LeftDomain { .. }));
    Ok((summary, left, path.map(PathRecorder::finish)))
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
}

/// The seed of run `run`: `mix64(seed ^ mix64(run))`.
pub fn run_seed(seed: u64, run: usize) -> u64 {
    mix64(seed ^ mix64(run as u64))
}

/// The randomized copy of `base` for run `run` (see the module docs).
///
/// # Errors
/// The base's plant cannot be built.
pub fn randomized(
    base: &Scenario,
    seed: u64,
    run: usize,
) -> Result<Scenario, formation_core::ParameterError> {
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

/// Runs `runs` randomized copies of `base` on `threads` threads (all cores if None),
/// returning the results in run order and the ultimate bound used to judge them.
/// No paths are recorded (see [`run_all_paths`]).
///
/// # Errors
/// Invalid draws, or the thread pool failing.
pub fn run_all(
    base: &Scenario,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    progress: bool,
) -> Result<(Vec<RunResult>, Option<f64>), MonteCarloError> {
    run_all_paths(base, runs, threads, seed, progress, false)
}

/// As [`run_all`]; when `paths` is set, the first [`PATH_RUNS`] runs also record their
/// decimated path ([`RunResult::path`]). Recording does not change any result.
///
/// # Errors
/// Invalid draws, or the thread pool failing.
pub fn run_all_paths(
    base: &Scenario,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    progress: bool,
    paths: bool,
) -> Result<(Vec<RunResult>, Option<f64>), MonteCarloError> {
    let bound = ultimate_bound(base);
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(k) = threads {
        builder = builder.num_threads(k);
    }
    let pool = builder.build().map_err(|e| MonteCarloError::Threads {
        threads: threads.unwrap_or(0),
        message: e.to_string(),
    })?;
    let bar = if progress {
        let b = ProgressBar::new(runs as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
        {
            b.set_style(style);
        }
        b
    } else {
        ProgressBar::hidden()
    };
    let results: Result<Vec<RunResult>, formation_core::ParameterError> = pool.install(|| {
        (0..runs)
            .into_par_iter()
            .map(|r| {
                let sc = randomized(base, seed, r)?;
                let (summary, left_domain, path) = run_one(&sc, paths && r < PATH_RUNS)?;
                bar.inc(1);
                let inside_bound =
                    bound.map(|b| summary.completed && summary.max_error_norm_after_settle <= b);
                Ok(RunResult {
                    run: r,
                    seed: run_seed(seed, r),
                    summary,
                    left_domain,
                    inside_bound,
                    path,
                })
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok((results?, bound))
}

/// The ultimate bound (37) for the largest disturbance the draws allow.
fn ultimate_bound(base: &Scenario) -> Option<f64> {
    let mut sc = base.clone();
    let s = base.montecarlo.map(|m| m.disturbance_scale).unwrap_or(0.0);
    if let Some(u) = sc.uncertainty.as_mut() {
        u.disturbance = u.disturbance.scaled(1.0 + s);
    }
    analyze(&sc, None, None).ok()?.ultimate_bound
}

/// Statistics of the runs.
pub fn summarize(
    base: &Scenario,
    seed: u64,
    results: &[RunResult],
    bound: Option<f64>,
) -> MonteCarloSummary {
    let done: Vec<&RunResult> = results.iter().filter(|r| r.summary.completed).collect();
    let norms_final: Vec<f64> = done.iter().map(|r| r.summary.final_error_norm).collect();
    let norms_after: Vec<f64> = done
        .iter()
        .map(|r| r.summary.max_error_norm_after_settle)
        .collect();
    let states = base_components(results)
        .into_iter()
        .enumerate()
        .map(|(k, (name, unit))| {
            let f: Vec<f64> = done
                .iter()
                .map(|r| r.summary.states[k].final_error.abs())
                .collect();
            let a: Vec<f64> = done
                .iter()
                .map(|r| r.summary.states[k].max_abs_error_after_settle)
                .collect();
            ComponentStats {
                name,
                unit,
                final_abs_error: Stats::of(&f),
                max_abs_error_after_settle: Stats::of(&a),
            }
        })
        .collect();
    let left = results.iter().filter(|r| r.left_domain).count();
    MonteCarloSummary {
        scenario: base.name.clone(),
        runs: results.len(),
        seed,
        completed: done.len(),
        left_domain: left,
        failed_other: results.len() - done.len() - left,
        saturated_runs: results
            .iter()
            .filter(|r| r.summary.saturated_commands > 0)
            .count(),
        ultimate_bound: bound,
        fraction_inside_bound: bound.map(|_| {
            results
                .iter()
                .filter(|r| r.inside_bound == Some(true))
                .count() as f64
                / results.len().max(1) as f64
        }),
        final_error_norm: Stats::of(&norms_final),
        max_error_norm_after_settle: Stats::of(&norms_after),
        states,
    }
}

fn base_components(results: &[RunResult]) -> Vec<(String, String)> {
    results
        .first()
        .map(|r| {
            r.summary
                .states
                .iter()
                .map(|s| (s.name.clone(), s.unit.clone()))
                .collect()
        })
        .unwrap_or_default()
}

/// The header of `runs.csv`.
pub fn runs_header(components: &[(String, String)]) -> Vec<String> {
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
    h
}

/// Writes `dir/runs.csv` and `dir/summary.json`.
///
/// # Errors
/// The directory or a file cannot be written.
pub fn write_outputs(
    dir: &Path,
    results: &[RunResult],
    summary: &MonteCarloSummary,
) -> Result<(), MonteCarloError> {
    let io = |path: &Path, e: &dyn std::fmt::Display| MonteCarloError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
    let path = dir.join("runs.csv");
    let mut w = csv::Writer::from_path(&path).map_err(|e| io(&path, &e))?;
    w.write_record(runs_header(&base_components(results)))
        .map_err(|e| io(&path, &e))?;
    for r in results {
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
        w.write_record(&rec).map_err(|e| io(&path, &e))?;
    }
    w.flush().map_err(|e| io(&path, &e))?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("summary serializes");
    std::fs::write(&path, text + "\n").map_err(|e| io(&path, &e))?;
    Ok(())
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

/// `formation montecarlo`: runs, writes, prints. Progress bar only when stderr is a
/// terminal. No pictures (see [`montecarlo_plots`]).
///
/// # Errors
/// See [`run_all`] and [`write_outputs`].
pub fn montecarlo(
    base: &Scenario,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
) -> Result<MonteCarloSummary, MonteCarloError> {
    montecarlo_plots(base, runs, threads, seed, out, false).map(|(s, _)| s)
}

/// As [`montecarlo`]; with `plots`, also draws `errors_histogram` and `paths` (SVG and
/// PNG) into `out` and returns what was drawn, or why drawing failed (the tables are
/// written either way).
///
/// # Errors
/// See [`run_all`] and [`write_outputs`].
#[allow(clippy::type_complexity)]
pub fn montecarlo_plots(
    base: &Scenario,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
    plots: bool,
) -> Result<
    (
        MonteCarloSummary,
        Option<Result<crate::plot::montecarlo::McFigures, crate::plot::PlotError>>,
    ),
    MonteCarloError,
> {
    if runs == 0 {
        return Err(formation_core::ParameterError::new("--runs", 0, "must be >= 1").into());
    }
    if threads == Some(0) {
        return Err(formation_core::ParameterError::new("--threads", 0, "must be >= 1").into());
    }
    let progress = std::io::stderr().is_terminal();
    let (results, bound) = run_all_paths(base, runs, threads, seed, progress, plots)?;
    let summary = summarize(base, seed, &results, bound);
    write_outputs(out, &results, &summary)?;
    let figs =
        plots.then(|| crate::plot::montecarlo::plot_montecarlo(out, base, &results, &summary));
    Ok((summary, figs))
}

/// `formation montecarlo FILE --runs N [--threads K] [--seed S] [--out DIR]`: exit status
/// 2 on a bad scenario or option, 1 when the outputs cannot be written. With `plots`
/// the two pictures are drawn too (a drawing failure is a warning).
pub fn command(
    file: &Path,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
    plots: bool,
) -> std::process::ExitCode {
    use std::process::ExitCode;
    let sc = match Scenario::load(file) {
        Ok(sc) => sc,
        Err(e) => return crate::bad_input(e),
    };
    match montecarlo_plots(&sc, runs, threads, seed, out, plots) {
        Ok((s, figs)) => {
            print!("{}", format_summary(&s));
            println!(
                "Wrote {}/runs.csv and {}/summary.json",
                out.display(),
                out.display()
            );
            match figs {
                Some(Ok(_)) => println!(
                    "Wrote errors_histogram.svg/.png, paths.svg/.png in {}",
                    out.display()
                ),
                Some(Err(e)) => eprintln!("warning: no pictures: {e}"),
                None => {}
            }
            ExitCode::SUCCESS
        }
        Err(e @ MonteCarloError::Io { .. }) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        Err(e) => crate::bad_input(format_args!("{}: {e}", file.display())),
    }
}
