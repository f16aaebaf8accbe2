//! `formation bench --generic` against the fused kernel, through the binary: the same
//! JSON line shape with `"path"`, and the same final formation error.

mod common;

use common::{assert_ok, bin};

/// The JSON line (stdout) and the four final errors (stderr) of one `formation bench`.
fn bench(generic: bool) -> (serde_json::Value, [f64; 4]) {
    let mut cmd = bin();
    cmd.args(["bench", "--robots", "20", "--steps", "1500"]);
    if generic {
        cmd.arg("--generic");
    }
    let out = cmd.output().unwrap();
    assert_ok(&out);
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    let mut e = [f64::NAN; 4];
    for (k, key) in [
        "|x1 err| = ",
        "|y1 err| = ",
        "max |d err| = ",
        "max |theta err| = ",
    ]
    .iter()
    .enumerate()
    {
        let rest = &err[err.find(key).unwrap_or_else(|| panic!("no {key} in {err}")) + key.len()..];
        e[k] = rest.split_whitespace().next().unwrap().parse().unwrap();
    }
    (line, e)
}

/// Both paths print every key of the line, say which path ran, and end 15 s into the
/// transient at the same formation error: the printed values (four significant digits)
/// agree to 0.5 % relative (the two integrate the same equations in a different order,
/// so the states differ by rounding only, far below that).
#[test]
fn generic_and_fused_paths_agree() {
    let (fused, ef) = bench(false);
    let (generic, eg) = bench(true);
    for (line, path) in [(&fused, "fused"), (&generic, "generic")] {
        assert_eq!(line["path"], path, "{line}");
        assert_eq!(line["robots"], 20);
        assert_eq!(line["steps"], 1500);
        assert_eq!(line["threads"], 1);
        assert!(line["wall_s"].as_f64().unwrap() > 0.0);
        assert!(line["robot_steps_per_s"].as_f64().unwrap() > 0.0);
    }
    for k in 0..4 {
        assert!(ef[k].is_finite() && ef[k] > 0.0, "{ef:?}");
        let tol = 5e-3 * ef[k].abs().max(eg[k].abs());
        assert!(
            (ef[k] - eg[k]).abs() <= tol,
            "component {k}: fused {ef:?} vs generic {eg:?}"
        );
    }
    // still in the transient at 15 s, so a wrong path could not agree by converging
    assert!(ef.iter().any(|&v| v > 1e-4), "{ef:?}");
}
