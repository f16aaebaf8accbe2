//! One function per command of `formation`: each loads its input through the library
//! crates, prints, and returns the exit status (0 done, 1 an output could not be
//! written, 2 bad input or a run that stopped, 130 interrupted).

use crate::{EXIT_INTERRUPTED, bad_input, print_out};
use formation_core::FormationMap as _;
use formation_scenario::Scenario;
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
pub fn analyze(
    file: &std::path::Path,
    json: bool,
    pibar: Option<f64>,
    q: Option<&str>,
) -> std::process::ExitCode {
    let sc = match Scenario::load(file) {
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
pub fn control(file: &Path) -> ExitCode {
    let scenario = match Scenario::load(file) {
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

/// `formation montecarlo FILE --runs N [--threads K] [--seed S] [--out DIR]`: exit status
/// 2 on a bad scenario or option, 1 when the outputs (tables or pictures) cannot be
/// written, 130 when interrupted (the runs done so far are written). `--threads` above
/// `formation_scenario::montecarlo::thread_limit` is lowered to it with a notice on
/// stderr. The progress bar is drawn only when stderr is a terminal.
pub fn montecarlo(
    file: &Path,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    out: &Path,
    plots: bool,
) -> std::process::ExitCode {
    let sc = match Scenario::load(file) {
        Ok(sc) => sc,
        Err(e) => return bad_input(e),
    };
    if let (_, Some(notice)) = mc::threads_for(threads) {
        eprintln!("notice: {notice}");
    }
    let bar = Bar::new();
    match mc::study(&sc, runs, threads, seed, out, plots, &bar) {
        Ok(study) => {
            let figs = (plots && !study.summary.interrupted).then(|| {
                let refs: Vec<&mc::RunPath> = study.paths.iter().collect();
                formation_plot::montecarlo::plot_study(
                    out,
                    &sc,
                    &study.tally,
                    &refs,
                    &study.summary,
                )
            });
            let s = study.summary;
            let mut text = mc::format_summary(&s);
            text += &format!(
                "Wrote {}/runs.csv and {}/summary.json\n",
                out.display(),
                out.display()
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
                Some(Ok(_)) => {
                    text += &format!(
                        "Wrote errors_histogram.svg/.png, paths.svg/.png in {}\n",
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
        Err(e @ mc::MonteCarloError::Io { .. }) => {
            eprintln!("error: {e}");
            eprintln!(
                "The previous outputs in {} were left as they were.",
                out.display()
            );
            ExitCode::from(1)
        }
        Err(e @ mc::MonteCarloError::Threads { .. }) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        Err(e) => bad_input(format_args!("{}: {e}", file.display())),
    }
}

/// `formation bench`: prints the JSON line on stdout and the final formation error on
/// stderr; exit status 2 on bad arguments or a failed run, 1 when stdout cannot be
/// written (quietly for a closed pipe).
pub fn bench(robots: usize, steps: usize, threads: usize) -> std::process::ExitCode {
    match formation_bench::run_bench(robots, steps, threads) {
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
                if r.line.threads != threads {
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
