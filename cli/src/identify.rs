//! `formation identify` (θ from a velocity log) and `formation excite` (a simulated log
//! under a rich excitation). The mathematics is in `robots::identification` and
//! `robots::excitation`.
//!
//! Both commands write their files atomically ([`formation_core::io::AtomicFile`]): a
//! failed write leaves no truncated file and exits with status 1 naming the file. Their
//! standard output is written through [`std::io::Write`] with errors propagated: a
//! closed pipe (`formation identify log.csv --json | head -c1`) ends the command quietly
//! with status 1 ([`stdout_failed`](crate::stdout_failed)).

use clap::Args;
use formation_core::io::{AtomicFile, Num, write_atomic};
use robots::excitation::MAX_NOISE;
use robots::{
    Excitation, IdentifyOptions, RobotFile, Unicycle, VelocityLog, identify, preset, simulate_log,
};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `formation identify`.
#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// Velocity log (CSV with header t,u_ref,w_ref,u,w; more columns are ignored),
    /// sampled at a constant period, commands held between samples.
    pub log: PathBuf,
    /// Filter pole λ [rad/s] of λ/(s+λ).
    #[arg(long, default_value_t = IdentifyOptions::default().lambda)]
    pub lambda: f64,
    /// Fraction of the log (its end) held out for validation, in (0, 0.9].
    #[arg(long, default_value_t = IdentifyOptions::default().holdout)]
    pub holdout: f64,
    /// Write the identified robot as a preset file (RON) loadable in scenarios.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Name of the robot in the written file (default: the log's file stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Print one JSON object on standard output instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `formation excite`.
#[derive(Args, Debug)]
pub struct ExciteArgs {
    /// Robot: a preset name (`formation robots`) or a robot file (RON).
    #[arg(long)]
    pub robot: String,
    /// Duration \[s\].
    #[arg(long)]
    pub duration: f64,
    /// Output log (CSV: t,u_ref,w_ref,u,w,x,y,psi).
    #[arg(long)]
    pub out: PathBuf,
    /// Standard deviations of the measurement noise added to u [m/s] and ω [rad/s],
    /// as `σu,σw`.
    #[arg(long, default_value = "0,0")]
    pub noise: String,
    /// Seed of the noise generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sampling (and command) period \[s\].
    #[arg(long, default_value_t = 0.1)]
    pub period: f64,
}

