//! Velocity logs, identification and excitation through the library's public API, under
//! input no experiment produces: every case is a clear error (naming the line and the
//! field where there is one), never a panic, and never a non-finite number reported or
//! written.

use formation_core::OutputLinearization;
use robots::identification::simulate_rms;
use robots::log::{MAX_ABS_VALUE, MAX_PERIOD, MAX_SAMPLES, MIN_PERIOD};
use robots::{
    Excitation, IdentifyError, IdentifyOptions, LogError, VelocityLog, identify, preset,
    simulate_log,
};

fn paper_log(duration: f64) -> VelocityLog {
    let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
    simulate_log(
        &r,
        &Excitation::for_limits(r.limits()),
        0.1,
        duration,
        [0.005, 0.01],
        3,
    )
    .unwrap()
}

fn rows(n: usize, period: f64, u: &str) -> String {
    let mut s = String::from("t,u_ref,w_ref,u,w\n");
    for k in 0..n {
        s.push_str(&format!("{:e},0.1,0.2,{u},0.1\n", k as f64 * period));
    }
    s
}

#[test]
fn values_no_robot_reaches_are_refused_with_line_and_field() {
    // 1e300 passed the old reader and made the regression overflow
    let text = rows(60, 0.1, "0.05").replacen(",0.05,0.1\n", ",1e300,0.1\n", 3);
    let e = VelocityLog::from_csv(text.as_bytes(), "big.csv").unwrap_err();
    assert!(
        matches!(
            e,
            LogError::OutOfRange {
                line: 2,
                field: 4,
                column: "u",
                ..
            }
        ),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.starts_with("big.csv:2: field 4 (column `u`): 1e300"),
        "{msg}"
    );
    let limit = formation_core::io::Num(MAX_ABS_VALUE).to_string();
    assert!(msg.contains(&format!("±{limit} m/s")), "{msg}");
    // times beyond ±1e9 s
    let text = rows(60, 0.1, "0.05").replacen("\n0e0,", "\n-1e300,", 1);
    let e = VelocityLog::from_csv(text.as_bytes(), "t.csv").unwrap_err();
    assert!(matches!(e, LogError::OutOfRange { column: "t", .. }), "{e}");
}

#[test]
fn absurd_sampling_periods_are_refused() {
    for period in [1e-9, 1e3] {
        let e = VelocityLog::from_csv(rows(60, period, "0.05").as_bytes(), "p.csv").unwrap_err();
        assert!(
            matches!(e, LogError::PeriodOutOfRange { line: 3, .. }),
            "{period}: {e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("[{MIN_PERIOD:e}, {MAX_PERIOD}] s")),
            "{msg}"
        );
    }
}

