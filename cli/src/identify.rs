//! `formation identify` (θ from a velocity log) and `formation excite` (a simulated log
//! under a rich excitation). The mathematics is in `robots::identification` and
//! `robots::excitation`.

use clap::Args;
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
                id.lambda,
                id.period,
                id.fit_samples,
                id.validation_samples
            ),
            theta: id.theta,
            std_err: Some(id.std_err),
            poorly_identified: id.poorly_identified.clone(),
            limits: None,
        };
        if let Err(e) = std::fs::write(out, file.to_ron()) {
            eprintln!("error: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    if args.json {
        let text = serde_json::to_string(&id).expect("the report always serializes");
        println!("{text}");
    } else {
        print_report(&id, &args.log, args.out.as_deref());
    }
    ExitCode::SUCCESS
}

fn print_report(id: &robots::Identification, log: &Path, out: Option<&Path>) {
    let units = ["s", "s", "s·m/rad²", "-", "s/m", "-"];
    println!(
        "Identified model (7) from {} (T = {} s, λ = {} rad/s, {} samples fitted, {} held out):",
        log.display(),
        id.period,
        id.lambda,
        id.fit_samples,
        id.validation_samples
    );
    println!(
        "{:<6} {:>14} {:>12} {:<9} note",
        "param", "value", "std err", "unit"
    );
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
        println!(
            "{name:<6} {:>14.6e} {:>12.3e} {unit:<9} {flag}",
            id.theta[i], id.std_err[i]
        );
    }
    println!(
        "residual RMS: u channel {:.3e} m/s, ω channel {:.3e} rad/s; condition number {:.3}",
        id.residual_rms[0], id.residual_rms[1], id.condition_number
    );
    println!(
        "validation on the held-out part: RMS error u {:.3e} m/s, ω {:.3e} rad/s",
        id.validation_rms[0], id.validation_rms[1]
    );
    if !id.poorly_identified.is_empty() {
        println!(
            "Poorly identified: {} (standard error above 10% of the value: too little excitation or too much noise for them).",
            id.poorly_identified.join(", ")
        );
    }
    if let Some(o) = out {
        println!("Wrote {}", o.display());
    }
}

fn parse_noise(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let bad = || {
        format!("--noise {text:?}: expected two numbers ≥ 0 as σu,σw (m/s, rad/s), e.g. 0.005,0.01")
    };
    if parts.len() != 2 {
        return Err(bad());
    }
    let mut out = [0.0; 2];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p.parse::<f64>().map_err(|_| bad())?;
        if !(o.is_finite() && *o >= 0.0) {
            return Err(bad());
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
    use formation_core::RobotModel;
    let exc = Excitation::for_limits(r.limits());
    let log = match simulate_log(&r, &exc, args.period, args.duration, noise, args.seed) {
        Ok(l) => l,
        Err(e) => return crate::bad_input(e),
    };
    let written = std::fs::File::create(&args.out).and_then(|f| {
        let mut w = std::io::BufWriter::new(f);
        log.write_csv(&mut w)?;
        w.flush()
    });
    if let Err(e) = written {
        eprintln!("error: cannot write {}: {e}", args.out.display());
        return ExitCode::from(1);
    }
    println!(
        "Wrote {} ({} samples at T = {} s) from {} under the multisine excitation (robots::excitation):",
        args.out.display(),
        log.len(),
        args.period,
        r.name()
    );
    println!(
        "  u_ref = {:.4} m/s × U_SHAPE(t), w_ref = {:.4} rad/s × W_SHAPE(t); noise σu = {} m/s, σw = {} rad/s, seed {}",
        exc.u_scale, exc.w_scale, noise[0], noise[1], args.seed
    );
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_parsing() {
        assert_eq!(parse_noise("0.005,0.01").unwrap(), [0.005, 0.01]);
        assert_eq!(parse_noise(" 0 , 0 ").unwrap(), [0.0, 0.0]);
        for bad in ["0.1", "a,b", "-1,0", "1,2,3", "nan,0"] {
            assert!(parse_noise(bad).is_err(), "{bad}");
        }
    }
}
