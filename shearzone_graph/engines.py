"""Engines: ways of finding the minimal band on a :class:`RadialCutGraph`.

Every engine solves the same problem and must reach the same cost (ties may
pick different bands of equal cost). ``scipy`` (csgraph Dijkstra) is the
reference; ``networkx`` is the transparent one for teaching; ``dag`` is a
vectorised dynamic-programming sweep for directed scenes, whose graph is
acyclic and needs no priority queue.

Tie-break: scipy and networkx return whichever equal-cost path their Dijkstra
settles first; ``dag`` prefers, at each site, the first move in the scene's
move order and the shortest vertical run. Only the cost is part of the contract.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from .band import Band, band_from_nodes
from .graph import RadialCutGraph, arc_weights
from .scene import Scene
from .strength import validate_strength

__all__ = ["Engine", "ScipyEngine", "NetworkxEngine", "DagEngine", "get_engine",
           "available_engines", "minimal_band", "EngineUnavailable"]


class EngineUnavailable(ValueError):
    """The engine cannot serve this scene (for example ``dag`` on free paths)."""


class Engine:
    """Interface of an engine. Subclasses set :attr:`name` and :meth:`solve`.

    ``unsupported(scene)`` returns ``None`` if the engine can serve the scene,
    else a sentence saying why not. ``solve(graph)`` returns a :class:`Band`.
    Engines that keep state between bands (``incremental``) are told of weight
    changes through ``notify(positions)``; stateless engines ignore it.
    """

    name = "engine"

    def unsupported(self, scene: Scene) -> str | None:
        return None

    def check(self, scene: Scene) -> None:
        why = self.unsupported(scene)
        if why:
            raise EngineUnavailable(f"engine {self.name!r} cannot serve this scene: {why}")

    def solve(self, graph: RadialCutGraph) -> Band:  # pragma: no cover - interface
        raise NotImplementedError

    def notify(self, positions) -> None:
        return None


class ScipyEngine(Engine):
    """``scipy.sparse.csgraph.dijkstra`` from the source: the correctness oracle."""

    name = "scipy"

    def solve(self, graph: RadialCutGraph) -> Band:
        dist, pred = csgraph.dijkstra(graph.csr, directed=True, indices=graph.source,
                                      return_predecessors=True)
        cost = dist[graph.sink]
        if not np.isfinite(cost):
            raise RuntimeError("no path from the split point to a target "
                               "(costs overflowed to inf?)")
        nodes = []
        n = pred[graph.sink]
        while n >= 0:
            nodes.append(n)
            n = pred[n]
        nodes.reverse()
        return band_from_nodes(graph.scene, nodes, cost, self.name)


class NetworkxEngine(Engine):
    """networkx Dijkstra on the ``DiGraph`` view: slow, transparent, for teaching."""

    name = "networkx"

    def solve(self, graph: RadialCutGraph) -> Band:
        import networkx as nx

        G = graph.to_networkx()
        src = tuple(graph.scene.source)
        cost, path = nx.single_source_dijkstra(G, src, target="sink", weight="weight")
        path = path[:-1]  # drop the super-sink
        nodes = graph.scene.node(np.array([p[0] for p in path]), np.array([p[1] for p in path]))
        return band_from_nodes(graph.scene, nodes, cost, self.name)


class DagEngine(Engine):
    """Anti-diagonal sweep for directed scenes: dynamic programming on a DAG.

    Every directed move ``(dr, dh)`` (``dr <= 0 <= dh``) raises the anti-diagonal
    index ``d = (R_s - r) + h`` by ``|dr| + dh >= 1``, so diagonals are settled in
    order, each from earlier ones only: one vectorised min over the moves per
    diagonal and no priority queue. Each site's cost is ``D[pred] + w`` in a
    single addition, as in Dijkstra, so no running sums (and no cancellation
    between them) enter the result.
    """

    name = "dag"

    def unsupported(self, scene: Scene) -> str | None:
        if scene.paths != "directed":
            return "it needs paths='directed' (a free lattice has cycles; use 'scipy')"
        return None

    def solve(self, graph: RadialCutGraph) -> Band:
        scene = graph.scene
        self.check(scene)
        return _dag_band(scene, graph.strength, self.name)


def _dag_band(scene: Scene, U: np.ndarray, name: str) -> Band:
    rs, H = scene.split_radius, scene.fill_height
    n_h = H + 1
    n_d = rs + H + 1
    moves = [tuple(map(int, m)) for m in scene.moves]
    r = np.arange(rs + 1)[:, None]
    h = np.arange(n_h)[None, :]
    dgrid = np.broadcast_to((rs - r) + h, (rs + 1, n_h))
    hgrid = np.broadcast_to(h, (rs + 1, n_h))
    live = ~scene.target_mask()
    # Skewed weights: Wsk[i][d, h] = weight of move i into the site on diagonal d at height h.
    Wsk = []
    for dr, dh in moves:
        W = np.full((rs + 1, n_h), np.inf)
        ar = -dr
        ut = U[ar:, : n_h - dh]
        uh = U[: rs + 1 - ar, dh:]
        w = arc_weights(scene.cost_rule, ut, uh, float(np.hypot(dr, dh)))
        W[: rs + 1 - ar, dh:] = np.where(live[ar:, : n_h - dh], w, np.inf)
        S = np.full((n_d, n_h), np.inf)
        S[dgrid, hgrid] = W
        Wsk.append(S)
    lags = [(-dr) + dh for dr, dh in moves]
    D = np.full((n_d, n_h), np.inf)
    M = np.zeros((n_d, n_h), dtype=np.int8)
    D[0, 0] = 0.0
    idx = np.arange(n_h)
    cand = np.empty((len(moves), n_h))
    for d in range(1, n_d):
        cand.fill(np.inf)
        for i, (dr, dh) in enumerate(moves):
            dp = d - lags[i]
            if dp >= 0:
                np.add(D[dp, : n_h - dh], Wsk[i][d, dh:], out=cand[i, dh:])
        m = np.argmin(cand, axis=0)
        M[d] = m
        D[d] = cand[m, idx]
    # Back to [r, h] and pick the cheapest target.
    Drh = D[dgrid, hgrid]
    Dt = np.where(scene.target_mask(), Drh, np.inf)
    t = int(np.argmin(Dt))
    r0, h0 = divmod(t, n_h)
    cost = Dt[r0, h0]
    if not np.isfinite(cost):
        raise RuntimeError("no path from the split point to a target (costs overflowed?)")
    path = [(r0, h0)]
    rr, hh = r0, h0
    while (rr, hh) != (rs, 0):
        dr, dh = moves[int(M[(rs - rr) + hh, hh])]
        rr, hh = rr - dr, hh - dh
        path.append((rr, hh))
    path.reverse()
    nodes = scene.node(*np.array(path).T)
    return band_from_nodes(scene, nodes, cost, name)


_ENGINES = {"scipy": ScipyEngine, "networkx": NetworkxEngine, "dag": DagEngine}


def register_engine(name: str, factory) -> None:
    """Make an engine class (or factory returning an :class:`Engine`) available by name."""
    _ENGINES[name] = factory


def available_engines() -> list[str]:
    """Names accepted by ``engine=``."""
    return sorted(_ENGINES)


def get_engine(engine) -> Engine:
    """An :class:`Engine` from a name or an instance; unknown names raise ``ValueError``."""
    if isinstance(engine, Engine):
        return engine
    try:
        return _ENGINES[engine]()
    except KeyError:
        raise ValueError(f"engine must be one of {', '.join(map(repr, available_engines()))}; "
                         f"got {engine!r}") from None
    except TypeError:
        raise ValueError(f"engine must be a name or an Engine, got {engine!r}") from None


def minimal_band(scene: Scene, strength, engine="scipy") -> Band:
    """The instantaneous shear band of one strength field.

    Parameters
    ----------
    scene : Scene
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]`` (finite, >= 0).
    engine : str or Engine
        ``"scipy"`` (reference), ``"networkx"``, ``"dag"`` (directed scenes) or
        any registered engine.

    Returns
    -------
    Band

    Examples
    --------
    >>> from shearzone_graph import Scene, strength_field
    >>> s = Scene(split_radius=6, fill_height=2, disorder=1.0)
    >>> b = minimal_band(s, strength_field(s, rng=0))
    >>> b.kind, b.end, round(b.cost, 6)
    ('open', (6, 2), 54.0)
    """
    eng = get_engine(engine)
    eng.check(scene)
    u = validate_strength(scene, strength)
    return eng.solve(RadialCutGraph(scene, u))
