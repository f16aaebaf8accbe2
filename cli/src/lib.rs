//! # formation-cli
//!
//! The library behind the `formation` command: scenario files ([`scenario`]) and runs
//! with their outputs ([`run`]), their pictures ([`plot`]), the control loop for
//! real robots over JSON lines ([`control`]), and identification from logs ([`identify`]).
//!
//! Every output file is written under a temporary name and renamed into place when
//! complete (`formation_core::io::AtomicFile`); standard output is written through
//! [`print_out`], so a closed pipe or a full disk behind stdout ends a command with exit
//! status 1 instead of a panic; [`interrupt`] lets SIGINT/SIGTERM stop a run cleanly.
#![warn(missing_docs)]

pub mod analyze;
pub mod bench;
pub mod control;
pub mod identify;
pub mod montecarlo;
pub mod plot;
pub mod run;
pub mod scenario;

pub use run::{RunError, RunReport, Summary, run_scenario};

use std::io::Write as _;
use std::process::ExitCode;

/// Bad input (a scenario, log or argument that cannot be used): prints `error: {msg}`
/// on stderr and returns exit status 2, the status every command gives for it.
pub fn bad_input(msg: impl std::fmt::Display) -> std::process::ExitCode {
    eprintln!("error: {msg}");
    std::process::ExitCode::from(2)
}
pub use scenario::{Scenario, ScenarioError};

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
    use std::sync::atomic::{AtomicBool, Ordering};

    static REQUESTED: AtomicBool = AtomicBool::new(false);

    /// The message of a run stopped by a signal.
    pub const MESSAGE: &str = "interrupted by a signal (SIGINT or SIGTERM)";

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
                if REQUESTED.swap(true, Ordering::SeqCst) {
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

    /// Whether a stop was requested (by a signal or [`request`]).
    pub fn requested() -> bool {
        REQUESTED.load(Ordering::SeqCst)
    }

    /// Requests a stop, as a signal would (for callers embedding the library).
    pub fn request() {
        REQUESTED.store(true, Ordering::SeqCst);
    }

    /// Clears a request.
    pub fn reset() {
        REQUESTED.store(false, Ordering::SeqCst);
    }
}
