"""shearzone-graph: the lattice model of wide shear zones in split-bottom granular flow.

Reference implementation of Torok, Unger, Kertesz and Wolf, Phys. Rev. E 75,
011305 (2007): the instantaneous shear band is the minimal-cost path on a
random, self-organised strength field; the shear zone is the ensemble average.
"""

from ._version import __version__

from .band import Band, band_from_nodes, path_cost
from .engines import (Engine, EngineUnavailable, available_engines, fastest_engine, get_engine,
                      minimal_band, register_engine)
from .engines.dag import DagEngine
from .engines.networkx_engine import NetworkxEngine
from .engines.scipy_engine import ScipyEngine
from .continuum import (UngerBand, UngerTransition, band_curve, discretised_band,
                        small_height_gap, unger_band, unger_curves, unger_transition)
from .dynamics import (Simulation, SimulationResult, combine_replicas, refresh_sites,
                       run_replicas, simulate)
from .fits import ZoneFit, erf_profile, fit_profile, fit_profile_blocks
from .graph import RadialCutGraph, arc_weights
from .engines.incremental import IncrementalEngine
from .engines.dag_numba import NumbaDagEngine
from .observables import band_omega2, band_omega2_directed, band_omega2_flood
from .stats import integrated_time, mser_burn_in, stationarity
from .scene import Scene
from .config import run_config, sweep_grid
from .store import ResultStore, StoreError
from .sweep import plan_sweep, run_sweep
from .strength import as_rng, strength_field, strength_from_xi, validate_strength

__all__ = [
    "Band", "DagEngine", "Engine", "EngineUnavailable", "NetworkxEngine", "RadialCutGraph",
    "Scene", "ScipyEngine", "arc_weights", "as_rng", "available_engines", "band_from_nodes",
    "ResultStore", "StoreError", "plan_sweep", "run_sweep", "run_config", "sweep_grid",
    "get_engine", "fastest_engine", "IncrementalEngine", "NumbaDagEngine", "minimal_band", "path_cost", "register_engine", "strength_field",
    "strength_from_xi", "validate_strength", "__version__",
    "Simulation", "SimulationResult", "combine_replicas", "refresh_sites", "run_replicas",
    "simulate", "ZoneFit", "erf_profile", "fit_profile", "fit_profile_blocks", "band_omega2",
    "band_omega2_directed", "band_omega2_flood", "integrated_time", "mser_burn_in",
    "stationarity", "UngerBand", "UngerTransition", "band_curve", "discretised_band",
    "small_height_gap", "unger_band", "unger_curves", "unger_transition",
]
