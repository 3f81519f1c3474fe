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
    assert held["pilot"]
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
    assert not sim.observe()["clusters"][0]["pilot"]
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


def post_ahead(avoidance, post_y=2.0):
    """A pair driving along +x at a post (on its centroid's line at y = 2 m, on robot a's
    at 2.3 m), sensed exactly; it avoids when `avoidance` is true."""
    law = "avoidance: (gain: 0.03, exponent: 2.0, detection_radius_m: 1.0)," if avoidance else ""
    return f"""
Scene(
    name: "post_ahead",
    duration_s: 30.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0)),
    obstacles: [(name: "post", shape: Circle(radius_m: 0.1), position: (2.5, {post_y}))],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 2.3)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: 1.7)),
    ],
    clusters: [(
        name: "pair",
        robots: ["a", "b"],
        mission: Velocity(centroid_velocity_m_s: (0.15, 0.0), d_m: 0.3, theta_c_deg: 0.0),
        controller: (rate_hz: 4.0, gains: (xc: 0.0, yc: 0.0, d: 0.5, theta_c: 0.5)),
        sensing: (robots: GroundTruth, obstacles: GroundTruth),
        {law}
    )],
)
"""


def test_the_commands_are_observed_as_the_controller_made_them():
    sim = clusterspace.Sim.from_scene(post_ahead(True))
    sim.run_for(6.0)
    (cluster,) = sim.observe()["clusters"]
    assert cluster["status"] == "Tracking"
    assert cluster["robots"] == [0, 1]
    for key in ("desired", "desired_rate", "nominal", "avoidance", "command"):
        assert cluster[key].shape == (len(cluster["variables"]),), key
    # The total is the scaled sum of the nominal law and the repulsion.
    total = cluster["command_scale"] * (cluster["nominal"] + cluster["avoidance"])
    np.testing.assert_allclose(cluster["command"], total, atol=1e-12)
    # Near the post the repulsion pushes the centroid back (-x).
    assert cluster["avoidance"][0] < 0.0, cluster["avoidance"]
    xc = cluster["variables"].index("xc")
    assert cluster["desired_rate"][xc] == pytest.approx(0.15)
    # Each robot's command: vx, vy and a yaw rate, driving it along +x.
    assert cluster["robot_commands"].shape == (2, 3)
    assert (cluster["robot_commands"][:, 0] > 0.05).all(), cluster["robot_commands"]


def test_the_obstacle_points_each_robot_sees_lie_on_the_post():
    sim = clusterspace.Sim.from_scene(post_ahead(True))
    sim.run_for(6.0)
    (cluster,) = sim.observe()["clusters"]
    points = cluster["obstacle_points"]
    assert len(points) == 2
    for seen in points:
        assert seen.ndim == 2 and seen.shape[1] == 2 and len(seen) >= 1, seen
        # The nearest points of the post's outline: 0.1 m from its centre.
        distance = np.hypot(seen[:, 0] - 2.5, seen[:, 1] - 2.0)
        np.testing.assert_allclose(distance, 0.1, atol=1e-6)
    # Out of the detection radius nothing is seen.
    far = clusterspace.Sim.from_scene(post_ahead(True))
    far.step(1)
    assert all(len(p) == 0 for p in far.observe()["clusters"][0]["obstacle_points"])


def test_contacts_are_counted_for_the_cluster_whose_robots_touch():
    blind = clusterspace.Sim.from_scene(post_ahead(False, post_y=2.3))
    blind.run_for(20.0)
    now = blind.observe()
    assert now["collisions"] >= 1
    assert now["clusters"][0]["collisions"] == now["collisions"]
    assert blind.report()["clusters"][0]["collisions"] == now["collisions"]
    guided = clusterspace.Sim.from_scene(post_ahead(True, post_y=2.3))
    guided.run_for(20.0)
    assert guided.observe()["clusters"][0]["collisions"] == 0


def test_a_seed_given_replaces_the_scenes_and_repeats_the_noise():
    path = str(SCENES / "paper_iv_b_rotational.ron")

    def measured(seed):
        sim = clusterspace.Sim.from_scene(path, seed=seed)
        sim.run_for(1.0)
        assert sim.report()["seed"] == seed
        return sim.observe()["clusters"][0]["measured"]

    np.testing.assert_array_equal(measured(7), measured(7))
    assert not np.array_equal(measured(7), measured(8))


POST_AHEAD = """
Scene(
    name: "post_ahead",
    duration_s: 20.0,
    world: (min: (0.0, 0.0), max: (8.0, 6.0), map: (cell_m: 0.1)),
    obstacles: [(name: "post", shape: Circle(radius_m: 0.2), position: (4.0, 3.0), mapped: false)],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 3.4)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: 2.6)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 7.0, yc: 3.0, d_m: 0.4, speed_m_s: 0.15)),
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.002, exponent: 2.0, detection_radius_m: 0.5),
        sensing: (obstacles: GroundTruth, scan: (range_m: 3.5)),
    )],
)
"""


def test_a_goal_missions_map_is_observed_as_an_array_with_the_post_on_it():
    sim = clusterspace.Sim.from_scene(POST_AHEAD)
    assert "map" not in sim.observe()["clusters"][0], "maps only when asked"
    sim.run_for(1.0)
    grid = sim.observe(maps=True)["clusters"][0]["map"]
    assert grid["log_odds"].shape == (60, 80) and grid["log_odds"].dtype == np.float32
    assert grid["origin_m"] == (0.0, 0.0) and grid["cell_m"] == pytest.approx(0.1)
    rows, columns = np.nonzero(grid["occupied"])
    assert len(rows) > 0, "the post is on the map"
    x = grid["origin_m"][0] + (columns + 0.5) * grid["cell_m"]
    y = grid["origin_m"][1] + (rows + 0.5) * grid["cell_m"]
    distance = np.hypot(x - 4.0, y - 3.0)
    assert distance.max() < 0.35, "only the post's outline is occupied"
    # The way between the robots and the post is free, and behind the post unknown.
    assert grid["log_odds"][30, 25] < 0.0
    assert grid["log_odds"][30, 60] == 0.0
    assert (grid["occupied"] == (grid["log_odds"] > grid["occupied_log_odds"])).all()
