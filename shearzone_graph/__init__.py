"""shearzone-graph: the lattice model of wide shear zones in split-bottom granular flow.

Reference implementation of Torok, Unger, Kertesz and Wolf, Phys. Rev. E 75,
011305 (2007): the instantaneous shear band is the minimal-cost path on a
random, self-organised strength field; the shear zone is the ensemble average.

The names below are the public face, by topic; each is loaded on first use
(PEP 562), so ``import shearzone_graph`` is quick and a script pays only for
what it touches. Everything else lives in the module named for what it holds
(``shearzone_graph.observables``, ``shearzone_graph.stats`` ...).

Examples
--------
>>> import shearzone_graph as szg
>>> s = szg.Scene(split_radius=10, fill_height=5)
>>> szg.minimal_band(s, szg.strength_field(s, rng=1)).sites[0].tolist()
[10, 0]
"""

from __future__ import annotations

import importlib
import warnings

from ._version import __version__

# The public names by topic: name -> module that defines it.
_TOPICS = {
    "The model: a scene and its strengths": {
        "Scene": "scene", "strength_field": "strength", "validate_strength": "strength"},
    "One band: the graph, the band, the engines": {
        "RadialCutGraph": "graph", "Band": "band", "path_cost": "band",
        "minimal_band": "engines", "get_engine": "engines", "available_engines": "engines",
        "register_engine": "engines", "Engine": "engines", "EngineUnavailable": "engines"},
    "The dynamics and what it measures": {
        "simulate": "dynamics", "Simulation": "dynamics", "run_replicas": "dynamics",
        "RunOptions": "options", "SimulationResult": "analysis", "ZoneFit": "fits",
        "fit_profile": "fits"},
    "Sweeps and the result store": {
        "sweep_grid": "config", "run_sweep": "sweep", "ResultStore": "store"},
    "The alpha = 1 continuum limit": {
        "unger_curves": "continuum"},
}
_PUBLIC = {name: module for names in _TOPICS.values() for name, module in names.items()}

__all__ = sorted(_PUBLIC) + ["__version__"]

# Former top-level names: still found (with a DeprecationWarning naming their home).
_MOVED = {
    "band_from_nodes": "band", "DagEngine": "engines.dag",
    "NetworkxEngine": "engines.networkx_engine", "ScipyEngine": "engines.scipy_engine",
    "IncrementalEngine": "engines.incremental", "NumbaDagEngine": "engines.dag_numba",
    "fastest_engine": "engines", "UngerBand": "continuum", "UngerTransition": "continuum",
    "band_curve": "continuum", "discretised_band": "continuum", "small_height_gap": "continuum",
    "unger_band": "continuum", "unger_transition": "continuum", "combine_replicas": "analysis",
    "refresh_sites": "dynamics", "erf_profile": "fits", "fit_profile_blocks": "fits",
    "arc_weights": "graph", "band_omega2": "observables", "band_omega2_directed": "observables",
    "band_omega2_flood": "observables", "integrated_time": "stats", "mser_burn_in": "stats",
    "stationarity": "stats", "run_config": "config", "StoreError": "store",
    "plan_sweep": "sweep", "as_rng": "strength", "strength_from_xi": "strength",
}


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        module = _MOVED.get(name)
        if module is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        warnings.warn(f"shearzone_graph.{name} is not part of the public API; import it from "
                      f"shearzone_graph.{module}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(f".{module}", __name__), name)
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
