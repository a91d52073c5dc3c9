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
    """Column sweep for directed scenes: dynamic programming on a DAG.

    Directed moves never increase r, so columns are settled from ``r = R_s``
    down to the axis. Within a column the only move is ``(0, +1)``, and the
    recurrence ``D[h] = min(A[h], D[h-1] + w[h])`` is a min-plus prefix scan:
    with ``C`` the running sum of the vertical weights,
    ``D = C + minimum.accumulate(A - C)``, one numpy call per column.
    """

    name = "dag"

    def unsupported(self, scene: Scene) -> str | None:
        if scene.paths != "directed":
            return "it needs paths='directed' (a free lattice has cycles; use 'scipy')"
        return None

    def solve(self, graph: RadialCutGraph) -> Band:
        scene = graph.scene
        self.check(scene)
        D, K, M, incoming = _dag_sweep(scene, graph.strength)
        targets = scene.target_mask()
        Dt = np.where(targets, D, np.inf)
        t = int(np.argmin(Dt))
        r, h = divmod(t, scene.fill_height + 1)
        cost = Dt[r, h]
        if not np.isfinite(cost):
            raise RuntimeError("no path from the split point to a target (costs overflowed?)")
        # Backtrack: vertical run down to K[r, h], then the recorded move.
        rs = scene.split_radius
        path = [(r, h)]
        while (r, h) != (rs, 0):
            k = int(K[r, h])
            for hh in range(h - 1, k - 1, -1):
                path.append((r, hh))
            h = k
            if (r, h) == (rs, 0):
                break
            dr, dh = incoming[int(M[r, h])]
            r, h = r - dr, h - dh
            path.append((r, h))
        path.reverse()
        nodes = scene.node(*np.array(path).T)
        return band_from_nodes(scene, nodes, cost, self.name)


def _dag_sweep(scene: Scene, U: np.ndarray):
    """Costs ``D[r, h]`` from the source over directed paths, with back-pointers.

    ``K[r, h]``: the height where the vertical run ending at ``(r, h)`` starts;
    ``M[r, k]``: which non-vertical move (index into ``incoming``) enters ``(r, k)``.
    """
    n_r, n_h = scene.shape
    rs = scene.split_radius
    rule = scene.cost_rule
    moves = [tuple(m) for m in scene.moves]
    incoming = [m for m in moves if m[0] < 0]            # from columns r - dr
    # Vertical weights into (r, h) from (r, h - 1); tails at h - 1 <= H - 1 are live for r >= 1.
    wv = np.full((n_r, n_h), np.inf)
    wv[:, 1:] = arc_weights(rule, U[:, :-1], U[:, 1:], 1.0)
    C = np.zeros((n_r, n_h))
    np.cumsum(wv[:, 1:], axis=1, out=C[:, 1:])
    # Weights into (r, h) for each non-vertical move, inf where the tail is off
    # the lattice or is a target (targets are absorbing).
    live = ~scene.target_mask()
    Win = []
    for dr, dh in incoming:
        W = np.full((n_r, n_h), np.inf)
        dl = float(np.hypot(dr, dh))
        ut = U[-dr:, : n_h - dh]
        uh = U[: n_r + dr, dh:]
        w = arc_weights(rule, ut, uh, dl)
        w = np.where(live[-dr:, : n_h - dh], w, np.inf)
        W[: n_r + dr, dh:] = w
        Win.append(W)
    D = np.full((n_r, n_h), np.inf)
    K = np.zeros((n_r, n_h), dtype=np.int32)
    M = np.zeros((n_r, n_h), dtype=np.int8)
    idx = np.arange(n_h)
    # Source column: only the vertical run up from the split point.
    D[rs] = C[rs] - C[rs, 0]
    cand = np.empty((len(incoming), n_h))
    for r in range(rs - 1, -1, -1):
        cand.fill(np.inf)
        for i, (dr, dh) in enumerate(incoming):
            rt = r - dr
            if rt > rs:
                continue
            cand[i, dh:] = D[rt, : n_h - dh] + Win[i][r, dh:]
        m = np.argmin(cand, axis=0)
        A = cand[m, idx]
        M[r] = m
        if r == 0:
            D[0] = A          # the axis is all target: no vertical moves
            K[0] = idx
            continue
        v = A - C[r]
        run = np.minimum.accumulate(v)
        D[r] = C[r] + run
        # Latest k <= h attaining the running minimum: the shortest vertical run.
        K[r] = np.maximum.accumulate(np.where(v <= run, idx, 0))
    return D, K, M, incoming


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
