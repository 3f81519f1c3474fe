//! Pinned behaviour: every shipped scene, run for its whole duration, must move its robots
//! exactly as when its fingerprint was recorded. A fingerprint is a hash (FNV-1a, 64 bit)
//! of every robot's pose bits (x, y and the rotation's z and w, robots by name) at each
//! whole simulated second, chained; `tests/fixtures/fingerprints.txt` keeps one checkpoint
//! every 10 s, so that a failure says from when the scene moves differently.
//!
//! A change that is meant to change behaviour updates the file with
//! `UPDATE_FINGERPRINTS=1 cargo test --test determinism_fingerprints` (and says why in its
//! commit).
//!
//! The hashes are pinned for x86_64 Linux (the project's CI): another platform's libm may
//! round `sin`, `cos` or `atan2` differently in the last bit, so the test does not build
//! there.
#![cfg(all(feature = "sim", target_arch = "x86_64", target_os = "linux"))]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bevy::prelude::*;
use clusterspace::chassis::Chassis;
use clusterspace::runner::HeadlessSim;
use common::shipped;

/// Seconds of simulated time between two kept checkpoints.
const CHECKPOINT_EVERY_S: u64 = 10;

/// The fixture: one line per scene, its checkpoints as `t=hash` pairs.
fn fixture_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fingerprints.txt")
}

/// FNV-1a over `bytes`, continuing from `hash`.
fn fnv1a(mut hash: u64, bytes: &[u8]) -> u64 {
    for byte in bytes {
        hash ^= u64::from(*byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    hash
}

/// The scene's checkpoints: (simulated second, chained hash), one every
/// [`CHECKPOINT_EVERY_S`] and one at the end.
fn fingerprint(file: &str) -> Vec<(u64, u64)> {
    let scene = shipped(file);
    let mut sim = HeadlessSim::from_scene(&scene);
    let ticks_per_s = scene.file.physics_rate_hz.round() as u64;
    let seconds = scene.file.duration_s.round() as u64;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut checkpoints = Vec::new();
    for second in 1..=seconds {
        sim.step(ticks_per_s);
        let world = sim.world_mut();
        let mut robots = world.query_filtered::<(&Name, &Transform), With<Chassis>>();
        let mut poses: Vec<(String, [u32; 4])> = robots
            .iter(world)
            .map(|(name, pose)| {
                let bits = [
                    pose.translation.x.to_bits(),
                    pose.translation.y.to_bits(),
                    pose.rotation.z.to_bits(),
                    pose.rotation.w.to_bits(),
                ];
                (name.to_string(), bits)
            })
            .collect();
        poses.sort();
        for (name, bits) in &poses {
            hash = fnv1a(hash, name.as_bytes());
            for b in bits {
                hash = fnv1a(hash, &b.to_le_bytes());
            }
        }
        if second % CHECKPOINT_EVERY_S == 0 || second == seconds {
            checkpoints.push((second, hash));
        }
    }
    checkpoints
}

/// The fixture as scene file name -> checkpoints.
fn pinned() -> BTreeMap<String, Vec<(u64, u64)>> {
    let text = std::fs::read_to_string(fixture_path()).unwrap_or_default();
    text.lines()
        .filter(|line| !line.starts_with('#') && !line.trim().is_empty())
        .map(|line| {
            let mut fields = line.split_whitespace();
            let scene = fields.next().unwrap().to_string();
            let checkpoints = fields
                .map(|pair| {
                    let (t, hash) = pair.split_once('=').unwrap();
                    (t.parse().unwrap(), u64::from_str_radix(hash, 16).unwrap())
                })
                .collect();
            (scene, checkpoints)
        })
        .collect()
}

#[test]
fn every_shipped_scene_moves_as_its_pinned_fingerprint_says() {
    let mut files: Vec<String> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes"))
            .unwrap()
            .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|name| name.ends_with(".ron"))
            .collect();
    files.sort();
    let measured: BTreeMap<String, Vec<(u64, u64)>> = files
        .iter()
        .map(|file| (file.clone(), fingerprint(file)))
        .collect();
    if std::env::var_os("UPDATE_FINGERPRINTS").is_some() {
        let mut text = String::from(
            "# Pinned behaviour of the shipped scenes (tests/determinism_fingerprints.rs):\n\
             # scene, then simulated second=hash of every robot's pose so far.\n",
        );
        for (file, checkpoints) in &measured {
            text.push_str(file);
            for (t, hash) in checkpoints {
                text.push_str(&format!(" {t}={hash:016x}"));
            }
            text.push('\n');
        }
        std::fs::write(fixture_path(), text).unwrap();
        return;
    }
    let pinned = pinned();
    let mut changed = Vec::new();
    for (file, checkpoints) in &measured {
        match pinned.get(file) {
            None => changed.push(format!("{file}: no pinned fingerprint")),
            Some(expected) if expected != checkpoints => {
                let from = expected
                    .iter()
                    .zip(checkpoints)
                    .find(|(e, m)| e != m)
                    .map_or("its length".to_string(), |(e, _)| format!("t = {} s", e.0));
                changed.push(format!("{file}: moves differently by {from}"));
            }
            Some(_) => {}
        }
    }
    assert!(
        changed.is_empty(),
        "behaviour changed:\n  {}\nIf the change is intended, run \
         `UPDATE_FINGERPRINTS=1 cargo test --test determinism_fingerprints`, commit \
         tests/fixtures/fingerprints.txt and say in the commit why the scenes move differently.",
        changed.join("\n  ")
    );
}
