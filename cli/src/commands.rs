//! One function per command of `formation`: each loads its input through the library
//! crates, prints, and returns the exit status (0 done, 1 an output could not be
//! written, 2 bad input or a run that stopped, 130 interrupted).

use crate::{EXIT_INTERRUPTED, bad_input, interrupt, print_out};
use formation_core::FormationMap as _;
use formation_core::io::Num;
use formation_scenario::run::format_table;
use formation_scenario::scenario::{FilterSource, FormationSource, PAPER_SCENARIO, RobotSource};
use formation_scenario::{RunError, Scenario, run_scenario};
use std::io::{self, Write as _};
use std::path::Path;
use std::process::ExitCode;

use formation_scenario::montecarlo as mc;

/// The Monte Carlo progress bar on stderr (hidden when stderr is not a terminal).
struct Bar(indicatif::ProgressBar);

impl Bar {
    fn new() -> Self {
        use std::io::IsTerminal as _;
        if !io::stderr().is_terminal() {
            return Self(indicatif::ProgressBar::hidden());
        }
        let b = indicatif::ProgressBar::new(0);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}",
        ) {
            b.set_style(style);
        }
        Self(b)
    }
}

impl mc::Progress for Bar {
    fn start(&self, runs: usize) {
        self.0.set_length(runs as u64);
    }
    fn advance(&self, done: usize) {
        self.0.set_position(done as u64);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// `formation analyze FILE [--json] [--pibar X] [--q Q]`: prints the analysis; exit
/// status 2 on a bad scenario, option or a failed analysis.
pub fn analyze<F: FormationSource, R: RobotSource, S: FilterSource>(
    file: &std::path::Path,
    json: bool,
    pibar: Option<f64>,
    q: Option<&str>,
) -> std::process::ExitCode {
    let sc = match Scenario::<F, R, S>::read(file) {
        Ok(sc) => sc,
        Err(e) => return bad_input(e),
    };
    let q = match q
        .map(|t| formation_scenario::analyze::parse_q(t, sc.formation_map().dim()))
        .transpose()
    {
        Ok(q) => q,
        Err(e) => return bad_input(e),
    };
    match formation_scenario::analyze::analyze(&sc, pibar, q.as_ref()) {
        Ok(a) => {
            let text = if json {
                serde_json::to_string_pretty(&a).expect("analysis serializes") + "\n"
            } else {
                formation_scenario::analyze::format_analysis(&a)
            };
            match print_out(&text) {
                Ok(()) => ExitCode::SUCCESS,
                Err(code) => code,
            }
        }
        Err(e) => bad_input(format_args!("{}: {e}", file.display())),
    }
}

/// The `formation control FILE` command: loads the scenario, then serves standard input
/// and output. Exit status 2 on a bad scenario, 0 at end of input, 1 when standard input
/// cannot be read or a reply cannot be written (quietly when standard output was
/// closed: a broken pipe).
pub fn control<F: FormationSource, R: RobotSource, S: FilterSource>(file: &Path) -> ExitCode {
    let scenario = match Scenario::<F, R, S>::read(file) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    let mut control = match formation_scenario::control::control_loop(&scenario) {
        Ok(c) => c,
        Err(e) => return bad_input(format_args!("{}: {e}", file.display())),
    };
    let stdin = io::stdin().lock();
    let stdout = io::BufWriter::new(io::stdout().lock());
    match formation_scenario::control::serve(&mut control, &scenario.name, stdin, stdout) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => ExitCode::from(1),
        Err(e) => {
            // never panic, even if standard error is gone too
            let _ = writeln!(io::stderr(), "error: {e}");
            ExitCode::from(1)
        }
    }
}

/// The options of `formation montecarlo FILE`.
#[derive(Debug, Clone)]
pub struct McOptions {
    /// `--runs` (per grid point).
    pub runs: usize,
    /// `--threads`.
    pub threads: Option<usize>,
    /// `--seed`.
    pub seed: u64,
    /// `--shard I/K`.
    pub shard: Option<String>,
    /// `--shards K`.
    pub shards: Option<usize>,
}

/// `formation montecarlo FILE --runs N [--threads K] [--seed S] [--out DIR] [--shard I/K |
/// --shards K]`: exit status 2 on a bad scenario, option or scheduler variable, 1 when
/// the outputs (tables or pictures) cannot be written, 130 when interrupted (the runs
/// done so far are written; a shard writes nothing then). `--threads` above
/// `formation_scenario::montecarlo::thread_limit` is lowered to it with a notice on
/// stderr. The progress bar is drawn only when stderr is a terminal.
pub fn montecarlo<F: FormationSource, R: RobotSource, S: FilterSource>(
    file: &Path,
    o: &McOptions,
    out: &Path,
    plots: bool,
) -> std::process::ExitCode {
    use formation_scenario::shard;
    let chosen = match &o.shard {
        Some(text) => shard::Shard::parse(text).map(|s| Some((s, "--shard".to_string()))),
        None => shard::shard_from_env(o.shards, &|k| std::env::var(k).ok()),
    };
    let chosen = match chosen {
        Ok(c) => c,
        Err(e) => return bad_input(e),
    };
    if let (Some(_), Some(k)) = (&o.shard, o.shards) {
        return bad_input(format_args!(
            "--shards {k} goes with a scheduler's index variable, not with --shard"
        ));
    }
    if let (_, Some(notice)) = mc::threads_for(o.threads) {
        eprintln!("notice: {notice}");
    }
    if let Some((which, from)) = chosen {
        return montecarlo_shard::<F, R, S>(file, o, which, &from, out);
    }
    let sc = match Scenario::<F, R, S>::read(file) {
        Ok(sc) => sc,
        Err(e) => return bad_input(e),
    };
    let bar = Bar::new();
    match mc::study(&sc, o.runs, o.threads, o.seed, out, plots, &bar) {
        Ok(study) => {
            let first = match &sc.sweep {
                None => sc.clone(),
                // the study validated every grid point: point 0 names the pictures
                Some(spec) => match spec.grid().and_then(|g| g.apply(&sc, 0)) {
                    Ok(p) => p,
                    Err(e) => return bad_input(e),
                },
            };
            report_study(&first, study, out, plots, "")
        }
        Err(e) => study_failed(e, file, out),
    }
}

fn study_failed(e: mc::MonteCarloError, file: &Path, out: &Path) -> ExitCode {
    match e {
        e @ mc::MonteCarloError::Io { .. } => {
            eprintln!("error: {e}");
            eprintln!(
                "The previous outputs in {} were left as they were.",
                out.display()
            );
            ExitCode::from(1)
        }
        e @ mc::MonteCarloError::Threads { .. } => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        e => bad_input(format_args!("{}: {e}", file.display())),
    }
}

/// Draws a finished study's pictures (unless off or interrupted) and prints its summary;
/// `intro` is printed first.
fn report_study<F: FormationSource, R: RobotSource, S: FilterSource>(
    first: &Scenario<F, R, S>,
    study: mc::Study,
    out: &Path,
    plots: bool,
    intro: &str,
) -> ExitCode {
    let figs = (plots && !study.summary.interrupted).then(|| {
        let refs: Vec<&mc::RunPath> = study.paths.iter().collect();
        formation_plot::montecarlo::plot_study(out, first, &study.tally, &refs, &study.summary)
            .and_then(|_| match &study.summary.sweep {
                Some(sw) => formation_plot::sweep::plot_sweep(out, sw, &study.summary).map(Some),
                None => Ok(None),
            })
    });
    let s = study.summary;
    let mut text = intro.to_string();
    text += &mc::format_summary(&s);
    text += &format!(
        "Wrote {}/runs.csv and {}/summary.json{}\n",
        out.display(),
        out.display(),
        if s.sweep.is_some() {
            format!(" and {}/sweep.csv", out.display())
        } else {
            String::new()
        }
    );
    let mut code = 0;
    if s.interrupted {
        eprintln!(
            "error: {}: the {} runs done (of {}) are in {}/runs.csv; summary.json says \"interrupted\": true",
            crate::interrupt::MESSAGE,
            s.runs,
            s.runs_requested,
            out.display()
        );
        code = EXIT_INTERRUPTED;
    }
    match figs {
        Some(Ok(sweep)) => {
            text += &format!(
                "Wrote errors_histogram.svg/.png, paths.svg/.png{} in {}\n",
                if sweep.is_some() {
                    ", sweep.svg/.png"
                } else {
                    ""
                },
                out.display()
            )
        }
        Some(Err(e)) => {
            eprintln!("error: cannot draw the pictures: {e}");
            code = 1;
        }
        None => {}
    }
    match print_out(&text) {
        Err(stdout) if code == 0 => stdout,
        _ => ExitCode::from(code),
    }
}

/// One shard of a study: its files into `out`.
fn montecarlo_shard<F: FormationSource, R: RobotSource, S: FilterSource>(
    file: &Path,
    o: &McOptions,
    which: formation_scenario::shard::Shard,
    from: &str,
    out: &Path,
) -> ExitCode {
    use formation_scenario::shard;
    let (source, sc) = match shard::Source::read::<F, R, S>(
        file,
        formation_scenario::scenario::LoadOptions::process_default(),
    ) {
        Ok(x) => x,
        Err(e) => return bad_input(e),
    };
    eprintln!(
        "shard {which} (from {from}): writing {}/{}.csv/.json; merge the shards with `formation montecarlo merge OUT SHARD_DIR...`",
        out.display(),
        which.stem()
    );
    let bar = Bar::new();
    match shard::run_shard(&sc, &source, o.runs, o.threads, o.seed, which, out, &bar) {
        Ok(m) => {
            let text = format!(
                "Shard {which} of the study of {:?} (seed {}, {} runs in all): runs {}..{}; wrote {}/{}.json\n",
                m.scenario,
                m.seed,
                m.total,
                m.first,
                m.end,
                out.display(),
                which.stem()
            );
            match print_out(&text) {
                Ok(()) => ExitCode::SUCCESS,
                Err(code) => code,
            }
        }
        Err(shard::ShardError::Interrupted) => {
            eprintln!("error: {}", shard::ShardError::Interrupted);
            ExitCode::from(EXIT_INTERRUPTED)
        }
        Err(shard::ShardError::Study(e)) => study_failed(e, file, out),
        Err(e) => bad_input(e),
    }
}

/// `formation montecarlo merge OUT SHARD_DIR...`: exit status 2 when the shards are not
/// one whole study (nothing is written then), 1 when an output cannot be written.
pub fn montecarlo_merge<F: FormationSource, R: RobotSource, S: FilterSource>(
    out: &Path,
    dirs: &[std::path::PathBuf],
    plots: bool,
) -> ExitCode {
    use formation_scenario::shard;
    match shard::merge::<F, R, S>(out, dirs) {
        Ok(m) => {
            let intro = format!("Merged {} shards.\n", m.shards);
            report_study(m.plan.first(), m.study, out, plots, &intro)
        }
        Err(e) if e.is_bad_input() => bad_input(e),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// `formation bench [--generic]`: times the fused kernel or the generic simulator, prints
/// the JSON line (with `"path"`) on stdout and the final formation error on
/// stderr; exit status 2 on bad arguments or a failed run, 1 when stdout cannot be
/// written (quietly for a closed pipe).
pub fn bench(robots: usize, steps: usize, threads: usize, generic: bool) -> std::process::ExitCode {
    let path = if generic {
        formation_bench::BenchPath::Generic
    } else {
        formation_bench::BenchPath::Fused
    };
    match formation_bench::run_bench_on(robots, steps, threads, path) {
        Ok(r) => {
            let line = formation_bench::BenchLine {
                threads,
                ..r.line.clone()
            };
            let mut out = std::io::stdout().lock();
            let printed = serde_json::to_string(&line)
                .map_err(std::io::Error::other)
                .and_then(|text| {
                    use std::io::Write;
                    writeln!(out, "{text}").and_then(|()| out.flush())
                });
            if let Err(e) = printed {
                return crate::stdout_failed(e);
            }
            let [ex, ey, ed, et] = r.final_errors;
            eprintln!(
                "final formation error at t = {:.2} s: |x1 err| = {ex:.3e} m, |y1 err| = {ey:.3e} m, max |d err| = {ed:.3e} m, max |theta err| = {et:.3e} rad{}",
                r.final_time,
                if r.line.threads != threads && generic {
                    " (1 thread used: --generic runs on one thread)".to_string()
                } else if r.line.threads != threads {
                    format!(
                        " ({} thread(s) used: {} robots make {} block(s) of {})",
                        r.line.threads,
                        robots,
                        robots.div_ceil(formation_bench::BLOCK),
                        formation_bench::BLOCK
                    )
                } else {
                    String::new()
                }
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

/// The `formation plot DIR` command. Exit status 2 on a missing or malformed CSV or
/// summary, 1 on a drawing or writing failure.
pub fn plot(dir: &Path) -> std::process::ExitCode {
    match formation_plot::plot_dir(dir) {
        Ok(figs) => {
            use std::fmt::Write as _;
            let mut text = String::new();
            for f in &figs {
                let _ = writeln!(
                    text,
                    "Wrote {} and {} ({}×{} px)",
                    f.svg.display(),
                    f.png.display(),
                    f.size.0,
                    f.size.1
                );
            }
            match print_out(&text) {
                Ok(()) => std::process::ExitCode::SUCCESS,
                Err(code) => code,
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            let code = match e {
                formation_plot::PlotError::Csv { .. }
                | formation_plot::PlotError::Summary { .. } => 2,
                formation_plot::PlotError::Io { .. } if !dir.join("trajectory.csv").exists() => 2,
                _ => 1,
            };
            std::process::ExitCode::from(code)
        }
    }
}

/// `formation run FILE [--out DIR]`: runs the scenario file, draws its pictures unless
/// `plots` is off, prints the table. Exit status: 0; 2 for a bad scenario or a run that
/// stopped (left the domain, diverged); 1 when an output could not be written (files,
/// pictures or stdout); 130 when interrupted.
pub fn run<F: FormationSource, R: RobotSource, S: FilterSource>(
    file: &Path,
    out: &Path,
    plots: bool,
) -> ExitCode {
    match Scenario::<F, R, S>::read(file) {
        Ok(sc) => execute(&sc, out, plots, false),
        Err(e) => bad_input(e),
    }
}

/// `formation paper [--out DIR]` (and `formation` alone): runs the embedded paper
/// scenario (`scenarios/paper.ron`) into `out`, as [`run`] does a file.
pub fn paper<F: FormationSource, R: RobotSource, S: FilterSource>(
    out: &Path,
    plots: bool,
) -> ExitCode {
    let sc = match paper_scenario::<F, R, S>() {
        Ok(sc) => sc,
        Err(e) => return bad_input(e),
    };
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

/// The embedded paper scenario read as a `Scenario<F, R, S>` (whose formation and robots
/// are built in: an error only for an `F` or `R` without the built-ins).
fn paper_scenario<F: FormationSource, R: RobotSource, S: FilterSource>()
-> Result<Scenario<F, R, S>, formation_scenario::ScenarioError> {
    Scenario::parse(PAPER_SCENARIO, "scenarios/paper.ron (embedded)", None)
}

/// Whether `sc` is the paper's Section V scenario: the embedded one, or a file with the
/// same content (where it was read from and with what trust aside).
fn is_paper<F: FormationSource, R: RobotSource, S: FilterSource>(sc: &Scenario<F, R, S>) -> bool {
    let Ok(paper) = paper_scenario::<F, R, S>() else {
        return false;
    };
    let mut same = sc.clone();
    same.base_dir.clone_from(&paper.base_dir);
    same.load_options = paper.load_options;
    same == paper
}

/// The line after the table: the paper's claim for the paper's scenario, else the
/// scenario's own bounds, else nothing.
fn claim<F: FormationSource, R: RobotSource, S: FilterSource>(sc: &Scenario<F, R, S>) -> String {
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
fn execute<F: FormationSource, R: RobotSource, S: FilterSource>(
    sc: &Scenario<F, R, S>,
    out: &Path,
    plots: bool,
    stdout_failed: bool,
) -> ExitCode {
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
        Err(RunError::Parameter(e)) => return bad_input(e),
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

/// What `formation robots` prints: the presets with their θ, then how the models of `R`
/// are written in a scenario ([`RobotSource::help`]).
pub fn robots_text<R: RobotSource>() -> String {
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
    s += &R::help();
    s
}
