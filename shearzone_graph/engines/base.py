"""The engine interface: what an engine declares, what it computes, and how its band is made canonical.

An engine computes a *field* on the graph and returns it from :meth:`Engine.compute`:

* :class:`ForwardField` - costs ``D[v]`` from the split point, as Dijkstra or a
  DAG sweep computes them (each value one addition ``D[pred] + w``);
* :class:`ReverseField` - costs-to-go ``D[v]`` to the targets with the path the
  engine read off them (reverse solvers: ``incremental``);
* :class:`PathOnly` - just a path (an engine that keeps no field).

:meth:`Engine.solve` hands the field to :mod:`shearzone_graph.band_rule`,
which applies the model's one band rule (docs/model.md, "One band per field"):
every engine returns the same band, site for site, and the same cost, bit for
bit. Engines never choose among equal-cost bands themselves.

What an engine can serve is declared as data (:attr:`Engine.paths`,
:attr:`Engine.stencils`, :attr:`Engine.cost_rules`, :attr:`Engine.requires`),
which the registry reads; no engine hand-writes a check.
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING, Union

import numpy as np

from ..band_rule import ForwardField, PathOnly, ReverseField, band_from_field
from ..rules import COST_RULES, PATHS, STENCILS

if TYPE_CHECKING:  # pragma: no cover
    from ..band import Band
    from ..graph import RadialCutGraph
    from ..scene import Scene

__all__ = ["Engine", "EngineUnavailable", "EngineFailure", "EngineLike", "ForwardField",
           "ReverseField", "PathOnly"]


class EngineUnavailable(ValueError):
    """The engine cannot serve this scene (for example ``dag`` on free paths).

    Raised by :meth:`Engine.check`, :func:`~shearzone_graph.minimal_band` and
    :class:`~shearzone_graph.Simulation`; its message names the engine and
    the capability it lacks.
    """


class EngineFailure(RuntimeError):
    """An engine raised while it solved a band of a run.

    Raised by the band step (:func:`shearzone_graph.step.step`) with the engine's
    exception as its cause; the message names the engine (its distribution and version),
    the lattice and the exception in one line, which ``shearzone run`` prints (exit
    status 1).
    """

    @classmethod
    def of(cls, engine, scene: Scene, exc: BaseException, band: int) -> EngineFailure:
        """The failure of ``engine`` on ``scene`` at band ``band`` (0-based), from ``exc``.

        Parameters
        ----------
        engine : Engine
        scene : Scene
        exc : BaseException
            What the engine raised.
        band : int
            Bands run before it.

        Returns
        -------
        EngineFailure
        """
        from .registry import engine_identity

        text = str(exc).strip().splitlines()
        what = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
        n_r, n_h = scene.shape
        return cls(f"engine {engine_identity(engine).describe()} failed at band {band + 1} on "
                   f"a lattice of {scene.n_sites} sites ({n_r} x {n_h}, R_s = "
                   f"{scene.split_radius}, H = {scene.fill_height}): {what}")


_INSTALL = {"numba": "pip install 'shearzone-graph[fast]' or pip install numba"}


class Engine:
    """Base of every engine.

    Subclasses set :attr:`name`, their capabilities, and :meth:`compute`.
    Engines that keep state between bands (``incremental``) are told of weight
    changes through :meth:`notify`; stateless engines ignore it.

    Attributes
    ----------
    name : str
    paths, stencils, cost_rules : tuple
        The variants the engine serves.
    requires : tuple of str
        Optional modules it needs (for example ``("numba",)``).
    stats : dict
        What the last solve did; ``tie_fallback`` is true when the engine's path
        was not certified and the band rule decided on forward costs.
    """

    name = "engine"
    paths: tuple = PATHS
    stencils: tuple = tuple(STENCILS)
    cost_rules: tuple = tuple(COST_RULES)
    requires: tuple = ()
    #: Rank for ``engine="auto"`` per path variant, lower first (measured in docs/speed.md);
    #: a variant the engine does not rank is never chosen for it by ``"auto"``.
    speed_rank: dict = {}
    #: Whether the band rule may fall back to a forward search for this engine's paths
    #: (reverse solvers): the sizing counts the fallback's arrays.
    reverse: bool = False
    #: Install hints for modules in :attr:`requires`, beside the package's own.
    install: dict = {}

    @classmethod
    def memory(cls, scene: Scene, nodes: int, arcs: int, idx: int) -> int | None:
        """Bytes of the engine's own arrays for a graph of ``nodes`` and ``arcs``.

        Read by :func:`shearzone_graph.sizing.estimate`; ``idx`` (4 or 8) is the index
        size. ``None`` (the default): not declared, counted as the scipy engine's arrays.

        Parameters
        ----------
        scene : Scene
            The lattice (an engine whose arrays follow its layout reads it).
        nodes : int
            Nodes of the graph (sites and the super-sink).
        arcs : int
            Arcs of the graph.
        idx : int
            Bytes of an index, 4 or 8.

        Returns
        -------
        int or None
            Bytes, or None when the engine does not say.
        """
        return None

    def __init__(self):
        self.stats = {}

    @classmethod
    def unsupported(cls, scene: Scene) -> str | None:
        """Say why the engine cannot serve ``scene``, or ``None`` if it can.

        Parameters
        ----------
        scene : Scene
            The lattice and its variant.

        Returns
        -------
        str or None
            A sentence naming the capability that is missing.
        """
        if scene.paths not in cls.paths:
            return (f"it needs paths={' or '.join(map(repr, cls.paths))} "
                    f"(this scene has paths={scene.paths!r})")
        if scene.stencil not in cls.stencils:
            return f"it serves stencil {' or '.join(map(str, cls.stencils))}, not {scene.stencil}"
        if scene.cost_rule not in cls.cost_rules:
            return f"it serves cost_rule {' or '.join(cls.cost_rules)}, not {scene.cost_rule!r}"
        for mod in cls.requires:
            if importlib.util.find_spec(mod) is None:
                hint = {**_INSTALL, **cls.install}.get(mod, "pip install " + mod)
                return f"it needs {mod}, which is not installed ({hint})"
        return None

    def check(self, scene: Scene) -> None:
        """Raise :class:`EngineUnavailable` unless the engine can serve ``scene``.

        Parameters
        ----------
        scene : Scene
            The lattice and its variant.
        """
        why = self.unsupported(scene)
        if why:
            raise EngineUnavailable(f"engine {self.name!r} cannot serve this scene: {why}")

    def compute(self, graph: RadialCutGraph  # pragma: no cover - interface
                ) -> ForwardField | ReverseField | PathOnly:
        """The engine's field on ``graph``: what it computed, before the band rule.

        Parameters
        ----------
        graph : RadialCutGraph
            The scene's arcs with the current weights.

        Returns
        -------
        ForwardField, ReverseField or PathOnly
            Costs from the split point, costs to the targets, or one optimal path.
        """
        raise NotImplementedError

    def solve(self, graph: RadialCutGraph) -> Band:
        """The canonical band of the graph's strength field, found through this engine.

        Parameters
        ----------
        graph : RadialCutGraph
            The scene's arcs with the current weights.

        Returns
        -------
        Band
            The model's one band of the field (docs/model.md), whatever the engine.
        """
        self.check(graph.scene)
        field = self.compute(graph)
        band, fallback = band_from_field(graph, field, self.name)
        self.stats["tie_fallback"] = fallback
        return band

    def notify(self, positions: np.ndarray) -> None:
        """Tell the engine that the weights at these CSR positions changed.

        Stateless engines ignore it.

        Parameters
        ----------
        positions : ndarray of int
            CSR positions rewritten by :meth:`RadialCutGraph.update` (may repeat).
        """
        return None


#: An engine's registered name (``"scipy"``, ``"auto"`` ...) or an Engine instance.
EngineLike = Union[str, Engine]
