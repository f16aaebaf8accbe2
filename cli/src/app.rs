//! The `formation` program as a library function, generic over the scenario format:
//! [`main`] for the built-in formations and robot models, [`main_with`] for a user's own
//! beside them, [`main_with_filter`] for a user's own safety filter as well, [`main_for`]
//! and [`main_for_all`] for any `Scenario<F, R>` / `Scenario<F, R, S>`. Every command,
//! flag, output and exit status is the same whichever is used; a program built on
//! [`main_with`] reads scenario files whose `formation:` and `model:` are built-in or its
//! own (and, with [`main_with_filter`], whose `safety.filter` is).
//!
//! ```no_run
//! // src/bin/my-formation.rs of a crate with its own formation and robot spec types
//! # use formation_scenario::scenario::{FormationSource, RobotSource};
//! # fn demo<MyFormation: FormationSource, MyRobot: RobotSource>() -> std::process::ExitCode {
//! formation_cli::main_with::<MyFormation, MyRobot>()
//! # }
//! ```

use crate::commands;
use crate::{interrupt, print_out};
use clap::{Parser, Subcommand};
use formation_scenario::plugin::Plugin;
use formation_scenario::safety::FilterSpec;
use formation_scenario::scenario::{FilterSource, FormationSource, ModelSpec, RobotSource};
use formations::FormationSpec;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Simulate and analyse centralized formation control of differential-drive robots
/// (De La Cruz & Carelli, "Dynamic Modeling and Centralized Formation Control of Mobile
/// Robots").
///
/// With no subcommand, runs the paper's Section V experiment from the embedded
/// scenario and writes its results to out/paper/.
#[derive(Parser, Debug)]
#[command(name = "formation", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Do not draw trajectory/errors/commands .svg and .png beside the CSV.
    #[arg(long, global = true)]
    no_plots: bool,
    /// Let a scenario's robot `file:` paths lead outside the scenario's folder (absolute
    /// paths, `..`, symbolic links out). Off by default: a scenario file may only name
    /// files in its own folder or below it, and is otherwise treated as untrusted.
    #[arg(long, global = true)]
    allow_outside_files: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scenario file (RON) and write trajectory.csv, summary.json and pictures.
    ///
    /// Prints, per formation state, the final error and the largest |error| after the
    /// scenario's settle time, beside the scenario's bounds. Exit status 2 on a bad
    /// scenario or a run that leaves the formation's domain (the trajectory up to then
    /// is still written), 1 when an output (a file or a picture) cannot be written (the
    /// previous outputs are then left as they were), 130 on SIGINT/SIGTERM (the
    /// trajectory up to the signal is written, with "completed": false).
    Run {
        /// Scenario file in RON (see the README's "Scenario format").
        file: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// Run the paper's Section V experiment (the embedded scenarios/paper.ron).
    Paper {
        /// Output directory (created if missing).
        #[arg(long, default_value = "out/paper")]
        out: PathBuf,
    },
    /// List the robot presets (published θ₁..θ₆) usable in scenarios.
    Robots,
    /// Stability analysis (34)-(37), bound (16) on a and (25) on ω for a scenario.
    ///
    /// Prints whether A_z is Hurwitz, P of (36) and its eigenvalues, the ball radius and
    /// ultimate bound of (37) for ‖J̄⁻¹Π‖ <= pibar (given, or implied by the scenario's
    /// disturbance), a_min of (16) and the ω bound of (25). Exit status 2 on bad input.
    Analyze {
        /// Scenario file in RON.
        file: PathBuf,
        /// Print one JSON object instead of the report.
        #[arg(long)]
        json: bool,
        /// Bound on the Euclidean norm of Π̄ = J̄⁻¹Π (overrides the disturbance's);
        /// finite, in [0, 1e100].
        #[arg(long, allow_negative_numbers = true)]
        pibar: Option<f64>,
        /// Q of (36): one value (multiple of I) or 2m comma-separated diagonal entries,
        /// each in [1e-100, 1e100].
        #[arg(long, allow_hyphen_values = true)]
        q: Option<String>,
    },
    /// Run N randomized copies of a scenario in parallel; write DIR/runs.csv and
    /// DIR/summary.json. Reproducible bit for bit for a seed, whatever --threads.
    ///
    /// Rows are streamed to disk in run order as runs finish. On SIGINT/SIGTERM the runs
    /// done so far are kept (summary "interrupted": true) and the exit status is 130.
    ///
    /// With `--shard I/K` (or a scheduler's array variables, see `--shards`), does only
    /// share I of K (0-based) of the runs and writes shard files
    /// (shard-IIII-of-KKKK.csv/.json) into DIR instead; `formation montecarlo merge OUT
    /// SHARD_DIR...` makes the study of them, byte for byte as one process would. A
    /// scenario with `sweep` studies --runs runs at every grid point and also writes
    /// DIR/sweep.csv and DIR/sweep.svg/.png.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Montecarlo {
        #[command(subcommand)]
        action: Option<MontecarloAction>,
        /// Scenario file in RON (its `montecarlo` field gives the ranges, its `sweep`
        /// field a grid of parameters).
        #[arg(required = true)]
        file: Option<PathBuf>,
        /// Number of runs, per grid point for a sweep (at most 1000000 in all).
        #[arg(long, required = true)]
        runs: Option<usize>,
        /// Do share I of K (0 <= I < K) of the runs and write shard files into --out.
        /// When absent, read from SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and
        /// SLURM_ARRAY_TASK_COUNT (Slurm job arrays), or JOB_COMPLETION_INDEX
        /// (Kubernetes Indexed Jobs) or AWS_BATCH_JOB_ARRAY_INDEX (AWS Batch) with
        /// --shards K.
        #[arg(long, value_name = "I/K")]
        shard: Option<String>,
        /// The shard count K, with the index from JOB_COMPLETION_INDEX or
        /// AWS_BATCH_JOB_ARRAY_INDEX (must agree with SLURM_ARRAY_TASK_COUNT).
        #[arg(long, value_name = "K")]
        shards: Option<usize>,
        /// Worker threads (default: all cores; more than 4 × the cores, or 256, is
        /// lowered to that with a notice).
        #[arg(long)]
        threads: Option<usize>,
        /// Master seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output directory (created if missing).
        #[arg(long, default_value = "out/montecarlo")]
        out: PathBuf,
    },
    /// Redraw a run's pictures from DIR/trajectory.csv.
    ///
    /// Writes trajectory, errors and commands (.svg and .png) into DIR, reading
    /// DIR/summary.json (if present) for names, units, bounds, limits and links.
    Plot {
        /// A run's output directory.
        dir: PathBuf,
    },
    /// Run a scenario's controller for real robots over JSON lines on stdin/stdout.
    ///
    /// One JSON object per line: measured states in, commands out (see the README's
    /// "JSON-lines protocol"). Bad lines get an error line and the loop goes on; end of
    /// input ends it.
    Control {
        /// Scenario file in RON (its robots, formation, gains, desired trajectory, limits).
        file: PathBuf,
    },
    /// Identify θ₁..θ₆ of model (7) from a velocity log (t,u_ref,w_ref,u,w) by filtered
    /// least squares on eq. (10); report standard errors, residual, condition number and
    /// a hold-out validation. Exit status 2 on a bad log or when the data cannot
    /// determine θ.
    Identify(crate::identify::IdentifyArgs),
    /// Simulate a robot under a rich excitation (sums of sinusoids within its command
    /// limits) and write a velocity log for `identify`.
    Excite(crate::identify::ExciteArgs),
    /// Time the closed loop of an n-robot chain on the workload of the project's numpy
    /// baseline docs/bench/chain_numpy.py and print one JSON line
    /// {"robots":N,"steps":S,"threads":K,"wall_s":…,"robot_steps_per_s":…,"path":"fused"}
    /// (the final formation error follows on stderr). docs/bench_vs_numpy.py prints
    /// numpy, --generic and the fused kernel side by side.
    Bench {
        /// Number of robots n (≥ 2).
        #[arg(long)]
        robots: usize,
        /// Number of timed steps (dt = 0.01 s; the state resets every 6000 steps).
        #[arg(long)]
        steps: usize,
        /// Worker threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Run the workload through the generic simulator (the `Simulator` with a
        /// `CentralizedController` that `formation run` uses, one thread) instead of the
        /// fused kernel; the line then says "path":"generic".
        #[arg(long)]
        generic: bool,
    },
}