#[test]
fn duplicated_rows_and_invalid_bytes_name_their_place() {
    let mut text = rows(60, 0.1, "0.05");
    let dup = text.lines().nth(5).unwrap().to_string();
    text = text.replacen(&dup, &format!("{dup}\n{dup}"), 1);
    let e = VelocityLog::from_csv(text.as_bytes(), "d.csv").unwrap_err();
    assert!(
        matches!(e, LogError::TimeNotIncreasing { line: 7, .. }),
        "{e}"
    );
    let mut bytes = rows(60, 0.1, "0.05").into_bytes();
    let second = bytes.iter().position(|&b| b == b'\n').unwrap() + 1;
    bytes[second + 2] = 0xC0; // "0e0,0.1…": third character of line 2
    let e = VelocityLog::from_bytes(&bytes, "b.csv").unwrap_err();
    assert!(
        matches!(
            e,
            LogError::NotUtf8 {
                line: 2,
                column: 3,
                byte: 0xC0,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn too_many_samples_are_refused_as_soon_as_the_limit_is_passed() {
    let mut text = String::with_capacity(30 * (MAX_SAMPLES + 1));
    text.push_str("t,u_ref,w_ref,u,w\n");
    for k in 0..=MAX_SAMPLES {
        text.push_str(&format!("{k},0,0,0,0\n"));
    }
    let e = VelocityLog::from_csv(text.as_bytes(), "long.csv").unwrap_err();
    assert!(
        matches!(e, LogError::TooManySamples { line, limit: MAX_SAMPLES, .. } if line == MAX_SAMPLES as u64 + 2),
        "{e}"
    );
}

#[test]
fn identify_checks_a_log_built_in_memory() {
    let good = paper_log(40.0);
    // ragged columns: an index panic in the old code
    let mut ragged = good.clone();
    ragged.u.truncate(100);
    let e = identify(&ragged, &IdentifyOptions::default()).unwrap_err();
    assert!(
        matches!(&e, IdentifyError::BadLog(m) if m.contains("column `u` has 100 values")),
        "{e}"
    );
    // NaN and infinity inside
    for bad in [f64::NAN, f64::INFINITY, 1e300] {
        let mut log = good.clone();
        log.w[17] = bad;
        let e = identify(&log, &IdentifyOptions::default()).unwrap_err();
        assert!(
            matches!(&e, IdentifyError::BadLog(m) if m.starts_with("log:19: field 5 (column `w`)")),
            "{bad}: {e}"
        );
    }
    // time running backwards
    let mut log = good.clone();
    log.t.swap(30, 31);
    let e = identify(&log, &IdentifyOptions::default()).unwrap_err();
    assert!(
        matches!(&e, IdentifyError::BadLog(m) if m.contains("log:33")),
        "{e}"
    );
    // and the simulation helper on an index past the end
    let r = simulate_rms(
        &good,
        &preset("pioneer3dx-camera").unwrap().theta.0,
        good.len() + 5,
    );
    assert!(r.iter().all(|v| v.is_nan()));
}

#[test]
fn identify_options_have_limits() {
    let log = paper_log(40.0);
    for o in [
        IdentifyOptions {
            lambda: 1e300,
            ..Default::default()
        },
        IdentifyOptions {
            lambda: 1e-300,
            ..Default::default()
        },
        IdentifyOptions {
            max_refinements: usize::MAX,
            ..Default::default()
        },
    ] {
        let e = identify(&log, &o).unwrap_err();
        assert!(matches!(e, IdentifyError::Option { .. }), "{e}");
        assert!(e.to_string().len() < 200, "{e}");
    }
}

/// Every number an identification reports, for the finiteness checks.
fn numbers(id: &robots::Identification) -> Vec<f64> {
    let mut v = id.theta.to_vec();
    v.extend(id.std_err);
    v.extend(id.residual_rms);
    v.extend(id.validation_rms);
    v.extend([id.condition_number, id.lambda, id.period]);
    v
}

#[test]
fn identification_of_noise_is_refused_or_finite() {
    // commands and velocities unrelated: nothing to identify
    let mut refused = 0;
    for seed in 0..30u64 {
        let mut log = paper_log(40.0);
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut g = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for k in 0..log.len() {
            log.u[k] = g();
            log.w[k] = g();
            log.u_ref[k] = g();
            log.w_ref[k] = g();
        }
        match identify(&log, &IdentifyOptions::default()) {
            Ok(id) => assert!(
                numbers(&id).iter().all(|v| v.is_finite()),
                "seed {seed}: {id:?}"
            ),
            Err(e) => {
                refused += 1;
                assert!(!e.to_string().contains("NaN,"), "{e}");
            }
        }
    }
    assert!(refused >= 27, "only {refused} of 30 refused");
}

#[test]
fn a_good_log_still_identifies_with_finite_numbers() {
    let id = identify(&paper_log(120.0), &IdentifyOptions::default()).unwrap();
    assert!(numbers(&id).iter().all(|v| v.is_finite()));
    assert!(id.converged);
}

#[test]
fn excitation_never_produces_a_non_finite_or_unreadable_log() {
    let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
    let e = Excitation::for_limits(r.limits());
    // noise that overflows the samples (the old code wrote -inf into the log)
    for noise in [[1e308, 0.0], [0.0, 1e200], [1e4, 0.0]] {
        let err = simulate_log(&r, &e, 0.1, 30.0, noise, 1).unwrap_err();
        assert!(err.field.starts_with("noise"), "{err}");
        assert!(err.to_string().contains("limit"), "{err}");
    }
    // sample counts and periods out of range: errors before any allocation
    for (period, duration) in [(0.1, 1e9), (1e-300, 10.0), (1e300, 10.0), (0.1, 1e300)] {
        let err = simulate_log(&r, &e, period, duration, [0.0; 2], 1).unwrap_err();
        assert!(
            err.field == "duration" || err.field == "period",
            "{period}, {duration}: {err}"
        );
    }
    // the largest noise allowed still gives a log that reads back
    let log = simulate_log(&r, &e, 0.1, 30.0, [robots::excitation::MAX_NOISE; 2], 1).unwrap();
    let mut buf = Vec::new();
    log.write_csv(&mut buf).unwrap();
    VelocityLog::from_csv(buf.as_slice(), "max-noise.csv").unwrap();
}

#[test]
fn write_csv_refuses_non_finite_values_and_ragged_columns() {
    let mut log = paper_log(10.0);
    log.u[3] = f64::NEG_INFINITY;
    let mut buf = Vec::new();
    let e = log.write_csv(&mut buf).unwrap_err();
    assert!(e.to_string().contains("-inf at sample 4"), "{e}");
    assert!(buf.is_empty(), "nothing written");
    let mut log = paper_log(10.0);
    log.extra[0].1.pop();
    let e = log.write_csv(&mut Vec::new()).unwrap_err();
    assert!(e.to_string().contains("column `x`"), "{e}");
}

#[test]
fn a_log_that_ends_at_rest_without_noise_still_identifies() {
    // the paper's robot under the excitation, then at rest for the whole hold-out
    let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
    let mut log = simulate_log(
        &r,
        &Excitation::for_limits(r.limits()),
        0.1,
        90.0,
        [0.0; 2],
        1,
    )
    .unwrap();
    let th = r.theta().0;
    let (mut u, mut w) = (*log.u.last().unwrap(), *log.w.last().unwrap());
    let t0 = *log.t.last().unwrap();
    for k in 1..=400 {
        // zero commands: (7) decays to rest; integrate finely
        for _ in 0..1000 {
            let (du, dw) = robots::identification::velocity_rates(&th, u, w, 0.0, 0.0);
            u += 1e-4 * du;
            w += 1e-4 * dw;
        }
        log.t.push(t0 + k as f64 * 0.1);
        log.u_ref.push(0.0);
        log.w_ref.push(0.0);
        log.u.push(u);
        log.w.push(w);
    }
    log.extra.clear();
    let id = identify(&log, &IdentifyOptions::default()).unwrap();
    assert!(numbers(&id).iter().all(|v| v.is_finite()));
}
