"""Learning environments over the simulator, in their ecosystems' conventions:

- ``ClusterEnv``, a Gymnasium ``Env`` in which the agent drives one pilot cluster's
  reference towards a goal;
- ``ClusterParallelEnv``, a PettingZoo ``ParallelEnv`` with one agent per pilot cluster.

They need ``gymnasium`` (and ``pettingzoo`` for the second):
``pip install "./crates/clusterspace-py[envs]"``. ``ClusterEnv`` is registered as
``clusterspace/Cluster-v0`` (``gymnasium.make``) once this module is imported.

**The agent's cluster** is a cluster whose scene gives it ``mission: Pilot``: its
controller (gains, the avoidance law, the safety layer, as the scene sets them) tracks a
reference that the action moves.

**Action**: three numbers in [-1, 1]: the reference's centroid velocity along world x and
y, as fractions of ``max_speed_m_s``, and theta_c's rate, as a fraction of
``max_turn_rad_s`` (theta_c in its own sense, docs/conventions.md). The shape variables'
rates are held at 0, so the reference keeps the shape the cluster starts in. An action is
held for ``control_period_s`` of simulated time (whole physics ticks).

**Observation**: a float32 vector, from what the cluster's sensing gives (its measured
cluster variables; the true ones until its sensors give a first estimate), clipped to the
space's bounds:

- the goal minus the centroid, x and y, m;
- cos and sin of theta_c;
- each shape variable minus its value at the start (m for lengths, rad for angles; for a
  pair ``d``, ``phi1``, ``phi2``);
- the ``obstacle_slots`` obstacle points nearest the centroid among those the cluster's
  robots saw at its controller's last update (none when the scene's avoidance is off):
  x and y from the measured centroid, m, and 1; empty slots are 0, 0, 0.

**Reward**, from ground truth, each step: ``progress * (distance before - distance
after)`` (the true centroid's distance to the goal, m) ``- shape * shape_error_m *
control_period_s`` (the largest distance from a robot to its place in the reference's
shape) ``- contact * new contact starts`` of the cluster's robots ``+ goal`` on the step
it arrives; the weights are ``reward_weights`` (each 1 by default).

**Termination**: arriving (the true centroid within ``goal_tolerance_m`` of the goal), or
the run halting at a number that is not finite (``info["halt"]`` says where).
**Truncation**: ``episode_s`` of simulated time.

**Seeding**: ``reset(seed=...)`` seeds the environment's ``np_random``, which draws the
sensors' noise seed for the episode: the same seed and actions give the same episode.
``options={"goal": (x, y)}`` moves the goal (a dict by agent for the parallel env).
"""

from __future__ import annotations

import functools
import inspect
import math

import numpy as np

from ._native import Sim

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as missing:  # pragma: no cover - the message is the point
    raise ImportError(
        "clusterspace.envs needs gymnasium: pip install gymnasium "
        '(or pip install "./crates/clusterspace-py[envs]")'
    ) from missing

__all__ = [
    "CLUSTER_ENV_ID",
    "ClusterEnv",
    "ClusterParallelEnv",
    "DEFAULT_SCENE",
    "DEFAULT_GOAL",
    "DEFAULT_PARALLEL_SCENE",
    "DEFAULT_PARALLEL_GOALS",
]

#: A pilot pair of omnibots under the overhead camera (as in the paper's IV.B), to drive
#: through three posts of a 6 m x 4 m room to ``DEFAULT_GOAL``.
DEFAULT_SCENE = """
Scene(
    name: "pilot_posts",
    description: "A pilot pair of omnibots to drive through three posts",
    seed: 1,
    duration_s: 60.0,
    physics_rate_hz: 240.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0), floor_friction: 0.8),
    obstacles: [
        (name: "post_a", shape: Circle(radius_m: 0.05), position: (2.5, 2.3)),
        (name: "post_b", shape: Circle(radius_m: 0.05), position: (3.6, 1.2)),
        (name: "post_c", shape: Circle(radius_m: 0.05), position: (3.6, 2.8)),
    ],
    robots: [
        (name: "omni1", chassis: "omnibot", pose: (x: 0.8, y: 2.2, heading_deg: 0.0)),
        (name: "omni2", chassis: "omnibot", pose: (x: 0.8, y: 1.8, heading_deg: 0.0)),
    ],
    clusters: [(
        name: "pair",
        robots: ["omni1", "omni2"],
        mission: Pilot,
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.3, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
        avoidance: (gain: 0.003, exponent: 2.0, angular: Normalised(gain: 1.0), detection_radius_m: 0.6),
        sensing: (robots: Vision, obstacles: Vision),
    )],
)
"""