/// `formation montecarlo merge`.
#[derive(Subcommand, Debug)]
enum MontecarloAction {
    /// Merge the shard files found in the SHARD_DIRs into OUT: runs.csv, summary.json
    /// (and sweep.csv), byte for byte as the study run in one process, and the pictures.
    ///
    /// Checks first that the shards are of one study (scenario, seed, runs) and that
    /// every shard appears exactly once; otherwise names the shard, writes nothing and
    /// exits with status 2.
    Merge {
        /// Output directory (created if missing).
        out: PathBuf,
        /// Folders holding shard files (one or several shards each).
        #[arg(required = true)]
        shard_dirs: Vec<PathBuf>,
    },
}

/// The `formation` program for the built-in formations and robot models: parses the
/// command line, runs the command, and returns its exit status (the `formation`
/// binary's whole `main`).
pub fn main() -> ExitCode {
    main_for::<FormationSpec, ModelSpec>()
}

/// The `formation` program for scenarios whose `formation:` is a built-in formation or
/// an `F`, and whose robots' `model:` is a built-in model or an `R`
/// (`Scenario<Plugin<FormationSpec, F>, Plugin<ModelSpec, R>>`, see
/// [`formation_scenario::plugin`]). A variant name of `F` or `R` that is also a built-in
/// one is read as the built-in one.
pub fn main_with<F: FormationSource, R: RobotSource>() -> ExitCode {
    main_for::<Plugin<FormationSpec, F>, Plugin<ModelSpec, R>>()
}

