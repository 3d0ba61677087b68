"""Open-loop replay of plans: a time-stepping LCP simulator and the terrain it owns.

* :mod:`.lcp`: Lemke's method for LCP(M, q);
* :mod:`.simulator`: :class:`Simulator`, :func:`replay`, :func:`replay_many`,
  :class:`ReplayResult`;
* :mod:`.terrain`: :class:`Terrain`, :func:`terrain_set`, :func:`sample_terrains`;
* :mod:`.commands`: ``erm-plan replay``.

A leaf: it imports the robots (:mod:`erm_planner.robots`) and the plan results, never
the study (:mod:`erm_planner.study`, which uses it) nor the ROS nodes.
Names are imported lazily (on first use), so importing the package is cheap.
"""

_EXPORTS = {
    "lemke": "lcp", "LCPStatus": "lcp", "complementarity_residual": "lcp",
    "Simulator": "simulator", "ReplayResult": "simulator", "replay": "simulator",
    "replay_many": "simulator", "get_simulator": "simulator", "error_stats": "simulator",
    "read_replays": "simulator", "write_replays": "simulator",
    "Terrain": "terrain", "terrain_set": "terrain", "sample_terrains": "terrain",
    "nominal_terrain": "terrain", "parse_values": "terrain",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