#: Where ``DEFAULT_SCENE``'s pair is to go, (x, y) m.
DEFAULT_GOAL = (5.2, 2.0)

#: Two pilot pairs that swap ends of a 6 m x 4 m room, with a post between them.
DEFAULT_PARALLEL_SCENE = """
Scene(
    name: "pilot_swap",
    description: "Two pilot pairs of omnibots swap ends of a room",
    seed: 1,
    duration_s: 60.0,
    physics_rate_hz: 240.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0), floor_friction: 0.8),
    obstacles: [(name: "post", shape: Circle(radius_m: 0.05), position: (3.0, 2.0))],
    robots: [
        (name: "w1", chassis: "omnibot", pose: (x: 0.8, y: 1.9, heading_deg: 0.0)),
        (name: "w2", chassis: "omnibot", pose: (x: 0.8, y: 1.5, heading_deg: 0.0)),
        (name: "e1", chassis: "omnibot", pose: (x: 5.2, y: 2.1, heading_deg: 180.0)),
        (name: "e2", chassis: "omnibot", pose: (x: 5.2, y: 2.5, heading_deg: 180.0)),
    ],
    clusters: [
        (
            name: "west",
            robots: ["w1", "w2"],
            mission: Pilot,
            controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.3, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
            avoidance: (gain: 0.003, exponent: 2.0, angular: Normalised(gain: 1.0), detection_radius_m: 0.6),
            sensing: (robots: Vision, obstacles: Vision),
        ),
        (
            name: "east",
            robots: ["e1", "e2"],
            mission: Pilot,
            controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.3, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
            avoidance: (gain: 0.003, exponent: 2.0, angular: Normalised(gain: 1.0), detection_radius_m: 0.6),
            sensing: (robots: Vision, obstacles: Vision),
        ),
    ],
)
"""

#: Where ``DEFAULT_PARALLEL_SCENE``'s pairs are to go, by name, (x, y) m.
DEFAULT_PARALLEL_GOALS = {"west": (5.2, 1.7), "east": (0.8, 2.3)}

_REWARD_WEIGHTS = {"progress": 1.0, "shape": 1.0, "contact": 1.0, "goal": 1.0}
_POSE_VARIABLES = ("xc", "yc", "theta_c")


