"""Tests of the learning environments: Gymnasium's and PettingZoo's own checkers pass,
seeding repeats an episode, driving to the goal ends it with the goal's reward, contacts
cost, and impossible settings are refused."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from clusterspace.envs import CLUSTER_ENV_ID, ClusterEnv, ClusterParallelEnv

PILOT_AT_POST = """
Scene(
    name: "pilot_at_post",
    duration_s: 30.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0)),
    obstacles: [(name: "post", shape: Circle(radius_m: 0.1), position: (2.5, 2.3))],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 2.3)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: 1.7)),
    ],
    clusters: [(
        name: "pair",
        robots: ["a", "b"],
        mission: Pilot,
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        sensing: (robots: GroundTruth, obstacles: GroundTruth),
    )],
)
"""


def towards_goal(observation):
    """A greedy pilot: straight at the goal, theta_c held."""
    return np.clip(np.array([observation[0], observation[1], 0.0]) * 2.0, -1.0, 1.0)


def test_the_gymnasium_env_passes_gymnasiums_checker_without_a_warning():
    env = gymnasium.make(f"clusterspace.envs:{CLUSTER_ENV_ID}").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []
    assert env.action_space.shape == (3,)
    # Goal offset 2, theta_c 2, the pair's d, phi1, phi2, and four obstacle slots of 3.
    assert env.observation_space.shape == (4 + 3 + 4 * 3,)


def test_the_pettingzoo_env_passes_pettingzoos_parallel_api_test():
    env = ClusterParallelEnv(episode_s=10.0)
    assert env.possible_agents == ["west", "east"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=100)
    assert [str(w.message) for w in caught] == []
    # The episode ran to its end: every agent truncated at 10 s or arrived.
    assert env.agents == []


def run_episode(env, seed, steps=40):
    observation, _ = env.reset(seed=seed)
    observations, rewards = [observation], []
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(towards_goal(observation))
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


def test_a_seed_gives_the_same_episode_twice():
    env = ClusterEnv()
    first = run_episode(env, seed=21)
    again = run_episode(env, seed=21)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    # Another seed, other sensor noise: another episode.
    other = run_episode(env, seed=22)
    assert not np.array_equal(first[0], other[0])
    # The same for the parallel env.
    parallel = ClusterParallelEnv()

    def parallel_episode(seed):
        observations, _ = parallel.reset(seed=seed)
        trace = []
        for _ in range(20):
            actions = {a: towards_goal(observations[a]) for a in parallel.agents}
            observations, rewards, *_ = parallel.step(actions)
            trace.append(np.concatenate([observations[a] for a in sorted(observations)]))
        return np.array(trace)

    np.testing.assert_array_equal(parallel_episode(5), parallel_episode(5))
    assert not np.array_equal(parallel_episode(5), parallel_episode(6))


def test_driving_to_the_goal_ends_the_episode_with_the_goals_reward():
    env = ClusterEnv(goal=(3.0, 1.0))
    observation, info = env.reset(seed=0)
    start_distance = info["distance_m"]
    total = 0.0
    for _ in range(200):
        observation, reward, terminated, truncated, info = env.step(towards_goal(observation))
        total += reward
        if terminated or truncated:
            break
    assert terminated and not truncated, info
    assert info["distance_m"] < 0.1
    assert info["reward_terms"]["goal"] == 1.0
    # The progress terms add up to the distance covered; the shape term is small.
    assert total == pytest.approx(start_distance - info["distance_m"] + 1.0, abs=0.05)


def test_a_contact_costs_the_contact_weight():
    env = ClusterEnv(PILOT_AT_POST, goal=(5.0, 2.0), reward_weights={"contact": 2.0})
    env.reset(seed=0)
    contact_terms = []
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0, 0.0]))
        contact_terms.append(info["reward_terms"]["contact"])
        if terminated or truncated:
            break
    assert info["collisions"] >= 1
    assert sum(contact_terms) == pytest.approx(-2.0 * info["collisions"])


def test_the_episode_is_truncated_at_its_length():
    env = ClusterEnv(episode_s=2.0, control_period_s=0.5)
    env.reset(seed=0)
    ends = [env.step(np.zeros(3))[3] for _ in range(4)]
    assert ends == [False, False, False, True]


def test_impossible_settings_are_refused():
    with pytest.raises(ValueError, match="follows a mission"):
        ClusterEnv(PILOT_AT_POST.replace(
            "mission: Pilot,", "mission: Velocity(centroid_velocity_m_s: (0.1, 0.0), d_m: 0.3),"
        ))
    with pytest.raises(ValueError, match="unknown \\['speed'\\]"):
        ClusterEnv(reward_weights={"speed": 1.0})
    with pytest.raises(TypeError, match="unknown setting.*'speed'.*max_speed_m_s"):
        ClusterEnv(speed=0.1)
    with pytest.raises(ValueError, match="control_period_s = 0"):
        ClusterEnv(control_period_s=0)
    with pytest.raises(ValueError, match="no cluster 'nobody'"):
        ClusterEnv(cluster="nobody")
    with pytest.raises(ValueError, match="missing \\['pair'\\]"):
        ClusterParallelEnv(PILOT_AT_POST)
    with pytest.raises(RuntimeError, match="before reset"):
        ClusterEnv().step(np.zeros(3))
