//! `formation`: simulate centralized formation control of mobile robots
//! (De La Cruz & Carelli). Run with no arguments for the paper's experiment.

use clap::{Parser, Subcommand};
use formation_cli::{EXIT_INTERRUPTED, interrupt, print_out};
use formation_core::io::Num;
use formation_scenario::run::format_table;
use formation_scenario::{RunError, Scenario, run_scenario};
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
    Montecarlo {
        /// Scenario file in RON (its `montecarlo` field gives the ranges).
        file: PathBuf,
        /// Number of runs (at most 1000000).
        #[arg(long)]
        runs: usize,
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
    Identify(formation_cli::identify::IdentifyArgs),
    /// Simulate a robot under a rich excitation (sums of sinusoids within its command
    /// limits) and write a velocity log for `identify`.
    Excite(formation_cli::identify::ExciteArgs),
    /// Time the closed loop of an n-robot chain on the workload of
    /// shared/bench/chain_numpy.py and print one JSON line
    /// {"robots":N,"steps":S,"threads":K,"wall_s":…,"robot_steps_per_s":…}
    /// (the final formation error follows on stderr).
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
    },
}

fn main() -> ExitCode {
    formation_cli::exit_quietly_on_stdout_errors();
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
        None => paper(Path::new("out/paper"), plots),
        Some(Command::Paper { out }) => paper(&out, plots),
        Some(Command::Run { file, out }) => match Scenario::load(&file) {
            Ok(sc) => execute(&sc, &out, plots, false),
            Err(e) => formation_cli::bad_input(e),
        },
        Some(Command::Bench {
            robots,
            steps,
            threads,
        }) => formation_cli::commands::bench(robots, steps, threads),
        Some(Command::Robots) => match print_out(&robots_text()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(code) => code,
        },
        Some(Command::Analyze {
            file,
            json,
            pibar,
            q,
        }) => formation_cli::commands::analyze(&file, json, pibar, q.as_deref()),
        Some(Command::Montecarlo {
            file,
            runs,
            threads,
            seed,
            out,
        }) => formation_cli::commands::montecarlo(&file, runs, threads, seed, &out, plots),
        Some(Command::Plot { dir }) => formation_cli::commands::plot(&dir),
        Some(Command::Control { file }) => formation_cli::commands::control(&file),
        Some(Command::Identify(args)) => formation_cli::identify::run_identify(&args),
        Some(Command::Excite(args)) => formation_cli::identify::run_excite(&args),
    }
}

fn paper(out: &Path, plots: bool) -> ExitCode {
    let sc = Scenario::paper();
    let intro = format!(
        "Running the paper's experiment (De La Cruz & Carelli, Section V): two Pioneer 3-DX,\n\
         T = {} s, |u_ref| <= 0.75 m/s, |w_ref| <= 1.745 rad/s, {} s simulated.\n",
        Num(sc.control_period),
        Num(sc.duration)
    );
    // A closed stdout does not stop the run: its files are still written (exit 1 after).
    let stdout_failed = print_out(&intro).is_err();
    execute(&sc, out, plots, stdout_failed)
}

/// Whether `sc` is the paper's Section V scenario: the embedded one, or a file with the
/// same content (where it was read from and with what trust aside).
fn is_paper(sc: &Scenario) -> bool {
    let paper = Scenario::paper();
    let mut same = sc.clone();
    same.base_dir.clone_from(&paper.base_dir);
    same.load_options = paper.load_options;
    same == paper
}

/// The line after the table: the paper's claim for the paper's scenario, else the
/// scenario's own bounds, else nothing.
fn claim(sc: &Scenario) -> String {
    if is_paper(sc) {
        "Paper's claim (Section V, real robots): distance errors < 0.05 m and angle error < 0.03 rad after 17.5 s.\n".into()
    } else if let Some(b) = &sc.bounds {
        format!(
            "Bounds of scenario {:?}: distance errors < {} m and angle errors < {} rad after {} s.\n",
            sc.name,
            Num(b.length),
            Num(b.angle),
            Num(sc.settle_time)
        )
    } else {
        String::new()
    }
}

/// Runs `sc` into `out`, draws its pictures, prints the table. Exit status: 0; 2 for a
/// bad scenario or a run that stopped (left the domain, diverged); 1 when an output
/// could not be written (files, pictures or stdout); 130 when interrupted.
fn execute(sc: &Scenario, out: &Path, plots: bool, stdout_failed: bool) -> ExitCode {
    let result = run_scenario(sc, Some(out));
    let interrupted = interrupt::requested();
    let mut text = String::new();
    let mut picture_failed = false;
    if plots && !interrupted && !matches!(result, Err(RunError::Parameter(_) | RunError::Io { .. }))
    {
        match formation_plot::after_run(out) {
            Ok(line) => text += &line,
            Err(e) => {
                eprintln!("error: cannot draw the pictures: {e}");
                picture_failed = true;
            }
        }
    }
    let code: u8 = match result {
        Ok(report) => {
            text += &format_table(&report.summary);
            text += &claim(sc);
            text += &format!(
                "Wrote {}/trajectory.csv and {}/summary.json\n",
                out.display(),
                out.display()
            );
            if picture_failed { 1 } else { 0 }
        }
        Err(RunError::Simulation { source, summary }) => {
            text += &format_table(&summary);
            if interrupted {
                eprintln!(
                    "error: {}",
                    summary.error.as_deref().unwrap_or(interrupt::MESSAGE)
                );
                eprintln!(
                    "The trajectory up to t = {} s and its summary (\"completed\": false) were written to {}",
                    formation_scenario::run::seconds(summary.final_time),
                    out.display()
                );
                EXIT_INTERRUPTED
            } else {
                eprintln!("error: {source}");
                eprintln!(
                    "The trajectory up to t = {} s was written to {}/trajectory.csv",
                    formation_scenario::run::seconds(summary.final_time),
                    out.display()
                );
                if picture_failed { 1 } else { 2 }
            }
        }
        Err(RunError::Parameter(e)) => return formation_cli::bad_input(e),
        Err(e) => {
            eprintln!("error: {e}");
            if matches!(e, RunError::Io { .. }) {
                eprintln!(
                    "The previous outputs in {} were left as they were.",
                    out.display()
                );
            }
            1
        }
    };
    if stdout_failed {
        return ExitCode::from(code.max(1));
    }
    match print_out(&text) {
        Err(stdout) if code == 0 => stdout,
        _ => ExitCode::from(code),
    }
}

fn robots_text() -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<22} {:<62} θ1..θ6 [s, s, s·m/rad², -, s/m, -]",
        "preset", "robot"
    );
    for p in robots::presets() {
        let th: Vec<String> = p.theta.0.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(
            s,
            "{:<22} {:<62} [{}]",
            p.name,
            p.description,
            th.join(", ")
        );
    }
    s += "\nSources: see `robots::presets` (De La Cruz & Carelli 2006; Martins, MATLAB File Exchange 44850).\n";
    s += "Pioneer 3-DX presets carry |u_ref| <= 0.75 m/s, |w_ref| <= 1.745 rad/s, |du| <= 0.3 m/s², |dw| <= 1.745 rad/s².\n";
    s += "Also in scenarios: Unicycle(file: Some(\"robot.ron\"), a: ..) (a file from `formation identify --out`),\n";
    s += "Omnidirectional(tau: (u: .., v: .., w: ..), a: .., heading: .., heading_gain: ..), KinematicUnicycle(a: ..).\n";
    s
}