class _Settings:
    """What both environments are built with, checked once."""

    def __init__(
        self,
        scene,
        *,
        control_period_s=0.25,
        episode_s=60.0,
        max_speed_m_s=0.2,
        max_turn_rad_s=0.5,
        goal_tolerance_m=0.1,
        obstacle_slots=4,
        reward_weights=None,
        **unknown,
    ):
        if unknown:
            parameters = inspect.signature(_Settings).parameters.values()
            known = [p.name for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY]
            raise TypeError(f"unknown setting(s) {sorted(unknown)}; the settings are {known}")
        for label, value in (
            ("control_period_s", control_period_s),
            ("episode_s", episode_s),
            ("max_speed_m_s", max_speed_m_s),
            ("max_turn_rad_s", max_turn_rad_s),
            ("goal_tolerance_m", goal_tolerance_m),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{label} = {value}: give a finite number above 0")
        if int(obstacle_slots) != obstacle_slots or obstacle_slots < 0:
            raise ValueError(f"obstacle_slots = {obstacle_slots}: give a whole number, 0 or more")
        weights = dict(_REWARD_WEIGHTS)
        unknown = set(reward_weights or {}) - set(weights)
        if unknown:
            raise ValueError(
                f"reward_weights: unknown {sorted(unknown)}; the weights are {sorted(weights)}"
            )
        weights.update(reward_weights or {})
        self.scene = scene
        self.sim = Sim.from_scene(scene)
        self.ticks = max(1, round(control_period_s * self.sim.physics_rate_hz))
        self.control_period_s = self.ticks / self.sim.physics_rate_hz
        self.episode_s = episode_s
        self.max_speed_m_s = max_speed_m_s
        self.max_turn_rad_s = max_turn_rad_s
        self.goal_tolerance_m = goal_tolerance_m
        self.obstacle_slots = int(obstacle_slots)
        self.weights = weights
        (x0, y0), (x1, y1) = self.sim.world_bounds
        self.diagonal_m = math.hypot(x1 - x0, y1 - y0)


class _Pilot:
    """One pilot cluster driven by normalised actions: its spaces, observation, reward."""

    def __init__(self, settings, observation, index, goal):
        cluster = observation["clusters"][index]
        self.settings = settings
        self.index = index
        self.name = cluster["name"]
        variables = cluster["variables"]
        missing = [v for v in _POSE_VARIABLES if v not in variables]
        if missing:
            raise ValueError(f"cluster {self.name!r} has no {missing}; its are {variables}")
        self.pose = [variables.index(v) for v in _POSE_VARIABLES]
        self.shape = [k for k in range(len(variables)) if k not in self.pose]
        self.angles = [variables[k].startswith(("theta", "phi", "beta")) for k in self.shape]
        self.dimension = len(variables)
        self.goal = _goal(goal, self.name)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        slots = settings.obstacle_slots
        reach = settings.diagonal_m
        low = [-reach, -reach, -1.0, -1.0]
        low += [-2.0 * math.pi if a else -reach for a in self.angles]
        low += [-reach, -reach, 0.0] * slots
        self.low = np.array(low, dtype=np.float32)
        self.high = np.array([-v if v < 0 else 1.0 for v in low], dtype=np.float32)
        self.observation_space = spaces.Box(self.low, self.high, dtype=np.float32)

    def begin(self, observation):
        """Takes the start of an episode: the start shape, the distance, the contacts."""
        cluster = observation["clusters"][self.index]
        self.start_shape = cluster["true"][self.shape].copy()
        self.distance_m = self._distance(cluster)
        self.collisions = cluster["collisions"]
        self.arrived = False

    def rates(self, action):
        """The reference rates for a normalised action."""
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -1.0, 1.0)
        rates = [0.0] * self.dimension
        s = self.settings
        rates[self.pose[0]] = float(action[0]) * s.max_speed_m_s
        rates[self.pose[1]] = float(action[1]) * s.max_speed_m_s
        rates[self.pose[2]] = float(action[2]) * s.max_turn_rad_s
        return rates

    def observe(self, observation):
        """The observation vector."""
        cluster = observation["clusters"][self.index]
        values = cluster["measured"] if cluster["measured"] is not None else cluster["true"]
        xc, yc, theta_c = (values[k] for k in self.pose)
        shape = values[self.shape] - self.start_shape
        for k, angle in enumerate(self.angles):
            if angle:
                shape[k] = math.remainder(shape[k], 2.0 * math.pi)
        slots = np.zeros((self.settings.obstacle_slots, 3))
        if self.settings.obstacle_slots and cluster["obstacle_points"]:
            points = np.concatenate(cluster["obstacle_points"]) - (xc, yc)
            nearest = points[np.argsort(np.hypot(points[:, 0], points[:, 1]))]
            nearest = nearest[: self.settings.obstacle_slots]
            slots[: len(nearest), :2] = nearest
            slots[: len(nearest), 2] = 1.0
        vector = np.concatenate(
            (
                [self.goal[0] - xc, self.goal[1] - yc, math.cos(theta_c), math.sin(theta_c)],
                shape,
                slots.ravel(),
            )
        )
        return np.clip(vector, self.low, self.high).astype(np.float32)

    def reward(self, observation):
        """This step's reward and its terms; marks arrival."""
        cluster = observation["clusters"][self.index]
        distance = self._distance(cluster)
        contacts = cluster["collisions"] - self.collisions
        arrived = distance < self.settings.goal_tolerance_m and not self.arrived
        w = self.settings.weights
        terms = {
            "progress": w["progress"] * (self.distance_m - distance),
            "shape": -w["shape"] * cluster["shape_error_m"] * self.settings.control_period_s,
            "contact": -w["contact"] * contacts,
            "goal": w["goal"] if arrived else 0.0,
        }
        self.distance_m = distance
        self.collisions = cluster["collisions"]
        self.arrived = self.arrived or arrived
        return float(sum(terms.values())), terms

    def info(self, observation):
        """The step's facts beside the observation."""
        cluster = observation["clusters"][self.index]
        return {
            "time_s": observation["time_s"],
            "distance_m": self.distance_m,
            "shape_error_m": cluster["shape_error_m"],
            "collisions": cluster["collisions"],
            "status": cluster["status"],
        }

    def _distance(self, cluster):
        true = cluster["true"]
        return math.hypot(self.goal[0] - true[self.pose[0]], self.goal[1] - true[self.pose[1]])


