"""One band step of the dynamics: solve, observe, refresh.

:func:`step` is the only place the step is written: the simulation, the
benchmarks and the tests all advance a :class:`~shearzone_graph.state.BandState`
through it. Its three parts are public too, so that a benchmark can time them
one by one:

* the engine solves the current graph for the minimal band;
* :func:`observe` adds the band to the accumulated observables and series;
* :func:`refresh` redraws the strengths the scene's refresh rule names
  (``rules.refresh_rule``), through the one strength rule
  (``rules.strength_rule``), and rewrites only the affected arcs in place.

Examples
--------
>>> from shearzone_graph import Scene
>>> from shearzone_graph.state import BandState
>>> st = BandState.new(Scene(split_radius=8, fill_height=4), seed=1)
>>> band = step(st)
>>> st.n, band.sites[0].tolist()
(1, [8, 0])
"""

from __future__ import annotations

import time

import numpy as np

from ._signals import interrupt_behind
from .band import Band
from .engines.base import EngineFailure, EngineUnavailable
from .rules import refresh_rule, strength_rule
from .state import TIE_WEIGHT, BandState

__all__ = ["step", "observe", "refresh", "share_tied_ends", "open_share"]


def share_tied_ends(acc, band: Band, weight: int = TIE_WEIGHT) -> None:
    """Add ``band`` to ``acc`` with its weight shared equally among its tied ends.

    The tie-symmetric convention of docs/model.md: a band whose final step ties
    between ``k`` targets counts ``1/k`` for each of the ``k`` equally cheap
    bands, so no side of a symmetric tie is preferred in omega, P or m.
    """
    ends = band.tied_ends
    k = len(ends)
    if weight % k:
        raise ValueError(f"band weight {weight} is not divisible by {k} tied ends")
    if k == 1:
        acc.add_band(band.sites, weight)
        return
    for t in ends:
        acc.add_band(band.with_end(t), weight // k)


def open_share(band: Band) -> float:
    """Fraction of the band's tied ends on the surface (1.0 or 0.0 without a tie)."""
    ends = band.tied_ends
    return sum(1 for t in ends if t[0] > 0) / len(ends)


def observe(state: BandState, band: Band) -> None:
    """Add ``band`` to the state's accumulated observables and per-band series."""
    if state.acc.fields:
        if state.ties == "share":
            share_tied_ends(state.acc, band)
        elif state.ties == "canonical":   # the canonical band alone: one-sided on ties
            state.acc.add_band(band.sites, TIE_WEIGHT)
        else:                             # the last tied end alone: the mirror image
            state.acc.add_band(band.with_end(band.tied_ends[-1]), TIE_WEIGHT)
    state.acc.close_band()
    state.series["cost"].append(band.cost)
    state.series["end_r"].append(band.end[0])
    state.series["end_h"].append(band.end[1])
    state.series["open_share"].append(open_share(band))
    state.series["wall"].append(int(band.touched_wall))
    for obs in state.recorders:
        for key, value in obs.record(band).items():
            state.series[key].append(value)


def refresh(state: BandState, band: Band) -> np.ndarray:
    """Redraw the strengths the refresh rule names after ``band``; returns the redrawn nodes.

    The graph's arcs into and out of those sites are rewritten in place and
    the engine is told which arcs changed (``engine.notify``).
    """
    sc = state.scene
    nodes = refresh_rule(sc.refresh).sites(sc, band.sites)
    new = state.rng.random(nodes.size)
    flat = state.xi.reshape(-1)
    live = state.live.reshape(-1)[nodes]
    # running sum of xi over live sites: O(band) per step instead of O(lattice)
    state.xi_sum += float(np.sum(new[live]) - np.sum(flat[nodes][live]))
    flat[nodes] = new
    u = strength_rule.from_xi(state.u_max.reshape(-1)[nodes], sc.disorder, new)
    state.engine.notify(state.graph.update(nodes, u))
    state.series["mean_xi"].append(state.xi_sum / state.n_live)
    return nodes


def step(state: BandState) -> Band:
    """One band: solve, observe, refresh; the state advances by one band.

    Parameters
    ----------
    state : BandState

    Returns
    -------
    Band
        The band of the strengths before the refresh.
    """
    t0 = time.perf_counter()
    try:
        band = state.engine.solve(state.graph)
    except Exception as exc:
        # named once, here: which engine failed, on which lattice, at which band
        if interrupt_behind(exc) is not None or isinstance(exc, (EngineFailure,
                                                                EngineUnavailable)):
            raise
        raise EngineFailure.of(state.engine, state.scene, exc, state.n) from exc
    t1 = time.perf_counter()
    observe(state, band)
    t2 = time.perf_counter()
    refresh(state, band)
    t3 = time.perf_counter()
    state.timings["solve"] += t1 - t0
    state.timings["observe"] += t2 - t1
    state.timings["refresh"] += t3 - t2
    state.n += 1
    name = state.engine.name
    state.engine_bands[name] = state.engine_bands.get(name, 0) + 1
    return band