/// Runs `formation identify`. Exit status 2 on a bad log or a failed identification,
/// 1 when the output cannot be written.
pub fn run_identify(args: &IdentifyArgs) -> ExitCode {
    let log = match VelocityLog::load(&args.log) {
        Ok(l) => l,
        Err(e) => return crate::bad_input(e),
    };
    let opts = IdentifyOptions {
        lambda: args.lambda,
        holdout: args.holdout,
        ..IdentifyOptions::default()
    };
    let id = match identify(&log, &opts) {
        Ok(id) => id,
        Err(e) => return crate::bad_input(format!("{}: {e}", args.log.display())),
    };
    if let Some(out) = &args.out {
        let name = args.name.clone().unwrap_or_else(|| {
            args.log
                .file_stem()
                .map_or("identified".into(), |s| s.to_string_lossy().into_owned())
        });
        let file = RobotFile {
            name,
            description: format!("identified from {}", args.log.display()),
            source: format!(
                "formation identify {} (λ = {} rad/s, T = {} s, {} samples fitted, {} held out)",
                args.log.display(),
                Num(id.lambda),
                Num(id.period),
                id.fit_samples,
                id.validation_samples
            ),
            theta: id.theta,
            std_err: Some(id.std_err),
            poorly_identified: id.poorly_identified.clone(),
            limits: None,
        };
        if let Err(e) = write_atomic(out, file.to_ron().as_bytes()) {
            eprintln!("error: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    let mut stdout = std::io::stdout().lock();
    let printed = if args.json {
        serde_json::to_string(&id)
            .map_err(std::io::Error::other)
            .and_then(|text| writeln!(stdout, "{text}"))
    } else {
        print_report(&mut stdout, &id, &args.log, args.out.as_deref())
    };
    match printed.and_then(|()| stdout.flush()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => crate::stdout_failed(e),
    }
}

fn print_report(
    out: &mut impl Write,
    id: &robots::Identification,
    log: &Path,
    file: Option<&Path>,
) -> std::io::Result<()> {
    let units = ["s", "s", "s·m/rad²", "-", "s/m", "-"];
    writeln!(
        out,
        "Identified model (7) from {} (T = {} s, λ = {} rad/s, {} samples fitted, {} held out):",
        log.display(),
        Num(id.period),
        Num(id.lambda),
        id.fit_samples,
        id.validation_samples
    )?;
    writeln!(
        out,
        "{:<6} {:>14} {:>12} {:<9} note",
        "param", "value", "std err", "unit"
    )?;
    for (i, (name, unit)) in robots::identification::PARAMETER_NAMES
        .iter()
        .zip(units)
        .enumerate()
    {
        let flag = if id.poorly_identified.iter().any(|n| n == name) {
            "poorly identified"
        } else {
            ""
        };
        writeln!(
            out,
            "{name:<6} {:>14.6e} {:>12.3e} {unit:<9} {flag}",
            id.theta[i], id.std_err[i]
        )?;
    }
    writeln!(
        out,
        "residual RMS: u channel {:.3e} m/s, ω channel {:.3e} rad/s; condition number {:.3}",
        id.residual_rms[0], id.residual_rms[1], id.condition_number
    )?;
    writeln!(
        out,
        "validation on the held-out part: RMS error u {:.3e} m/s, ω {:.3e} rad/s",
        id.validation_rms[0], id.validation_rms[1]
    )?;
    if !id.converged {
        writeln!(
            out,
            "Note: the reconstruction stopped after {} passes before converging (pass limit, or the limit of {} integration steps); θ may keep a bias of order (T/τ)².",
            id.refinements,
            robots::identification::MAX_INTEGRATION_STEPS
        )?;
    }
    if !id.poorly_identified.is_empty() {
        writeln!(
            out,
            "Poorly identified: {} (standard error above 10% of the value: too little excitation or too much noise for them).",
            id.poorly_identified.join(", ")
        )?;
    }
    if let Some(o) = file {
        writeln!(out, "Wrote {}", o.display())?;
    }
    Ok(())
}

fn parse_noise(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let shown: String = text.chars().take(60).collect();
    let bad = || {
        format!(
            "--noise {shown:?}: expected two numbers in [0, {}] as σu,σw (m/s, rad/s), e.g. 0.005,0.01",
            Num(MAX_NOISE)
        )
    };
    if parts.len() != 2 {
        return Err(bad());
    }
    let mut out = [0.0; 2];
    for ((o, p), name) in out.iter_mut().zip(&parts).zip(["σu", "σw"]) {
        *o = p.parse::<f64>().map_err(|_| bad())?;
        if !(o.is_finite() && *o >= 0.0) {
            return Err(bad());
        }
        if *o > MAX_NOISE {
            return Err(format!(
                "--noise {shown:?}: {name} = {} is above the limit of {} (MAX_NOISE): the noisy samples would not be finite or not readable as a log",
                Num(*o),
                Num(MAX_NOISE)
            ));
        }
    }
    Ok(out)
}

/// The robot named on the command line: a preset, or a robot file when the name ends in
/// `.ron`. Built with `a = 0.12 m` (the offset does not affect the velocities).
fn robot(name: &str) -> Result<Unicycle, String> {
    if name.ends_with(".ron") {
        let f = RobotFile::load(Path::new(name)).map_err(|e| e.to_string())?;
        Unicycle::new(f.theta(), 0.12, f.limits.unwrap_or_default())
            .map(|r| r.named(f.name.clone()))
            .map_err(|e| format!("{name}: {e}"))
    } else {
        let p = preset(name).ok_or_else(|| {
            format!("--robot {name:?}: unknown preset (`formation robots` lists them; a robot file must end in .ron)")
        })?;
        p.robot(0.12).map_err(|e| e.to_string())
    }
}

/// Runs `formation excite`. Exit status 2 on bad arguments, 1 when the log cannot be
/// written.
pub fn run_excite(args: &ExciteArgs) -> ExitCode {
    let noise = match parse_noise(&args.noise) {
        Ok(n) => n,
        Err(e) => return crate::bad_input(e),
    };
    let r = match robot(&args.robot) {
        Ok(r) => r,
        Err(e) => return crate::bad_input(e),
    };
    use formation_core::{OutputLinearization, StateSpace};
    let exc = Excitation::for_limits(r.limits());
    let log = match simulate_log(&r, &exc, args.period, args.duration, noise, args.seed) {
        Ok(l) => l,
        Err(e) => {
            // name the command-line flag the field comes from
            let flag = match e.field.as_str() {
                "duration" => "--duration",
                "period" => "--period",
                "robot" => "--robot",
                f if f.starts_with("noise") => "--noise",
                f => f,
            };
            return crate::bad_input(format!("invalid {flag} = {}: {}", e.value, e.reason));
        }
    };
    let written = AtomicFile::create(&args.out).and_then(|mut f| {
        log.write_csv(&mut f)?;
        f.commit()
    });
    if let Err(e) = written {
        eprintln!("error: cannot write {}: {e}", args.out.display());
        return ExitCode::from(1);
    }
    let mut out = std::io::stdout().lock();
    let printed = writeln!(
        out,
        "Wrote {} ({} samples at T = {} s) from {} under the multisine excitation (robots::excitation):",
        args.out.display(),
        log.len(),
        Num(args.period),
        r.name()
    )
    .and_then(|()| {
        writeln!(
            out,
            "  u_ref = {:.4} m/s × U_SHAPE(t), w_ref = {:.4} rad/s × W_SHAPE(t); noise σu = {} m/s, σw = {} rad/s, seed {}",
            exc.u_scale,
            exc.w_scale,
            Num(noise[0]),
            Num(noise[1]),
            args.seed
        )
    })
    .and_then(|()| out.flush());
    match printed {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => crate::stdout_failed(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_parsing() {
        assert_eq!(parse_noise("0.005,0.01").unwrap(), [0.005, 0.01]);
        assert_eq!(parse_noise(" 0 , 0 ").unwrap(), [0.0, 0.0]);
        assert_eq!(parse_noise("1000,0").unwrap(), [MAX_NOISE, 0.0]);
        for bad in [
            "0.1", "a,b", "-1,0", "1,2,3", "nan,0", "1e308,0", "0,1001", "inf,0",
        ] {
            assert!(parse_noise(bad).is_err(), "{bad}");
        }
    }
}
