"""The clusterspace simulator driven from Python.

``Sim.from_scene(path_or_text, seed=None)`` spawns a world from a scene file or its text;
``step(n)``, ``run_for(seconds)``, ``set_reference(cluster, rates)`` (a pilot cluster's
reference rates), ``observe()`` (numpy arrays: robots, cluster variables, commands, the
obstacle points seen) and ``report()`` (the JSON report's dict) drive and read it.
``VecSim(scene_or_scenes, n)`` steps a batch of independent worlds in parallel in Rust.
``clusterspace.envs`` has a Gymnasium and a PettingZoo environment over them (it needs
``gymnasium`` and ``pettingzoo``). A scene that does not check raises ``SceneError`` with
the checker's file:line:column messages. docs/python.md in the repository has it all.
"""

from ._native import SceneError, Sim, VecSim

__all__ = ["SceneError", "Sim", "VecSim"]
