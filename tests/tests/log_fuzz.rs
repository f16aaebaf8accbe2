//! Structure-aware fuzzing of velocity-log parsing and identification: valid logs from
//! the excitation code, mutated the ways real files go wrong (extreme values, NaN,
//! infinities, empty cells, extra and missing cells, swapped, duplicated and deleted
//! rows, times that go back, header changes, truncation, invalid UTF-8, CRLF), then read
//! and identified.
//!
//! Properties: nothing panics; a refused log is an error naming the file and the line
//! (and the field for a value); an accepted log reads back the same after writing, and
//! its identification either is refused or reports only finite numbers.
//!
//! The case budget is [`CASES`] (about 10 s in release); set `LOG_FUZZ_CASES` for a
//! longer run.

use formation_core::OutputLinearization;
use proptest::prelude::*;
use robots::{Excitation, IdentifyOptions, LogError, VelocityLog, identify, preset, simulate_log};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Cases per run in CI.
const CASES: u32 = 1500;

/// A value put into a cell.
fn extreme() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("NaN".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("1e999".to_string()),
        Just("4.9e-324".to_string()),
        Just("0".to_string()),
        Just("-0".to_string()),
        Just(String::new()),
        Just("abc".to_string()),
        Just("0x10".to_string()),
        Just("1,5".to_string()),
        Just("\"0.5\"".to_string()),
        Just("9".repeat(400)),
        Just("1e6".to_string()),
        Just("1000001".to_string()),
        (-1e7f64..1e7).prop_map(|v| v.to_string()),
        (-3.0f64..3.0).prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
    ]
}