/// As [`main_with`], and the scenarios' `safety.filter` is a built-in filter
/// ([`FilterSpec`]: `Cbf(..)`, `Off`) or an `S`
/// (`Scenario<Plugin<FormationSpec, F>, Plugin<ModelSpec, R>, Plugin<FilterSpec, S>>`):
/// `run`, `montecarlo`, `control` and `analyze` use the user's filter through the same
/// code as the built-in one.
pub fn main_with_filter<F: FormationSource, R: RobotSource, S: FilterSource>() -> ExitCode {
    main_for_all::<Plugin<FormationSpec, F>, Plugin<ModelSpec, R>, Plugin<FilterSpec, S>>()
}

/// The `formation` program for scenarios of type `Scenario<F, R>` exactly (for example
/// only the user's formations, or `Plugin` of other sets), with the built-in filters.
pub fn main_for<F: FormationSource, R: RobotSource>() -> ExitCode {
    main_for_all::<F, R, FilterSpec>()
}

/// The `formation` program for scenarios of type `Scenario<F, R, S>` exactly: `S` is what
/// a scenario's `safety.filter` holds.
pub fn main_for_all<F: FormationSource, R: RobotSource, S: FilterSource>() -> ExitCode {
    crate::exit_quietly_on_stdout_errors();
    let cli = Cli::parse();
    formation_scenario::scenario::LoadOptions {
        allow_outside_files: cli.allow_outside_files,
    }
    .set_process_default();
    let plots = !cli.no_plots;
    if matches!(
        cli.command,
        None | Some(Command::Run { .. } | Command::Paper { .. } | Command::Montecarlo { .. })
    ) && let Err(e) = interrupt::install()
    {
        eprintln!("warning: {e}");
    }
    match cli.command {
        None => commands::paper::<F, R, S>(Path::new("out/paper"), plots),
        Some(Command::Paper { out }) => commands::paper::<F, R, S>(&out, plots),
        Some(Command::Run { file, out }) => commands::run::<F, R, S>(&file, &out, plots),
        Some(Command::Bench {
            robots,
            steps,
            threads,
            generic,
        }) => commands::bench(robots, steps, threads, generic),
        Some(Command::Robots) => match print_out(&commands::robots_text::<R>()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(code) => code,
        },
        Some(Command::Analyze {
            file,
            json,
            pibar,
            q,
        }) => commands::analyze::<F, R, S>(&file, json, pibar, q.as_deref()),
        Some(Command::Montecarlo {
            action: Some(MontecarloAction::Merge { out, shard_dirs }),
            ..
        }) => commands::montecarlo_merge::<F, R, S>(&out, &shard_dirs, plots),
        Some(Command::Montecarlo {
            action: None,
            file,
            runs,
            shard,
            shards,
            threads,
            seed,
            out,
        }) => {
            // clap makes FILE and --runs required without a subcommand
            let (Some(file), Some(runs)) = (file, runs) else {
                return crate::bad_input("montecarlo needs FILE and --runs N");
            };
            let options = commands::McOptions {
                runs,
                threads,
                seed,
                shard,
                shards,
            };
            commands::montecarlo::<F, R, S>(&file, &options, &out, plots)
        }
        Some(Command::Plot { dir }) => commands::plot(&dir),
        Some(Command::Control { file }) => commands::control::<F, R, S>(&file),
        Some(Command::Identify(args)) => crate::identify::run_identify(&args),
        Some(Command::Excite(args)) => crate::identify::run_excite(&args),
    }
}
