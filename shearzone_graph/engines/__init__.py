"""Engines: ways of finding the band on a :class:`~shearzone_graph.graph.RadialCutGraph`.

Every engine returns the same band, the one the model's rule defines
(docs/model.md, "One band per field"; :mod:`shearzone_graph.band_rule`): the engines differ
only in how they compute the costs it is read from.

=============  ==========  ==========================================================
engine         paths       how
=============  ==========  ==========================================================
``scipy``      all         csgraph Dijkstra from the split point (the oracle)
``networkx``   all         networkx Dijkstra on the DiGraph view (teaching)
``dag``        directed    anti-diagonal numpy sweep
``dag-numba``  directed    compiled topological sweep (``fast`` extra)
``incremental``all         kept costs-to-go, repaired after each refresh (``fast``)
=============  ==========  ==========================================================

Engines of other distributions register through the entry-point group
``shearzone_graph.engines`` (:mod:`.registry`; examples/engine_plugin is one).

Overflow: costs are float64. A band whose cost exceeds ~1.8e308 cannot be
represented; every engine then raises a ``RuntimeError`` saying so.
"""

from .base import Engine, EngineUnavailable, ForwardField, PathOnly, ReverseField
from .identity import EngineIdentity
from .registry import (available_engines, broken_plugins, engine_class, engine_identity,
                       engines_for, fastest_engine, get_engine, minimal_band,
                       package_engines_only, register_engine, registered, reload_plugins)

__all__ = ["Engine", "EngineUnavailable", "ForwardField", "ReverseField", "PathOnly",
           "available_engines", "engine_class", "engines_for", "fastest_engine", "get_engine",
           "minimal_band", "register_engine", "registered", "reload_plugins", "EngineIdentity",
           "engine_identity", "broken_plugins", "package_engines_only"]
