//! The `aviary` binary as a user meets it: --help, a good run, and bad scenario files (exit 2,
//! the file and the key named, no panic).

use std::path::Path;
use std::process::{Command, Output};

fn aviary(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args(args)
        .output()
        .expect("aviary runs")
}

const GOOD: &str = r#"
duration_s = 4.0
dt_s = 0.1
[swarm]
n_uavs = 3
[barrier]
center = [0.0, 0.0, 5.0]
size = [6.0, 12.0, 0.0]
[[obstacles]]
shape = "sphere"
center = [60.0, 0.0, 5.0]
radius = 1.0
"#;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn help_lists_the_commands() {
    let out = aviary(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("sim"), "{text}");
    let out = aviary(&["sim", "--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--runs") && text.contains("--out") && text.contains("--seed"),
        "{text}"
    );
}

#[test]
fn a_good_scenario_writes_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "ok.toml", GOOD);
    let out_dir = dir.path().join("out");
    let out = aviary(&[
        "sim",
        &scn,
        "--out",
        out_dir.to_str().unwrap(),
        "--no-plots",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    // A 4 s flight does not deploy the formation: it may fail its checks (exit 1), never crash.
    assert!(matches!(out.status.code(), Some(0) | Some(1)), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    for key in [
        "n_uavs",
        "duration_s",
        "min_pair_distance_m",
        "min_obstacle_clearance_m",
        "min_building_clearance_m",
        "final_formation_rms_m",
        "passed",
        "wall_time_s",
    ] {
        assert!(summary.get(key).is_some(), "summary.json has {key}");
    }
    assert_eq!(summary["n_uavs"], 3);
    assert_eq!(
        summary["min_building_clearance_m"],
        serde_json::Value::Null,
        "no buildings: null"
    );
    assert_eq!(out.status.success(), summary["passed"].as_bool().unwrap());
    let csv = std::fs::read_to_string(out_dir.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 41);
}

#[test]
fn monte_carlo_writes_success_rate() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "ok.toml", GOOD);
    let out_dir = dir.path().join("mc");
    let out = aviary(&[
        "sim",
        &scn,
        "--out",
        out_dir.to_str().unwrap(),
        "--runs",
        "3",
    ]);
    assert!(matches!(out.status.code(), Some(0) | Some(1)));
    let mc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("montecarlo.json")).unwrap())
            .unwrap();
    assert_eq!(mc["runs"], 3);
    assert_eq!(mc["results"].as_array().unwrap().len(), 3);
    assert!(mc["success_rate"].as_f64().unwrap() >= 0.0);
}

fn expect_bad(text: &str, key: &str) {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "bad.toml", text);
    let out = aviary(&["sim", &scn, "--out", dir.path().join("o").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "exit 2 for {key}: {stderr}");
    assert!(
        stderr.contains("bad.toml") && stderr.contains(key),
        "names file and {key}: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn missing_key() {
    expect_bad(&GOOD.replace("dt_s = 0.1", ""), "dt_s");
}

#[test]
fn wrong_type() {
    expect_bad(
        &GOOD.replace("n_uavs = 3", "n_uavs = \"three\""),
        "swarm.n_uavs",
    );
}

#[test]
fn unknown_key() {
    expect_bad(
        &GOOD.replace("radius = 1.0", "radius = 1.0\ncolour = \"red\""),
        "obstacles[0].colour",
    );
}

#[test]
fn negative_radius() {
    expect_bad(
        &GOOD.replace("radius = 1.0", "radius = -1.0"),
        "obstacles[0].radius",
    );
}

#[test]
fn non_positive_dt() {
    expect_bad(&GOOD.replace("dt_s = 0.1", "dt_s = 0.0"), "dt_s");
    expect_bad(&GOOD.replace("dt_s = 0.1", "dt_s = -1.0"), "dt_s");
}

#[test]
fn missing_file_and_bad_arguments() {
    let out = aviary(&["sim", "/nonexistent/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/scenario.toml"));
    let out = aviary(&["sim"]);
    assert_eq!(out.status.code(), Some(2), "clap usage error");
    let out = aviary(&["sim", "config/case1.toml", "--runs", "0"]);
    assert_eq!(out.status.code(), Some(2));
}
