//! Tests that the command refuses a bad scene before it runs anything (exit status 2) and
//! turns a scene's expectations into its exit status under `run --check`.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::process::Command;

/// The small valid scene the tests edit.
const GOOD: &str = common::SMALL_SCENE;

#[test]
fn a_bad_scene_never_starts_a_run() {
    let dir = std::env::temp_dir().join(format!("clusterspace-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, GOOD.replace("exponent: 2.0", "exponent: 0.5")).unwrap();
    let report = dir.join("report.json");
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    for args in [
        vec!["check"],
        vec!["run", "--report", report.to_str().unwrap()],
    ] {
        let out = Command::new(bin).args(&args).arg(&bad).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("bad.ron:") && stderr.contains("exponent"),
            "{stderr}"
        );
    }
    assert!(!report.exists(), "a refused scene wrote a report");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_check_turns_expectations_into_the_exit_status() {
    let dir = std::env::temp_dir().join(format!("clusterspace-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    let write = |name: &str, expectations: &str| {
        let path = dir.join(name);
        let source = GOOD.replace(
            "    )],\n)",
            &format!("    )],\n    expectations: ({expectations}),\n)"),
        );
        std::fs::write(&path, source).unwrap();
        path
    };
    let passing = write("pass.ron", "max_collisions: 0");
    let failing = write("fail.ron", "min_final_centroid_x_m: 100.0");
    let report = dir.join("report.json");
    let out = Command::new(bin)
        .args(["run", "--check", "--duration", "2", "--report"])
        .arg(&report)
        .arg(&passing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["expectations"][0]["passed"], true);
    let out = Command::new(bin)
        .args(["run", "--check", "--duration", "2"])
        .arg(&failing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let out = Command::new(bin)
        .args(["run", "--duration", "2"])
        .arg(&failing)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "without --check a failed expectation is reported only"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_whose_reader_goes_away_writes_its_report_and_record_and_exits_as_sigpipe_does() {
    use std::io::BufRead as _;
    let dir = std::env::temp_dir().join(format!("clusterspace-pipe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (report, record) = (dir.join("report.json"), dir.join("run.mcap"));
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    // `clusterspace run ... | head -1`: the reader takes the first line and goes.
    let mut child = Command::new(bin)
        .args(["run", "--duration", "2", "--report"])
        .arg(&report)
        .arg("--record")
        .arg(&record)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("clusterspace: "), "{first}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(141), "{stderr}");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(written["steps"].as_u64().unwrap() > 0, "{written}");
    let bytes = std::fs::read(&record).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the record is closed, with its summary"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
