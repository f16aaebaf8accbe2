//! A structure-aware fuzz target for the scenario loader.
//!
//! It mutates the VALID scenarios of `scenarios/` (not random text, which rarely gets
//! past the first token): numeric literals replaced by extreme values (0, -0.0, 1e-300,
//! 1e308, 1e26, huge integers, NaN, inf), lines deleted or duplicated, top-level fields
//! dropped or duplicated, enum variants swapped, the text truncated. The property:
//! loading never panics and never hangs; a rejected file gets an error that names the
//! file and a field or a line:column, with numbers printed sensibly (no 309-digit
//! decimals); an accepted file passes validation again, stays within the documented
//! limits (`MAX_PERIODS`, `MAX_STEPS`), builds, and runs its first control periods
//! (to an outcome or a clean error).
//!
//! The case budget is [`CASES`] (20 000 cases, about 4 s in release on one core; the
//! tally printed with `--nocapture` also counts the few seed checks of the other test);
//! set `SCENARIO_FUZZ_CASES` for a longer run (not `PROPTEST_CASES`, which CI sets low for the ordinary property tests) (200 000 cases take about 40 s).

use formation_core::NoObserver;
use formation_core::simulation::{MAX_PERIODS, MAX_STEPS};
use formation_scenario::Scenario;
use formation_scenario::scenario::ScenarioError;
use proptest::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Cases per run unless `SCENARIO_FUZZ_CASES` says otherwise.
const CASES: u32 = 20_000;

fn cases() -> u32 {
    std::env::var("SCENARIO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CASES)
}

/// The seeds: every scenario of `scenarios/` whose formation is built in.
const SEEDS: [&str; 8] = [
    include_str!("../../scenarios/paper.ron"),
    include_str!("../../scenarios/paper-uncertain.ron"),
    include_str!("../../scenarios/centroid6_spread.ron"),
    include_str!("../../scenarios/chain5_circle.ron"),
    include_str!("../../scenarios/fast-dynamic.ron"),
    include_str!("../../scenarios/fast-kinematic.ron"),
    include_str!("../../scenarios/mixed.ron"),
    include_str!("../../scenarios/wedge4_lemniscate.ron"),
];

/// Values a numeric literal is replaced with, spelled as RON reads them.
const EXTREMES: [&str; 24] = [
    "0",
    "0.0",
    "-0.0",
    "-1.0",
    "-1",
    "1e-300",
    "-1e-300",
    "5e-324",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e26",
    "1e7",
    "1e-9",
    "0.5",
    "3",
    "18446744073709551615",
    "4294967296",
    "99999999999999999999999",
    "NaN",
    "inf",
    "-inf",
    "100001",
    "2",
];

/// Enum variants that can stand for each other (swapping one for another of its family).
const FAMILIES: [&[&str]; 11] = [
    &["Sampled", "Continuous"],
    &["Dynamic", "Kinematic"],
    &["Diagonal", "Full"],
    &["PerComponent", "Path"],
    &["ConstantRate", "Sinusoid", "SmoothStep", "Sum"],
    &["Line", "Circle", "Lemniscate", "Waypoints"],
    &["Unicycle", "Omnidirectional", "KinematicUnicycle"],
    &["Off", "Constant", "Random"],
    &["Some", "None"],
    &["true", "false"],
    &[
        "PaperPair",
        "Chain",
        "CentroidAndSpread",
        "LeaderDistanceAngle",
    ],
];

/// One mutation; indices are taken modulo what the text has.
#[derive(Debug, Clone)]
enum Op {
    /// Replace the i-th numeric literal by `EXTREMES[v]`.
    Number(usize, usize),
    /// Delete line i.
    DeleteLine(usize),
    /// Duplicate line i.
    DuplicateLine(usize),
    /// Drop the i-th top-level field (with its continuation lines).
    DropField(usize),
    /// Duplicate the i-th top-level field.
    DuplicateField(usize),
    /// Replace the i-th known variant by the j-th of its family.
    Variant(usize, usize),
    /// Keep the first `per_mille / 1000` of the text.
    Truncate(u16),
    /// Insert `OPTIONAL[i]` as a top-level field.
    Insert(usize),
    /// Replace the i-th `Diagonal([..])` gain by the `Full` matrix with the same
    /// diagonal, row `row` then shortened (`change < 0`) or lengthened.
    FullGain(usize, usize, i8),
}

/// Optional top-level fields a mutation may add (later mutations may change their numbers).
const OPTIONAL: [&str; 10] = [
    "    uncertainty: Some((delay: 1)),",
    "    uncertainty: Some((seed: 3, noise: (position: 0.01, heading: 0.01), delay: 2)),",
    "    uncertainty: Some((disturbance: (du: Sinusoid(amplitude: 0.1, omega: 1.0), slip_lateral: Random(bound: 0.01, hold: 0.5)))),",
    "    uncertainty: Some((plant: Some(Relative([0.1, -0.1, 0.0, 0.0, 0.0, 0.0])))),",
    "    montecarlo: Some((initial_position: 0.1, initial_heading: 0.1, theta_relative: 0.5, disturbance_scale: 0.5)),",
    "    controller: Kinematic,",
    "    limits: Some((u_max: 0.5, w_max: 0.5, du_max: Some(0.3), dw_max: Some(1.0))),",
    "    control_mode: Continuous,",
    "    saturate: false,",
    "    bounds: Some((length: 0.1, angle: 0.1)),",
];

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        10 => (any::<usize>(), 0..EXTREMES.len()).prop_map(|(i, v)| Op::Number(i, v)),
        1 => any::<usize>().prop_map(Op::DeleteLine),
        1 => any::<usize>().prop_map(Op::DuplicateLine),
        1 => any::<usize>().prop_map(Op::DropField),
        1 => any::<usize>().prop_map(Op::DuplicateField),
        2 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| Op::Variant(i, j)),
        1 => (0u16..1000).prop_map(Op::Truncate),
        2 => (0..OPTIONAL.len()).prop_map(Op::Insert),
        1 => (any::<usize>(), any::<usize>(), -3i8..3).prop_map(|(i, r, c)| Op::FullGain(i, r, c)),
    ]
}