/// One change to a log.
#[derive(Debug, Clone)]
enum Mutation {
    /// Replace cell (row, column) — row 0 is the header.
    Cell(usize, usize, String),
    /// Remove a cell of a row.
    DropCell(usize, usize),
    /// Add a cell to a row.
    ExtraCell(usize, String),
    /// Swap two rows.
    Swap(usize, usize),
    /// Repeat a row.
    Duplicate(usize),
    /// Delete a row.
    Delete(usize),
    /// Move a row's time back by a fraction of a period (or many periods).
    TimeBack(usize, f64),
    /// Scale every time (absurd periods).
    ScaleTime(f64),
    /// Make a column constant from a row on (no excitation).
    Constant(usize, usize, String),
    /// Replace the measured velocities by noise (nothing to identify).
    Noise(u64),
    /// Rename, drop, duplicate or reorder header columns; add a BOM.
    Header(u8, usize),
    /// Cut the text after this fraction of its bytes.
    Truncate(f64),
    /// Put a byte that is not UTF-8 at this fraction of the text.
    BadByte(f64, u8),
    /// End lines with CRLF.
    Crlf,
    /// Keep only the first rows.
    Keep(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let row = 0usize..400;
    let col = 0usize..9;
    prop_oneof![
        4 => (row.clone(), col.clone(), extreme()).prop_map(|(r, c, v)| Mutation::Cell(r, c, v)),
        1 => (row.clone(), col.clone()).prop_map(|(r, c)| Mutation::DropCell(r, c)),
        1 => (row.clone(), extreme()).prop_map(|(r, v)| Mutation::ExtraCell(r, v)),
        1 => (row.clone(), row.clone()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        1 => row.clone().prop_map(Mutation::Duplicate),
        1 => row.clone().prop_map(Mutation::Delete),
        1 => (row.clone(), prop_oneof![0.0f64..2.0, 2.0f64..1e4]).prop_map(|(r, f)| Mutation::TimeBack(r, f)),
        1 => prop_oneof![Just(1e-9), Just(1e-5), Just(0.5), Just(1.004), Just(1e3), Just(1e9), Just(-1.0)]
            .prop_map(Mutation::ScaleTime),
        1 => (row.clone(), 1usize..5, extreme()).prop_map(|(r, c, v)| Mutation::Constant(r, c, v)),
        1 => any::<u64>().prop_map(Mutation::Noise),
        1 => (any::<u8>(), col).prop_map(|(k, c)| Mutation::Header(k, c)),
        1 => (0.0f64..1.0).prop_map(Mutation::Truncate),
        1 => (0.0f64..1.0, 0x80u8..=0xff).prop_map(|(f, b)| Mutation::BadByte(f, b)),
        1 => Just(Mutation::Crlf),
        1 => (0usize..60).prop_map(Mutation::Keep),
    ]
}

/// A valid log: the paper's robot (or a fast one) under the excitation.
fn base(robot: usize, duration: f64, noise: f64, seed: u64) -> String {
    let name = ["pioneer3dx-camera", "pioneer3dx-no-laser", "khepera3"][robot];
    let p = preset(name)
        .or_else(|| preset("pioneer3dx-camera"))
        .unwrap();
    let r = p.robot(0.12).unwrap();
    let log = simulate_log(
        &r,
        &Excitation::for_limits(r.limits()),
        0.1,
        duration,
        [noise * 0.005, noise * 0.01],
        seed,
    )
    .unwrap();
    let mut out = Vec::new();
    log.write_csv(&mut out).unwrap();
    String::from_utf8(out).unwrap()
}

fn apply(text: &str, muts: &[Mutation]) -> Vec<u8> {
    let mut rows: Vec<Vec<String>> = text
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let mut crlf = false;
    let mut bytes_muts = Vec::new();
    for m in muts {
        let n = rows.len();
        match m {
            Mutation::Cell(r, c, v) => {
                let row = &mut rows[r % n];
                let k = c % row.len().max(1);
                if let Some(cell) = row.get_mut(k) {
                    *cell = v.clone();
                }
            }
            Mutation::DropCell(r, c) => {
                let row = &mut rows[r % n];
                if !row.is_empty() {
                    let k = c % row.len();
                    row.remove(k);
                }
            }
            Mutation::ExtraCell(r, v) => rows[r % n].push(v.clone()),
            Mutation::Swap(a, b) => rows.swap(a % n, b % n),
            Mutation::Duplicate(r) => {
                let row = rows[r % n].clone();
                rows.insert(r % n, row);
            }
            Mutation::Delete(r) => {
                if n > 1 {
                    rows.remove(r % n);
                }
            }
            Mutation::TimeBack(r, f) => {
                let r = 1 + r % (n.max(2) - 1);
                if let Some(t) = rows
                    .get_mut(r)
                    .and_then(|row| row.get_mut(0))
                    .filter(|t| t.parse::<f64>().is_ok())
                {
                    *t = (t.parse::<f64>().unwrap() - f * 0.1).to_string();
                }
            }
            Mutation::ScaleTime(s) => {
                for row in rows.iter_mut().skip(1) {
                    if let Some(t) = row.get_mut(0)
                        && let Ok(v) = t.parse::<f64>()
                    {
                        *t = (v * s).to_string();
                    }
                }
            }
            Mutation::Constant(from, c, v) => {
                for row in rows.iter_mut().skip(1 + from % n) {
                    if let Some(cell) = row.get_mut(*c) {
                        *cell = v.clone();
                    }
                }
            }
            Mutation::Noise(seed) => {
                let mut s = *seed | 1;
                for row in rows.iter_mut().skip(1) {
                    for cell in row.iter_mut().skip(3).take(2) {
                        s ^= s << 13;
                        s ^= s >> 7;
                        s ^= s << 17;
                        *cell = ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5).to_string();
                    }
                }
            }
            Mutation::Header(k, c) => {
                let h = &mut rows[0];
                let c = c % h.len().max(1);
                match k % 6 {
                    0 if !h.is_empty() => h[c] = format!("{}x", h[c]),
                    1 if !h.is_empty() => {
                        h.remove(c);
                    }
                    2 if !h.is_empty() => {
                        let v = h[c].clone();
                        h.push(v);
                    }
                    3 if h.len() > 1 => {
                        let next = (c + 1) % h.len();
                        h.swap(c, next);
                    }
                    4 if !h.is_empty() => h[0] = format!("\u{feff}{}", h[0]),
                    _ if !h.is_empty() => h[c] = h[c].to_uppercase(),
                    _ => {}
                }
            }
            Mutation::Truncate(_) | Mutation::BadByte(..) => bytes_muts.push(m.clone()),
            Mutation::Crlf => crlf = true,
            Mutation::Keep(k) => rows.truncate(1 + k),
        }
    }
    let end = if crlf { "\r\n" } else { "\n" };
    let mut bytes = rows
        .iter()
        .map(|r| r.join(","))
        .collect::<Vec<_>>()
        .join(end)
        .into_bytes();
    bytes.extend_from_slice(end.as_bytes());
    for m in bytes_muts {
        match m {
            Mutation::Truncate(f) => {
                let at = (f * bytes.len() as f64) as usize;
                bytes.truncate(at);
            }
            Mutation::BadByte(f, b) if !bytes.is_empty() => {
                let at = ((f * bytes.len() as f64) as usize).min(bytes.len() - 1);
                bytes[at] = b;
            }
            _ => {}
        }
    }
    bytes
}

/// The line a message names: `fuzz.csv:LINE:` or `fuzz.csv:LINE:COLUMN:`.
fn named_line(msg: &str) -> Option<u64> {
    let rest = msg.strip_prefix("fuzz.csv:")?;
    let end = rest.find(|c: char| !c.is_ascii_digit())?;
    rest[..end].parse().ok()
}

/// Outcomes so far: refused logs, refused identifications, identified (printed with
/// `--nocapture` at the end of the run).
static OUTCOMES: [AtomicUsize; 3] = [
    AtomicUsize::new(0),
    AtomicUsize::new(0),
    AtomicUsize::new(0),
];

fn count(k: usize) {
    OUTCOMES[k].fetch_add(1, Ordering::Relaxed);
    let total: usize = OUTCOMES.iter().map(|c| c.load(Ordering::Relaxed)).sum();
    if total == cases() as usize {
        eprintln!(
            "log fuzz: {total} cases: {} logs refused, {} identifications refused, {} identified",
            OUTCOMES[0].load(Ordering::Relaxed),
            OUTCOMES[1].load(Ordering::Relaxed),
            OUTCOMES[2].load(Ordering::Relaxed)
        );
    }
}

fn check(bytes: &[u8]) -> Result<(), TestCaseError> {
    let lines = bytes.split(|&b| b == b'\n').count() as u64 + 1;
    match VelocityLog::from_bytes(bytes, "fuzz.csv") {
        Err(e) => {
            let msg = e.to_string();
            let line = named_line(&msg);
            prop_assert!(line.is_some(), "no line in: {msg}");
            let line = line.unwrap();
            prop_assert!(line >= 1 && line <= lines, "line {line} of {lines}: {msg}");
            if let LogError::BadValue { field, .. } | LogError::OutOfRange { field, .. } = &e {
                prop_assert!(*field >= 1, "{msg}");
                prop_assert!(msg.contains(&format!("field {field} (column `")), "{msg}");
            }
            prop_assert!(msg.len() < 400, "a long message: {msg}");
            count(0);
        }
        Ok(log) => {
            prop_assert!(log.validate("again").is_ok());
            let mut again = Vec::new();
            log.write_csv(&mut again).unwrap();
            let back = VelocityLog::from_bytes(&again, "back.csv");
            prop_assert!(
                matches!(&back, Ok(b) if b == &log),
                "does not read back the same"
            );
            match identify(&log, &IdentifyOptions::default()) {
                Ok(id) => {
                    let mut v = id.theta.to_vec();
                    v.extend(id.std_err);
                    v.extend(id.residual_rms);
                    v.extend(id.validation_rms);
                    v.extend([id.condition_number, id.lambda, id.period]);
                    prop_assert!(v.iter().all(|x| x.is_finite()), "{id:?}");
                    prop_assert!(id.theta[0] > 0.0 && id.theta[1] > 0.0);
                    let json = serde_json::to_string(&id).unwrap();
                    prop_assert!(!json.contains("null"), "{json}");
                    count(2);
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(!msg.is_empty());
                    prop_assert!(
                        !matches!(e, robots::IdentifyError::BadLog(_)),
                        "a log read from a file failed validate: {msg}"
                    );
                    count(1);
                }
            }
        }
    }
    Ok(())
}

fn cases() -> u32 {
    std::env::var("LOG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CASES)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_logs_are_refused_clearly_or_identified_finitely(
        robot in 0usize..3,
        duration in prop_oneof![Just(6.0), Just(12.0), 20.0f64..40.0],
        noise in prop_oneof![Just(0.0), Just(1.0), 0.0f64..50.0],
        seed in 0u64..1000,
        muts in prop::collection::vec(mutation(), 0..4),
    ) {
        let text = base(robot, duration, noise, seed);
        let bytes = apply(&text, &muts);
        check(&bytes)?;
    }
}

#[test]
fn unmutated_logs_identify() {
    for robot in 0..3 {
        let noise = if robot == 2 { 0.0 } else { 1.0 };
        let text = base(robot, 60.0, noise, 1);
        let log = VelocityLog::from_bytes(text.as_bytes(), "fuzz.csv").unwrap();
        identify(&log, &IdentifyOptions::default()).unwrap();
    }
}
