//! Robot `file:` paths of a scenario are untrusted: they must resolve inside the
//! scenario's folder (no absolute paths, no `..` out of it, no symlinks out) unless the
//! caller allows more, and a file outside it never has its contents echoed in a message.

use formation_scenario::Scenario;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-trust-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("scn")).unwrap();
    d
}

const ROBOT: &str =
    "RobotFile(name: \"mine\", theta: (0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768))";

/// The paper scenario whose first robot is `Unicycle(file: Some(path))`, written to
/// `dir/scn/scenario.ron`.
fn scenario_with_file(dir: &Path, path: &str) -> PathBuf {
    let text = formation_scenario::scenario::PAPER_SCENARIO.replacen(
        "model: Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
        &format!("model: Unicycle(file: Some({path:?}), a: 0.12)"),
        1,
    );
    let p = dir.join("scn/scenario.ron");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn robot_file_inside_the_folder_loads() {
    let d = tmp("inside");
    std::fs::create_dir_all(d.join("scn/robots")).unwrap();
    std::fs::write(d.join("scn/robots/r.ron"), ROBOT).unwrap();
    let sc = Scenario::load(&scenario_with_file(&d, "robots/r.ron")).unwrap();
    assert_eq!(sc.robot(0).unwrap().name(), "mine");
    // `..` that stays inside is fine
    let sc = Scenario::load(&scenario_with_file(&d, "robots/../robots/r.ron")).unwrap();
    assert_eq!(sc.robot(0).unwrap().name(), "mine");
}

#[track_caller]
fn refused(scenario: &Path, path: &str) -> String {
    let e = Scenario::load(scenario).unwrap_err().to_string();
    assert!(
        e.contains("robots[0].model.file")
            && e.contains(path)
            && e.contains("outside the scenario's folder"),
        "{e}"
    );
    e
}

#[test]
fn robot_file_outside_the_folder_is_refused() {
    let d = tmp("outside");
    std::fs::write(d.join("secret.ron"), "hunter2 and more secret text").unwrap();
    std::fs::write(d.join("r.ron"), ROBOT).unwrap();
    // climbing out, an absolute path, a symlink out
    let e = refused(&scenario_with_file(&d, "../secret.ron"), "../secret.ron");
    assert!(!e.contains("hunter2"), "{e}");
    refused(&scenario_with_file(&d, "../r.ron"), "../r.ron");
    let abs = d.join("r.ron").display().to_string();
    refused(&scenario_with_file(&d, &abs), &abs);
    refused(&scenario_with_file(&d, "/etc/passwd"), "/etc/passwd");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(d.join("r.ron"), d.join("scn/link.ron")).unwrap();
        refused(&scenario_with_file(&d, "link.ron"), "link.ron");
    }
    // also when the scenario is parsed from text with a base folder
    let text = std::fs::read_to_string(scenario_with_file(&d, "../r.ron")).unwrap();
    let e = Scenario::from_ron_in(&text, "s.ron", Some(&d.join("scn")))
        .unwrap_err()
        .to_string();
    assert!(e.contains("outside the scenario's folder"), "{e}");
}

#[test]
fn allowing_outside_files_follows_them_without_echoing_their_text() {
    use formation_scenario::scenario::LoadOptions;
    let d = tmp("allow");
    std::fs::write(d.join("r.ron"), ROBOT).unwrap();
    std::fs::write(d.join("secret.ron"), "hunter2 and more secret text").unwrap();
    let allow = LoadOptions {
        allow_outside_files: true,
    };
    let sc = Scenario::load_with(&scenario_with_file(&d, "../r.ron"), allow).unwrap();
    assert_eq!(sc.robot(0).unwrap().name(), "mine");
    let abs = d.join("r.ron").display().to_string();
    let sc = Scenario::load_with(&scenario_with_file(&d, &abs), allow).unwrap();
    assert_eq!(sc.robot(0).unwrap().name(), "mine");
    // the options travel with the scenario: building it later reads the file again
    sc.build().unwrap();
    // a file outside that is not a robot file: line:column, never its text
    let e = Scenario::load_with(&scenario_with_file(&d, "../secret.ron"), allow)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("robots[0].model.file") && e.contains(":1:1") && !e.contains("hunter2"),
        "{e}"
    );
    // a robot file inside the folder still gets ron's full message
    std::fs::write(d.join("scn/bad.ron"), "RobotFile(nom: \"x\")").unwrap();
    let e = Scenario::load_with(&scenario_with_file(&d, "bad.ron"), allow)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nom"), "{e}");
    // the default is strict
    assert_eq!(LoadOptions::default(), LoadOptions::process_default());
    assert!(!LoadOptions::default().allow_outside_files);
}

#[test]
fn refusal_does_not_reveal_whether_an_outside_file_exists() {
    let d = tmp("oracle");
    std::fs::write(d.join("exists.ron"), ROBOT).unwrap();
    let a = Scenario::load(&scenario_with_file(&d, "../exists.ron"))
        .unwrap_err()
        .to_string();
    let b = Scenario::load(&scenario_with_file(&d, "../missing.ron"))
        .unwrap_err()
        .to_string();
    assert_eq!(
        a.replace("exists", "X"),
        b.replace("missing", "X"),
        "the same refusal for both"
    );
    assert!(
        !a.contains("No such file") && !b.contains("No such file"),
        "{b}"
    );
}