def _goal(goal, name):
    try:
        x, y = (float(v) for v in goal)
    except (TypeError, ValueError):
        raise ValueError(f"goal of {name!r}: give (x, y) in metres, not {goal!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"goal of {name!r}: ({x}, {y}) is not finite")
    return (x, y)


def _cluster_index(observation, cluster, scene_name):
    clusters = observation["clusters"]
    names = [c["name"] for c in clusters]
    if isinstance(cluster, str):
        if cluster not in names:
            raise ValueError(f"scene {scene_name!r} has no cluster {cluster!r}; its are {names}")
        return names.index(cluster)
    if not 0 <= cluster < len(clusters):
        raise ValueError(
            f"cluster {cluster}: scene {scene_name!r} has {len(clusters)} cluster(s), {names}"
        )
    return int(cluster)


def _advance(sim, ticks):
    """Steps `sim` `ticks` ticks: its observation after, and where it halted (or None)."""
    try:
        sim.step(ticks)
    except RuntimeError as halted:
        return sim.observe(), str(halted)
    return sim.observe(), None


def _pilot_indices(sim):
    """The clusters of `sim` a pilot drives (set_reference takes them)."""
    return [k for k, c in enumerate(sim.observe()["clusters"]) if c["pilot"]]


class ClusterEnv(gymnasium.Env):
    """One pilot cluster of a scene driven towards a goal (module docs: action,
    observation, reward, termination, seeding).

    ``scene`` is a scene's path or text (``DEFAULT_SCENE``); ``cluster`` its index or
    name, a cluster with ``mission: Pilot``; ``goal`` (x, y) m. The settings, by keyword:
    ``control_period_s`` (0.25), ``episode_s`` (60), ``max_speed_m_s`` (0.2),
    ``max_turn_rad_s`` (0.5), ``goal_tolerance_m`` (0.1), ``obstacle_slots`` (4) and
    ``reward_weights`` (a dict of ``progress``, ``shape``, ``contact``, ``goal``; each 1).
    """

    metadata = {"render_modes": []}

    def __init__(self, scene=DEFAULT_SCENE, cluster=0, goal=DEFAULT_GOAL, **settings):
        self._settings = _Settings(scene, **settings)
        sim = self._settings.sim
        observation = sim.observe()
        index = _cluster_index(observation, cluster, sim.name)
        if index not in _pilot_indices(sim):
            raise ValueError(
                f"cluster {observation['clusters'][index]['name']!r} of scene {sim.name!r} "
                "follows a mission; give it `mission: Pilot` in the scene to drive it"
            )
        self._pilot = _Pilot(self._settings, observation, index, goal)
        self.action_space = self._pilot.action_space
        self.observation_space = self._pilot.observation_space
        self._sim = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options and "goal" in options:
            self._pilot.goal = _goal(options["goal"], self._pilot.name)
        noise_seed = int(self.np_random.integers(0, 2**63))
        self._sim = Sim.from_scene(self._settings.scene, seed=noise_seed)
        observation = self._sim.observe()
        self._pilot.begin(observation)
        return self._pilot.observe(observation), self._pilot.info(observation)

    def step(self, action):
        if self._sim is None:
            raise RuntimeError("ClusterEnv.step before reset: call reset() first")
        self._sim.set_reference(self._pilot.index, self._pilot.rates(action))
        observation, halt = _advance(self._sim, self._settings.ticks)
        reward, terms = self._pilot.reward(observation)
        info = self._pilot.info(observation)
        info["reward_terms"] = terms
        if halt is not None:
            info["halt"] = halt
        terminated = self._pilot.arrived or halt is not None
        truncated = not terminated and observation["time_s"] >= self._settings.episode_s - 1e-9
        return self._pilot.observe(observation), reward, terminated, truncated, info

    @property
    def sim(self):
        """The episode's ``Sim`` (``None`` before the first reset)."""
        return self._sim


#: ``ClusterEnv``'s id in Gymnasium's registry: ``gymnasium.make(CLUSTER_ENV_ID, **kwargs)``.
CLUSTER_ENV_ID = "clusterspace/Cluster-v0"
if CLUSTER_ENV_ID not in gymnasium.registry:
    gymnasium.register(id=CLUSTER_ENV_ID, entry_point="clusterspace.envs:ClusterEnv")


try:
    from pettingzoo import ParallelEnv as _ParallelEnv
except ImportError:  # pragma: no cover - only the parallel env needs it
    _ParallelEnv = None


def _parallel_base():
    if _ParallelEnv is None:
        raise ImportError(
            "ClusterParallelEnv needs pettingzoo: pip install pettingzoo "
            '(or pip install "./crates/clusterspace-py[envs]")'
        )
    return _ParallelEnv


class ClusterParallelEnv(_ParallelEnv or object):
    """Every pilot cluster of a scene an agent (named by its cluster), all stepping at
    once, each towards its goal (``goals``: a dict by name of (x, y) m); each agent's
    action, observation, reward and termination as ``ClusterEnv``'s, its reward counting
    its own robots' contacts, its settings ``ClusterEnv``'s. An agent that arrives leaves
    the episode and its cluster holds where it is.
    """

    metadata = {"name": "clusterspace_parallel_v0", "render_modes": []}

    def __init__(self, scene=DEFAULT_PARALLEL_SCENE, goals=None, **settings):
        _parallel_base()
        self._settings = _Settings(scene, **settings)
        sim = self._settings.sim
        observation = sim.observe()
        pilots = _pilot_indices(sim)
        if not pilots:
            raise ValueError(
                f"scene {sim.name!r} has no cluster with `mission: Pilot`: give the agents' "
                "clusters that mission"
            )
        names = [observation["clusters"][k]["name"] for k in pilots]
        if goals is None:
            goals = DEFAULT_PARALLEL_GOALS if scene is DEFAULT_PARALLEL_SCENE else {}
        missing = [n for n in names if n not in goals]
        if missing:
            raise ValueError(f"goals: give (x, y) for every pilot cluster; missing {missing}")
        self._pilots = {
            name: _Pilot(self._settings, observation, k, goals[name])
            for name, k in zip(names, pilots)
        }
        self.possible_agents = names
        self.agents = []
        self._sim = None
        self._np_random = np.random.default_rng()

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._pilots[agent].observation_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._pilots[agent].action_space

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
        for name, goal in ((options or {}).get("goal") or {}).items():
            self._pilots[name].goal = _goal(goal, name)
        noise_seed = int(self._np_random.integers(0, 2**63))
        self._sim = Sim.from_scene(self._settings.scene, seed=noise_seed)
        self.agents = list(self.possible_agents)
        observation = self._sim.observe()
        for pilot in self._pilots.values():
            pilot.begin(observation)
        return (
            {a: self._pilots[a].observe(observation) for a in self.agents},
            {a: self._pilots[a].info(observation) for a in self.agents},
        )

    def step(self, actions):
        if self._sim is None:
            raise RuntimeError("ClusterParallelEnv.step before reset: call reset() first")
        for agent in self.agents:
            pilot = self._pilots[agent]
            if agent in actions:
                self._sim.set_reference(pilot.index, pilot.rates(actions[agent]))
        observation, halt = _advance(self._sim, self._settings.ticks)
        over = observation["time_s"] >= self._settings.episode_s - 1e-9
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in self.agents:
            pilot = self._pilots[agent]
            rewards[agent], terms = pilot.reward(observation)
            observations[agent] = pilot.observe(observation)
            infos[agent] = pilot.info(observation)
            infos[agent]["reward_terms"] = terms
            if halt is not None:
                infos[agent]["halt"] = halt
            terminations[agent] = pilot.arrived or halt is not None
            truncations[agent] = over and not terminations[agent]
        for agent in list(self.agents):
            if terminations[agent] or truncations[agent]:
                pilot = self._pilots[agent]
                self._sim.set_reference(pilot.index, [0.0] * pilot.dimension)
                self.agents.remove(agent)
        return observations, rewards, terminations, truncations, infos

    @property
    def sim(self):
        """The episode's ``Sim`` (``None`` before the first reset)."""
        return self._sim
