"""Tests of the Python package: a scene played from a file and from text, its
observations as numpy arrays, its report as the JSON report's dict, and bad input as
exceptions that name the place and the fix."""

import math
import pathlib

import numpy as np
import pytest

import clusterspace

SCENES = pathlib.Path(__file__).resolve().parents[3] / "scenes"

PAIR = """
Scene(
    name: "pair",
    duration_s: 5.0,
    world: (min: (0.0, 0.0), max: (10.0, 10.0)),
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 2.0, y: 6.0)),
        (name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),
        controller: (rate_hz: 2.0, gains: (d: 0.5, theta_c: 0.5)),
    )],
)
"""


def test_a_scene_file_runs_and_its_robots_move():
    sim = clusterspace.Sim.from_scene(str(SCENES / "paper_iv_b_rotational.ron"))
    assert sim.name == "paper_iv_b_rotational"
    start = sim.observe()
    sim.run_for(2.0)
    assert sim.time_s == pytest.approx(2.0, abs=1e-6)
    now = sim.observe()
    assert now["robot_poses"].shape == (2, 3)
    assert now["robot_velocities"].shape == (2, 3)
    assert now["robot_poses"].dtype == np.float64
    moved = np.linalg.norm(now["robot_poses"][:, :2] - start["robot_poses"][:, :2], axis=1)
    assert (moved > 0.01).all(), moved
    # The velocities are the bodies' own: about the distance over the time.
    assert np.isfinite(now["robot_velocities"]).all()


def test_the_clusters_variables_are_observed_true_and_measured():
    sim = clusterspace.Sim.from_scene(PAIR)
    sim.run_for(1.0)
    (cluster,) = sim.observe()["clusters"]
    assert cluster["variables"][:2] == ["xc", "yc"]
    true = cluster["true"]
    poses = sim.observe()["robot_poses"]
    # The pair's centroid and half-separation from the robots' own poses.
    assert true[0] == pytest.approx(poses[:, 0].mean(), abs=1e-9)
    assert true[1] == pytest.approx(poses[:, 1].mean(), abs=1e-9)
    d = cluster["variables"].index("d")
    half = 0.5 * math.hypot(*(poses[0, :2] - poses[1, :2]))
    assert true[d] == pytest.approx(half, abs=1e-9)
    assert cluster["measured"] is not None and len(cluster["measured"]) == len(true)


def test_step_advances_whole_ticks():
    sim = clusterspace.Sim.from_scene(PAIR)
    sim.step()
    sim.step(239)
    assert sim.time_s == pytest.approx(1.0, abs=1e-6)


def test_the_report_is_the_json_reports_dict():
    sim = clusterspace.Sim.from_scene(PAIR)
    sim.run_for(2.0)
    report = sim.report()
    assert report["scene"] == "pair"
    assert report["steps"] == 480
    assert report["collisions"] == 0
    assert report["cluster"]["max_abs_theta_c_error_deg"] >= 0.0


def test_a_scene_that_does_not_check_raises_with_the_place_and_the_fix():
    with pytest.raises(clusterspace.SceneError) as raised:
        clusterspace.Sim.from_scene(PAIR.replace('chassis: "omnibot"', 'chassis: "tank"', 1))
    message = str(raised.value)
    assert "<scene text>:7:" in message, message
    assert "tank" in message and "omnibot" in message, message


def test_impossible_times_are_refused():
    sim = clusterspace.Sim.from_scene(PAIR)
    with pytest.raises(ValueError, match="simulated seconds"):
        sim.run_for(-1.0)
    with pytest.raises(ValueError):
        sim.run_for(float("nan"))
    with pytest.raises(OverflowError):
        sim.step(-1)


def test_a_pilot_cluster_follows_the_rates_set_from_python():
    piloted = PAIR.replace(
        "mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),",
        "mission: Pilot,",
    )
    sim = clusterspace.Sim.from_scene(piloted)
    sim.run_for(1.0)
    (held,) = sim.observe()["clusters"]
    variables = held["variables"]
    rates = [0.0] * len(variables)
    rates[variables.index("xc")] = 0.2
    sim.set_reference(0, rates)
    sim.run_for(5.0)
    (moved,) = sim.observe()["clusters"]
    # 0.2 m/s for 5 s: the centroid follows 1 m, less the P law's lag.
    assert 0.7 < moved["true"][0] - held["true"][0] < 1.1, moved["true"][0] - held["true"][0]
    assert abs(moved["true"][1] - held["true"][1]) < 0.05
    sim.set_reference("cluster", [0.0] * len(variables))


def test_a_reference_is_refused_where_it_cannot_be_set():
    sim = clusterspace.Sim.from_scene(PAIR)
    with pytest.raises(ValueError, match="follows a mission"):
        sim.set_reference(0, [0.0] * 6)
    with pytest.raises(ValueError, match="1 cluster"):
        sim.set_reference(3, [0.0] * 6)
    with pytest.raises(ValueError, match="no cluster"):
        sim.set_reference("nobody", [0.0] * 6)
    piloted = clusterspace.Sim.from_scene(
        PAIR.replace(
            "mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),",
            "mission: Pilot,",
        )
    )
    with pytest.raises(ValueError, match="finite rates"):
        piloted.set_reference(0, [0.1, 0.0])
    with pytest.raises(ValueError, match="finite rates"):
        piloted.set_reference(0, [float("nan")] * 6)