/// Byte ranges of numeric literals (outside comments and strings).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut in_str, mut in_comment) = (0, false, false);
    while i < b.len() {
        let c = b[i];
        if in_comment {
            in_comment = c != b'\n';
        } else if in_str {
            in_str = c != b'"';
        } else if c == b'"' {
            in_str = true;
        } else if c == b'/' && b.get(i + 1) == Some(&b'/') {
            in_comment = true;
        } else if (c.is_ascii_digit()
            || (c == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit)))
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            let start = i;
            i += 1;
            while i < b.len()
                && (b[i].is_ascii_digit()
                    || matches!(b[i], b'.' | b'e' | b'E' | b'_')
                    || (matches!(b[i], b'+' | b'-') && matches!(b[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((start, i));
            continue;
        }
        i += 1;
    }
    out
}

/// Byte ranges of identifiers that are known variants, with their family.
fn variants(text: &str) -> Vec<(usize, usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_alphabetic() && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
            let s = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            let word = &text[s..i];
            if let Some(f) = FAMILIES.iter().position(|f| f.contains(&word)) {
                out.push((s, i, f));
            }
            continue;
        }
        i += 1;
    }
    out
}

/// Top-level fields: (first line, one past the last line) of each `    name: ...`.
fn fields(lines: &[String]) -> Vec<(usize, usize)> {
    let top = |l: &str| {
        l.starts_with("    ")
            && !l.starts_with("     ")
            && l.trim_start().split(':').next().is_some_and(|n| {
                !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            })
            && l.contains(':')
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if top(&lines[i]) {
            let mut j = i + 1;
            while j < lines.len() && !top(&lines[j]) && lines[j].starts_with("     ") {
                j += 1;
            }
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

fn apply(text: &str, op: &Op) -> String {
    let lines = || text.lines().map(str::to_string).collect::<Vec<_>>();
    match *op {
        Op::Number(i, v) => {
            let n = numbers(text);
            if n.is_empty() {
                return text.to_string();
            }
            let (s, e) = n[i % n.len()];
            format!("{}{}{}", &text[..s], EXTREMES[v], &text[e..])
        }
        Op::Variant(i, j) => {
            let v = variants(text);
            if v.is_empty() {
                return text.to_string();
            }
            let (s, e, f) = v[i % v.len()];
            let fam = FAMILIES[f];
            format!("{}{}{}", &text[..s], fam[j % fam.len()], &text[e..])
        }
        Op::DeleteLine(i) | Op::DuplicateLine(i) => {
            let mut l = lines();
            if l.is_empty() {
                return String::new();
            }
            let k = i % l.len();
            if matches!(op, Op::DeleteLine(_)) {
                l.remove(k);
            } else {
                let dup = l[k].clone();
                l.insert(k, dup);
            }
            l.join("\n")
        }
        Op::DropField(i) | Op::DuplicateField(i) => {
            let mut l = lines();
            let f = fields(&l);
            if f.is_empty() {
                return text.to_string();
            }
            let (s, e) = f[i % f.len()];
            if matches!(op, Op::DropField(_)) {
                l.drain(s..e);
            } else {
                let block: Vec<String> = l[s..e].to_vec();
                for (k, line) in block.into_iter().enumerate() {
                    l.insert(e + k, line);
                }
            }
            l.join("\n")
        }
        Op::Insert(i) => {
            let mut l = lines();
            let close = l
                .iter()
                .rposition(|x| x.starts_with(')'))
                .unwrap_or(l.len());
            l.insert(close, OPTIONAL[i].to_string());
            l.join("\n")
        }
        Op::FullGain(i, row, change) => {
            let starts: Vec<usize> = text.match_indices("Diagonal([").map(|(k, _)| k).collect();
            if starts.is_empty() {
                return text.to_string();
            }
            let s = starts[i % starts.len()];
            let Some(len) = text[s..].find("])") else {
                return text.to_string();
            };
            let diag: Vec<&str> = text[s + 10..s + len].split(',').map(str::trim).collect();
            let m = diag.len();
            let r = row % m;
            let rows: Vec<String> = (0..m)
                .map(|a| {
                    let width = if a == r {
                        (m as i64 + change as i64).max(0) as usize
                    } else {
                        m
                    };
                    let row: Vec<&str> = (0..width)
                        .map(|b| if a == b { diag[a] } else { "0" })
                        .collect();
                    format!("[{}]", row.join(", "))
                })
                .collect();
            format!(
                "{}Full([{}]){}",
                &text[..s],
                rows.join(", "),
                &text[s + len + 2..]
            )
        }
        Op::Truncate(per_mille) => {
            let mut cut = text.len() * per_mille as usize / 1000;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text[..cut].to_string()
        }
    }
}

/// The longest run of decimal digits in `s` (a 309-digit number would show here).
fn longest_digit_run(s: &str) -> usize {
    s.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

fn scenarios_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios"))
}

/// The property for one mutated text.
fn check(text: &str) -> Result<(), TestCaseError> {
    let start = Instant::now();
    match Scenario::from_ron_in(text, "fuzz.ron", Some(scenarios_dir())) {
        Err(e) => {
            let msg = e.to_string();
            match &e {
                ScenarioError::Syntax { line, col, .. } => {
                    TALLY.syntax.fetch_add(1, Ordering::Relaxed);
                    prop_assert!(*line >= 1 && *col >= 1, "{msg}");
                    prop_assert!(
                        msg.starts_with(&format!("fuzz.ron:{line}:{col}: ")),
                        "{msg}"
                    );
                }
                ScenarioError::Invalid { source, .. } => {
                    TALLY.invalid.fetch_add(1, Ordering::Relaxed);
                    prop_assert!(!source.field.is_empty(), "{msg}");
                    prop_assert!(msg.starts_with("fuzz.ron: invalid "), "{msg}");
                }
                ScenarioError::Io { .. } => prop_assert!(false, "no file is read: {msg}"),
                other => prop_assert!(false, "an error kind the fuzzer does not know: {other}"),
            }
            // 20 digits: the largest integer kept as written (u64::MAX)
            prop_assert!(longest_digit_run(&msg) <= 20, "{msg}");
        }
        Ok(sc) => {
            TALLY.accepted.fetch_add(1, Ordering::Relaxed);
            prop_assert!(sc.validate().is_ok());
            let cfg = sc.sim_config();
            let k = cfg.substeps().expect("validated timing") as u64;
            let n = cfg.periods() as u64;
            prop_assert!((1..=MAX_PERIODS).contains(&n));
            prop_assert!(n * k <= MAX_STEPS);
            prop_assert!(
                ((n as f64) * sc.control_period - sc.duration).abs() <= 1e-6 * sc.duration,
                "the run is the duration"
            );
            let built = sc.build();
            prop_assert!(
                built.is_ok(),
                "a validated scenario builds: {:?}",
                built.err()
            );
            // run the first control periods, if they are cheap enough
            if k <= 5_000 {
                let mut short = sc.clone();
                short.duration = n.min(3) as f64 * sc.control_period;
                short.settle_time = 0.0;
                let (mut sim, x0) = short.build().expect("a shorter copy builds");
                TALLY.ran.fetch_add(1, Ordering::Relaxed);
                if let Err(e) = sim.run(&x0, &mut NoObserver) {
                    let msg = e.to_string();
                    prop_assert!(!msg.is_empty());
                    prop_assert!(longest_digit_run(&msg) <= 20, "{msg}");
                }
            }
        }
    }
    prop_assert!(
        start.elapsed() < Duration::from_secs(10),
        "one case took {:?}",
        start.elapsed()
    );
    Ok(())
}

/// How the cases ended, for the report printed at the end.
#[derive(Debug, Default)]
struct Tally {
    syntax: AtomicUsize,
    invalid: AtomicUsize,
    accepted: AtomicUsize,
    ran: AtomicUsize,
}

static TALLY: Tally = Tally {
    syntax: AtomicUsize::new(0),
    invalid: AtomicUsize::new(0),
    accepted: AtomicUsize::new(0),
    ran: AtomicUsize::new(0),
};

#[test]
fn mutated_valid_scenarios_load_or_fail_cleanly() {
    let config = ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let strategy = (0..SEEDS.len(), prop::collection::vec(op(), 1..5));
    let start = Instant::now();
    runner
        .run(&strategy, |(seed, ops)| {
            let mut text = SEEDS[seed].to_string();
            for o in &ops {
                text = apply(&text, o);
            }
            check(&text)
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let n = |a: &AtomicUsize| a.load(Ordering::Relaxed);
    eprintln!(
        "scenario fuzz: {} cases in {:.1} s: {} syntax errors, {} invalid values, {} accepted ({} run for their first periods)",
        cases(),
        start.elapsed().as_secs_f64(),
        n(&TALLY.syntax),
        n(&TALLY.invalid),
        n(&TALLY.accepted),
        n(&TALLY.ran),
    );
    // the mutations must reach past the parser: values, not only syntax
    assert!(n(&TALLY.invalid) > 0 && n(&TALLY.accepted) > 0 || cases() < 100);
}

#[test]
fn seeds_are_valid_and_mutations_change_them() {
    for s in SEEDS {
        check(s).unwrap();
        assert!(numbers(s).len() > 10);
        assert!(fields(&s.lines().map(str::to_string).collect::<Vec<_>>()).len() > 8);
        assert!(!variants(s).is_empty());
        assert_ne!(apply(s, &Op::Number(0, 9)), s);
    }
    let t = apply("    dt: 0.001,\n", &Op::Number(0, 19));
    assert_eq!(t, "    dt: NaN,\n");
    let t = apply("k1: Diagonal([1, 2]),", &Op::FullGain(0, 1, -2));
    assert_eq!(t, "k1: Full([[1, 0], []]),");
    let t = apply("k1: Diagonal([1, 2]),", &Op::FullGain(0, 0, 0));
    assert_eq!(t, "k1: Full([[1, 0], [0, 2]]),");
    // a Full gain built from a seed's diagonal loads
    let full = apply(SEEDS[0], &Op::FullGain(0, 0, 0));
    assert!(full.contains("k1: Full(["), "{full}");
    check(&full).unwrap();
    assert!(Scenario::from_ron(&full, "f.ron").is_ok());
    let inserted = apply(SEEDS[0], &Op::Insert(1));
    assert!(Scenario::from_ron(&inserted, "f.ron").is_ok(), "{inserted}");
}
