"""Tests of VecSim, a batch of independent worlds stepped in parallel: each world is the
world a Sim of the same scene and seed plays, pilot rates go in and states come out as
numpy arrays, and bad input is refused with the place and the fix."""

import pathlib

import numpy as np
import pytest

import clusterspace

SCENES = pathlib.Path(__file__).resolve().parents[3] / "scenes"
IV_B = str(SCENES / "paper_iv_b_rotational.ron")

PILOT_PAIR = """
Scene(
    name: "pilot_pair",
    seed: 11,
    duration_s: 10.0,
    world: (min: (0.0, 0.0), max: (10.0, 10.0)),
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 5.0, y: 5.5)),
        (name: "b", chassis: "omnibot", pose: (x: 5.0, y: 4.5)),
    ],
    clusters: [(
        name: "pilot",
        robots: ["a", "b"],
        mission: Pilot,
        controller: (rate_hz: 4.0, gains: (d: 0.5, theta_c: 0.5)),
    )],
)
"""


def test_each_world_is_the_one_a_sim_with_its_seed_plays():
    batch = clusterspace.VecSim(IV_B, 3, seed=40, threads=2)
    assert len(batch) == 3
    assert [w["seed"] for w in batch.layout()] == [40, 41, 42]
    states = batch.step(240)
    assert states["robot_poses"].shape == (3, 2, 3)
    assert states["cluster_true"].shape == (3, 1, 6)
    np.testing.assert_allclose(states["time_s"], 1.0, atol=1e-6)
    for k in range(3):
        alone = clusterspace.Sim.from_scene(IV_B, seed=40 + k)
        alone.step(240)
        seen = alone.observe()
        np.testing.assert_array_equal(states["robot_poses"][k], seen["robot_poses"])
        np.testing.assert_array_equal(states["cluster_true"][k, 0], seen["clusters"][0]["true"])
        np.testing.assert_array_equal(
            states["cluster_measured"][k, 0], seen["clusters"][0]["measured"]
        )
    # The seeds differ, so the sensed cluster does.
    assert not np.array_equal(states["cluster_measured"][0], states["cluster_measured"][1])


def test_worlds_of_different_scenes_are_padded_with_nan():
    batch = clusterspace.VecSim([IV_B, str(SCENES / "crossing.ron")], threads=2)
    states = batch.step(2)
    assert states["robot_poses"].shape == (2, 20, 3)
    assert states["cluster_true"].shape == (2, 10, 6)
    assert np.isfinite(states["robot_poses"][0, :2]).all()
    assert np.isnan(states["robot_poses"][0, 2:]).all()
    assert np.isnan(states["cluster_true"][0, 1:]).all()
    assert np.isfinite(states["robot_poses"][1]).all()
    # A list cycled to n worlds.
    assert [w["scene"] for w in clusterspace.VecSim([IV_B, PILOT_PAIR], 3).layout()] == [
        "paper_iv_b_rotational",
        "pilot_pair",
        "paper_iv_b_rotational",
    ]


def test_rates_drive_each_worlds_pilot_cluster():
    batch = clusterspace.VecSim(PILOT_PAIR, 2)
    (cluster,) = batch.layout()[0]["clusters"]
    assert cluster["pilot"]
    xc = cluster["variables"].index("xc")
    start = batch.step(240)["cluster_true"][:, 0, xc]
    rates = np.zeros((2, 1, len(cluster["variables"])))
    rates[0, 0, xc] = 0.2
    rates[1, 0, xc] = -0.2
    moved = batch.step(5 * 240, rates)["cluster_true"][:, 0, xc] - start
    # 0.2 m/s for 5 s, less the P law's lag, one world each way.
    assert 0.7 < moved[0] < 1.1 and -1.1 < moved[1] < -0.7, moved


def test_reset_plays_the_same_episode_again():
    batch = clusterspace.VecSim(IV_B, 2)
    first = batch.step(480)["cluster_measured"]
    again = batch.reset()
    np.testing.assert_allclose(again["time_s"], 0.0)
    np.testing.assert_array_equal(batch.step(480)["cluster_measured"], first)
    reseeded = batch.reset(seed=100)
    assert [w["seed"] for w in batch.layout()] == [100, 101]
    assert np.isfinite(reseeded["robot_poses"]).all()
    assert not np.array_equal(batch.step(480)["cluster_measured"], first)


def test_reports_are_the_json_reports_of_each_world():
    batch = clusterspace.VecSim(IV_B, 2, seed=5)
    batch.step(240)
    reports = batch.reports()
    assert [r["seed"] for r in reports] == [5, 6]
    assert reports[0]["scene"] == "paper_iv_b_rotational"
    assert reports[0]["clusters"][0]["collisions"] == 0


def test_bad_batches_and_rates_are_refused():
    with pytest.raises(ValueError, match="n = 0"):
        clusterspace.VecSim(IV_B, 0)
    with pytest.raises(ValueError, match="empty"):
        clusterspace.VecSim([])
    with pytest.raises(clusterspace.SceneError, match=r"scenes\[1\]:\nerror: <scene text>:8:30"):
        clusterspace.VecSim([IV_B, PILOT_PAIR.replace('"omnibot"', '"tank"', 1)])
    batch = clusterspace.VecSim(PILOT_PAIR, 2)
    with pytest.raises(ValueError, match=r"\(2, 1, 6\)"):
        batch.step(1, np.zeros((2, 6)).reshape(2, 6, 1))
    rates = np.zeros((2, 1, 6))
    rates[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"rates\[1, 0\].*pilot"):
        batch.step(1, rates)
