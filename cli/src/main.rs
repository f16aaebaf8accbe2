//! `formation`: simulate centralized formation control of mobile robots
//! (De La Cruz & Carelli). Run with no arguments for the paper's experiment.

use clap::{Parser, Subcommand};
use formation_cli::run::format_table;
use formation_cli::{RunError, Scenario, Summary, run_scenario};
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
    /// is still written).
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
        /// Bound on the Euclidean norm of Π̄ = J̄⁻¹Π (overrides the disturbance's).
        #[arg(long)]
        pibar: Option<f64>,
        /// Q of (36): one value (multiple of I) or 2m comma-separated diagonal entries.
        #[arg(long)]
        q: Option<String>,
    },
    /// Run N randomized copies of a scenario in parallel; write DIR/runs.csv and
    /// DIR/summary.json. Reproducible bit for bit for a seed, whatever --threads.
    Montecarlo {
        /// Scenario file in RON (its `montecarlo` field gives the ranges).
        file: PathBuf,
        /// Number of runs.
        #[arg(long)]
        runs: usize,
        /// Worker threads (default: all cores).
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
    let cli = Cli::parse();
    formation_cli::scenario::LoadOptions {
        allow_outside_files: cli.allow_outside_files,
    }
    .set_process_default();
    let plots = !cli.no_plots;
    match cli.command {
        None => paper(Path::new("out/paper"), plots),
        Some(Command::Paper { out }) => paper(&out, plots),
        Some(Command::Run { file, out }) => match Scenario::load(&file) {
            Ok(sc) => execute(&sc, &out, plots),
            Err(e) => formation_cli::bad_input(e),
        },
        Some(Command::Bench {
            robots,
            steps,
            threads,
        }) => formation_cli::bench::main(robots, steps, threads),
        Some(Command::Robots) => {
            list_robots();
            ExitCode::SUCCESS
        }
        Some(Command::Analyze {
            file,
            json,
            pibar,
            q,
        }) => formation_cli::analyze::command(&file, json, pibar, q.as_deref()),
        Some(Command::Montecarlo {
            file,
            runs,
            threads,
            seed,
            out,
        }) => formation_cli::montecarlo::command(&file, runs, threads, seed, &out, plots),
        Some(Command::Plot { dir }) => formation_cli::plot::command(&dir),
        Some(Command::Control { file }) => formation_cli::control::command(&file),
        Some(Command::Identify(args)) => formation_cli::identify::run_identify(&args),
        Some(Command::Excite(args)) => formation_cli::identify::run_excite(&args),
    }
}

fn paper(out: &Path, plots: bool) -> ExitCode {
    let sc = Scenario::paper();
    println!("Running the paper's experiment (De La Cruz & Carelli, Section V): two Pioneer 3-DX,");
    println!(
        "T = {} s, |u_ref| <= 0.75 m/s, |w_ref| <= 1.745 rad/s, {} s simulated.",
        sc.control_period, sc.duration
    );
    execute(&sc, out, plots)
}

fn print_summary(s: &Summary) {
    print!("{}", format_table(s));
    if let Some(ok) = s.within_bounds {
        println!(
            "{}",
            if ok {
                "All post-settle errors are within the bounds."
            } else {
                "Some post-settle errors exceed the bounds."
            }
        );
    }
}

fn execute(sc: &Scenario, out: &Path, plots: bool) -> ExitCode {
    let result = run_scenario(sc, Some(out));
    if plots && !matches!(result, Err(RunError::Parameter(_) | RunError::Io { .. })) {
        formation_cli::plot::after_run(out);
    }
    match result {
        Ok(report) => {
            print_summary(&report.summary);
            println!(
                "Paper's claim (Section V, real robots): distance errors < 0.05 m and angle error < 0.03 rad after 17.5 s."
            );
            println!(
                "Wrote {}/trajectory.csv and {}/summary.json",
                out.display(),
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(RunError::Simulation { source, summary }) => {
            print_summary(&summary);
            eprintln!("error: {source}");
            eprintln!(
                "The trajectory up to t = {:.3} s was written to {}/trajectory.csv",
                summary.final_time,
                out.display()
            );
            ExitCode::from(2)
        }
        Err(RunError::Parameter(e)) => formation_cli::bad_input(e),
        Err(e @ RunError::Io { .. }) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn list_robots() {
    println!(
        "{:<22} {:<62} θ1..θ6 [s, s, s·m/rad², -, s/m, -]",
        "preset", "robot"
    );
    for p in robots::presets() {
        let th: Vec<String> = p.theta.0.iter().map(|v| format!("{v}")).collect();
        println!("{:<22} {:<62} [{}]", p.name, p.description, th.join(", "));
    }
    println!(
        "\nSources: see `robots::presets` (De La Cruz & Carelli 2006; Martins, MATLAB File Exchange 44850)."
    );
    println!(
        "Pioneer 3-DX presets carry |u_ref| <= 0.75 m/s, |w_ref| <= 1.745 rad/s, |du| <= 0.3 m/s², |dw| <= 1.745 rad/s²."
    );
    println!(
        "Also in scenarios: Unicycle(file: Some(\"robot.ron\"), a: ..) (a file from `formation identify --out`),"
    );
    println!(
        "Omnidirectional(tau: (u: .., v: .., w: ..), a: .., heading: .., heading_gain: ..), KinematicUnicycle(a: ..)."
    );
}
