"""Engines: ways of finding the minimal band on a :class:`RadialCutGraph`.

Every engine solves the same problem and must reach the same cost (ties may
pick different bands of equal cost). ``scipy`` (csgraph Dijkstra) is the
reference; ``networkx`` is the transparent one for teaching; ``dag`` is a
vectorised dynamic-programming sweep for directed scenes, whose graph is
acyclic and needs no priority queue.

Ties. Only the cost is part of the contract (``testing.check_band`` and a
relative cost tolerance), never the node list: floating-point sums depend on
the order of addition, so what is an exact tie for one engine may be a
difference in the last bit for another. Where costs tie exactly:

* ``scipy``, ``networkx`` (and ``incremental``): a node keeps the first
  predecessor (successor) that reached its value and changes it only on a
  strict improvement; which one comes first depends on the heap's internals,
  so the choice is unspecified.
* ``dag``: the target is the first minimum in the order axis ``(0, 0..H)``,
  then surface ``(1..R_s, H)`` (the axis wins, lowest first); backtracking
  from it, each site's predecessor is the first move in ``scene.moves`` order
  whose predecessor value plus arc weight reproduces the site's value exactly.
  On an all-zero field this is the bottom row to ``(0, 0)``.
* ``dag-numba``: one sweep by decreasing ``r`` and, within a column,
  increasing ``h``, relaxing on strict improvement only: the first tail in
  sweep order wins, so among tied targets the outermost surface site wins.
  On an all-zero field this is the column ``r = R_s`` straight up.

``tests/test_extremes.py`` checks both descriptions on exact ties.

Overflow: costs are float64. A band whose cost exceeds ~1.8e308 (strengths
near the float maximum) cannot be represented; every engine then raises a
``RuntimeError`` saying that the costs overflowed, never an infinite cost.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from .band import Band, band_from_nodes
from .graph import RadialCutGraph, arc_weights
from .scene import Scene
from .strength import validate_strength

__all__ = ["Engine", "ScipyEngine", "NetworkxEngine", "DagEngine", "get_engine",
           "available_engines", "minimal_band", "EngineUnavailable", "fastest_engine",
           "register_engine"]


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
        if not np.isfinite(cost):  # networkx returns an infinite cost without complaint
            raise RuntimeError("no path from the split point to a target "
                               "(costs overflowed to inf?)")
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

    def __init__(self):
        self._ws = None

    def unsupported(self, scene: Scene) -> str | None:
        if scene.paths != "directed":
            return "it needs paths='directed' (a free lattice has cycles; use 'scipy')"
        return None

    def solve(self, graph: RadialCutGraph) -> Band:
        scene = graph.scene
        self.check(scene)
        if self._ws is None or self._ws.scene != scene:
            self._ws = _DagWorkspace(scene)
        return self._ws.band(graph.strength, self.name)


class _DagWorkspace:
    """Index maps and buffers of the DAG sweep, allocated once per scene.

    Skewed layout: row ``d`` holds the sites with ``(R_s - r) + h = d``,
    indexed by ``h``, so each predecessor diagonal is a contiguous slice.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        rs, H = scene.split_radius, scene.fill_height
        self.n_h, self.n_d = n_h, n_d = H + 1, rs + H + 1
        self.moves = [tuple(map(int, m)) for m in scene.moves]
        self.lags = [(-dr) + dh for dr, dh in self.moves]
        self.d_of = (rs - np.arange(rs + 1))[:, None] + np.arange(n_h)[None, :]
        self.h_of = np.broadcast_to(np.arange(n_h), (rs + 1, n_h))
        live = np.zeros((n_d, n_h), dtype=bool)
        live[self.d_of, self.h_of] = ~scene.target_mask()
        # inf where a tail is off the lattice or a target (targets absorb); a
        # head off the diagonal's end then gets a weight from a dead (inf) D.
        self.dead = np.where(live, 0.0, np.inf)
        self.Usk = np.zeros((n_d, n_h))
        self.tail = np.empty((n_d, n_h))
        self.head = np.empty((n_d, n_h))
        self.W = [np.full((n_d, n_h), np.inf) for _ in self.moves]
        self.P = max(dh for _, dh in self.moves)     # dead columns padding D on the left
        self.Dp = np.empty((n_d, n_h + self.P))
        self.tmp = np.empty((len(self.moves), n_h))

    def band(self, U: np.ndarray, name: str) -> Band:
        scene = self.scene
        rs, H = scene.split_radius, scene.fill_height
        n_h, n_d, moves, lags, P = self.n_h, self.n_d, self.moves, self.lags, self.P
        Usk = self.Usk
        Usk[self.d_of, self.h_of] = U
        if scene.cost_rule == "midpoint":
            # the expression of arc_weights, (u_t/2 + u_h/2) dl, with inf for dead tails
            np.multiply(Usk, 0.5, out=self.head)
            np.add(self.head, self.dead, out=self.tail)
        else:                                   # u_h dl, with inf for dead tails
            self.head[...] = Usk
            self.tail[...] = self.dead
        Wsk = self.W
        for (dr, dh), lag, W in zip(moves, lags, Wsk):
            dst = W[lag:, dh:]
            np.add(self.tail[: n_d - lag, : n_h - dh], self.head[lag:, dh:], out=dst)
            dst *= float(np.hypot(dr, dh))
        Dp = self.Dp
        Dp.fill(np.inf)
        D = Dp[:, P:]
        D[0, 0] = 0.0
        tmp = self.tmp
        minimum_reduce = np.minimum.reduce
        plan = [(i, lags[i], P - dh) for i, (dr, dh) in enumerate(moves)]
        for d in range(1, n_d):
            for i, lag, c0 in plan:
                if d >= lag:
                    np.add(Dp[d - lag, c0: c0 + n_h], Wsk[i][d], out=tmp[i])
                else:
                    tmp[i].fill(np.inf)
            minimum_reduce(tmp, 0, None, D[d])  # the ufunc method: np.min's wrapper costs more
        # Cheapest target: the axis (r = 0) and the surface (r >= 1, h = H).
        r_s = np.arange(1, rs + 1)
        cands = np.concatenate([D[rs + np.arange(n_h), np.arange(n_h)], D[rs - r_s + H, H]])
        k = int(np.argmin(cands))
        cost = cands[k]
        r0, h0 = (0, k) if k < n_h else (int(r_s[k - n_h]), H)
        if not np.isfinite(cost):
            raise RuntimeError("no path from the split point to a target (costs overflowed?)")
        # Backtrack: D[site] was formed as D[pred] + w in one addition, so the
        # predecessor reproduces it exactly; the first such move wins ties.
        path = [(r0, h0)]
        rr, hh = r0, h0
        while (rr, hh) != (rs, 0):
            d = (rs - rr) + hh
            for i, (dr, dh) in enumerate(moves):
                dp = d - lags[i]
                if dp >= 0 and hh - dh >= 0 and D[dp, hh - dh] + Wsk[i][d, hh] == D[d, hh]:
                    break
            else:  # pragma: no cover - would mean the sweep is inconsistent
                raise RuntimeError(f"DAG backtrack lost its way at {(rr, hh)}")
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
    return sorted(_ENGINES) + ["auto"]


def fastest_engine(scene: Scene) -> str:
    """The quickest engine that can serve ``scene`` here (all agree with the oracle).

    Directed scenes: ``dag-numba``, else ``dag``; free scenes: ``incremental``,
    else ``scipy``. The compiled engines need the ``fast`` extra (numba).
    """
    prefs = ["dag-numba", "dag"] if scene.paths == "directed" else ["incremental", "scipy"]
    for name in prefs:
        if name in _ENGINES and _ENGINES[name]().unsupported(scene) is None:
            return name
    return "scipy"


def get_engine(engine, scene: Scene | None = None) -> Engine:
    """An :class:`Engine` from a name or an instance; unknown names raise ``ValueError``.

    ``"auto"`` (with ``scene``) picks :func:`fastest_engine`.
    """
    if isinstance(engine, Engine):
        return engine
    if engine == "auto":
        if scene is None:
            raise ValueError("engine='auto' needs the scene to choose for")
        engine = fastest_engine(scene)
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
    ('open', (6, 2), 72.0)
    """
    eng = get_engine(engine, scene)
    eng.check(scene)
    u = validate_strength(scene, strength)
    return eng.solve(RadialCutGraph(scene, u))
