//! Tests that the command checks and runs the shipped faults demo and reports every
//! fault that fired.

#[path = "../../../tests/common/mod.rs"]
mod common;

#[test]
fn the_cli_checks_and_runs_the_faults_demo_and_reports_every_fault_that_fired() {
    let exe = env!("CARGO_BIN_EXE_clusterspace");
    let scene = common::root().join("scenes/faults_demo.ron");
    let check = std::process::Command::new(exe)
        .arg("check")
        .arg(&scene)
        .output()
        .unwrap();
    assert!(check.status.success(), "{check:?}");
    assert!(String::from_utf8_lossy(&check.stdout).contains("5 faults"));
    let report = std::env::temp_dir().join(format!("faults-demo-{}.json", std::process::id()));
    let run = std::process::Command::new(exe)
        .arg("run")
        .arg(&scene)
        .args(["--check", "--report"])
        .arg(&report)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(0), "{run:?}");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("shove of (0, 2) N s on robot \"right\" (at 20.00 s)"),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let kinds: Vec<&str> = json["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds,
        [
            "WeakWheel",
            "Shove",
            "Blackout",
            "Obstacle",
            "LostController"
        ]
    );
    assert!(json["halt"].is_null());
    std::fs::remove_file(&report).ok();
}
