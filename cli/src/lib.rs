//! # formation-cli
//!
//! The `formation` command: argument parsing, printing, the progress bar, signal
//! handling and exit statuses. The work is done by the library crates:
//! `formation-scenario` (scenarios, runs, Monte Carlo, analysis, the control protocol),
//! `formation-plot` (pictures), `formation-bench` (the benchmark kernel) and `robots`
//! (identification). [`commands`] holds one function per command, [`app`] the argument
//! parsing and the program itself: [`main`] (the `formation` binary), [`main_with`] (the
//! same program for a user's own formations and robot models beside the built-in ones).
//!
//! Standard output is written through [`print_out`], so a closed pipe or a full disk
//! behind stdout ends a command with exit status 1 instead of a panic; [`interrupt`] lets
//! SIGINT/SIGTERM stop a run cleanly.
#![warn(missing_docs)]

pub mod app;
pub mod commands;
pub mod identify;

pub use app::{main, main_for, main_for_all, main_with, main_with_filter};

use std::io::Write as _;
use std::process::ExitCode;

/// Bad input (a scenario, log or argument that cannot be used): prints `error: {msg}`
/// on stderr and returns exit status 2, the status every command gives for it.
pub fn bad_input(msg: impl std::fmt::Display) -> std::process::ExitCode {
    eprintln!("error: {msg}");
    std::process::ExitCode::from(2)
}
/// Exit status of a command stopped by SIGINT or SIGTERM (128 + SIGINT, as shells do).
pub const EXIT_INTERRUPTED: u8 = 130;

/// Writes `text` to standard output and flushes it.
///
/// # Errors
/// The exit status to end the command with (1) when standard output cannot be written:
/// quietly for a closed pipe (`formation robots | head -1`), with `error: cannot write
/// to standard output: …` on stderr otherwise (for example a full disk, `> /dev/full`).
pub fn print_out(text: &str) -> Result<(), ExitCode> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(stdout_failed)
}

/// The exit status (1) for a failed write to standard output, reporting it on stderr
/// unless it is a closed pipe (whose reader has gone: nothing to tell).
pub fn stdout_failed(e: std::io::Error) -> ExitCode {
    if e.kind() != std::io::ErrorKind::BrokenPipe {
        eprintln!("error: cannot write to standard output: {e}");
    }
    ExitCode::from(1)
}

/// Installs a panic hook that turns the standard library's "failed printing to stdout"
/// panic (a `println!` on a closed pipe or a full disk) into exit status 1, quietly for a
/// closed pipe: the backstop for printing that does not go through [`print_out`]. Every
/// other panic goes to the previous hook.
pub fn exit_quietly_on_stdout_errors() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if let Some(rest) = msg.strip_prefix("failed printing to stdout") {
            if !rest.contains("Broken pipe") {
                let _ = writeln!(
                    std::io::stderr(),
                    "error: cannot write to standard output{rest}"
                );
            }
            std::process::exit(1);
        }
        previous(info);
    }));
}

/// SIGINT/SIGTERM (and SIGHUP) handling for `run`, `paper` and `montecarlo`.
///
/// [`install`](interrupt::install) sets a handler that raises a flag; the run's recorder
/// checks it at every control period and stops the simulation, which then writes what it
/// has (a consistent partial result marked `"completed": false`) and the command exits
/// with [`EXIT_INTERRUPTED`]. A second signal ends the process at once with that status
/// (the previous outputs are then intact: only a hidden temporary file may remain).
pub mod interrupt {
    pub use formation_scenario::interrupt::{MESSAGE, request, requested, reset};

    /// Installs the handler (once per process; later calls do nothing). A signal that
    /// was ignored when the process started stays ignored (`nohup`, or a background job
    /// of a non-interactive shell, keeps running through SIGHUP or SIGINT).
    ///
    /// # Errors
    /// The handler could not be installed.
    pub fn install() -> Result<(), String> {
        static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
        DONE.get_or_init(|| {
            let ignored: Vec<libc::c_int> = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP]
                .into_iter()
                .filter(|&s| is_ignored(s))
                .collect();
            ctrlc::set_handler(|| {
                if request() {
                    std::process::exit(i32::from(crate::EXIT_INTERRUPTED));
                }
            })
            .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
            for s in ignored {
                // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
                unsafe {
                    libc::signal(s, libc::SIG_IGN);
                }
            }
            Ok(())
        })
        .clone()
    }

    /// Whether `sig`'s disposition is SIG_IGN.
    fn is_ignored(sig: libc::c_int) -> bool {
        // SAFETY: sigaction with a null new action only reads the current one into `old`,
        // a zeroed (valid) sigaction owned here.
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(sig, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
        }
    }
}
