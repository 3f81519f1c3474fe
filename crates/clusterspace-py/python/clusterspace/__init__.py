"""The clusterspace simulator driven from Python.

``Sim.from_scene(path_or_text)`` spawns a world from a scene file or its text;
``step(n)``, ``run_for(seconds)``, ``set_reference(cluster, rates)`` (a pilot cluster's
reference rates), ``observe()`` (numpy arrays) and ``report()`` (the JSON report's dict)
drive and read it. A scene that does not check raises
``SceneError`` with the checker's file:line:column messages.
"""

from ._native import SceneError, Sim, VecSim

__all__ = ["SceneError", "Sim", "VecSim"]
