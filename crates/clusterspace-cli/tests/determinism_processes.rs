//! Two separate processes running the same scene with the same seed write byte-identical
//! CSV files and the same report (all but its wall time), and another seed changes the
//! noisy sensors' numbers.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `clusterspace run` on IV.A (GPS, compass and sonar noise) for 30 s with `seed`,
/// writing into a fresh folder named `label`; returns that folder.
fn run(label: &str, seed: u64) -> PathBuf {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("determinism-{label}"));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let scene = common::root().join("scenes/paper_iv_a_diffdrive.ron");
    let status = Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .arg("run")
        .arg(&scene)
        .args(["--duration", "30", "--seed", &seed.to_string()])
        .arg("--report")
        .arg(out.join("report.json"))
        .arg("--csv")
        .arg(out.join("csv"))
        .status()
        .unwrap();
    assert!(status.success(), "clusterspace run exited with {status}");
    out
}

/// The report as JSON, without its wall times (the run's and each cluster's planning
/// time: the only keys that may differ).
fn report_without_wall_time(folder: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(folder.join("report.json")).unwrap();
    let mut report: serde_json::Value = serde_json::from_str(&text).unwrap();
    report.as_object_mut().unwrap().remove("wall_time_s");
    report["cluster"]
        .as_object_mut()
        .unwrap()
        .remove("planning_time_s");
    for cluster in report["clusters"].as_array_mut().unwrap() {
        cluster.as_object_mut().unwrap().remove("planning_time_s");
    }
    report
}

/// Every CSV file of a run: (name, bytes), sorted by name.
fn csv_files(folder: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(folder.join("csv"))
        .unwrap()
        .map(|entry| {
            let entry = entry.unwrap();
            (
                entry.file_name().to_string_lossy().into_owned(),
                std::fs::read(entry.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn two_processes_with_one_seed_write_identical_csv_and_reports() {
    let (first, second, other) = (run("a", 5), run("b", 5), run("c", 6));
    let files = csv_files(&first);
    assert!(!files.is_empty(), "the run wrote CSV files");
    assert_eq!(
        files,
        csv_files(&second),
        "CSV bytes differ between processes"
    );
    assert_eq!(
        report_without_wall_time(&first),
        report_without_wall_time(&second)
    );
    assert_ne!(
        files,
        csv_files(&other),
        "another seed should change the noisy sensors' numbers"
    );
}
