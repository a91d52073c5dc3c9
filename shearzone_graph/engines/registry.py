"""The engine registry: one way to register, capabilities read as data, the public one-shot call.

Engines come from three places: the package's own (below), :func:`register_engine` at run
time, and installed distributions that declare an entry point in the group
``shearzone_graph.engines`` (``name = "module:EngineClass"``), as networkx finds its
backends. An engine from a wheel then appears in :func:`available_engines`, in
``shearzone run --engine`` and in the engine tests, with no edit to this package; what it
can serve, how fast it is (``speed_rank``, read by ``"auto"``) and what memory it holds
(:meth:`Engine.memory`, read by :mod:`shearzone_graph.sizing`) are declared on its class.

``SHEARZONE_TEST_ENGINE=NAME`` restricts :func:`engines_for` (and so every test that loops
over the engines, and :func:`shearzone_graph.testing.engine_bands`) to the oracle and
``NAME``: the package's engine tests then run against that engine.
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Callable

from .base import Engine

if TYPE_CHECKING:  # pragma: no cover
    from .._typing import ArrayLike
    from .base import EngineLike
    from ..band import Band
    from ..scene import Scene

__all__ = ["register_engine", "registered", "available_engines", "engines_for", "fastest_engine",
           "get_engine", "engine_class", "minimal_band", "reload_plugins", "ENTRY_POINT_GROUP",
           "TEST_ENGINE_ENV"]

# The package's own engines, imported on first use (``import shearzone_graph`` stays quick).
_REGISTRY: dict = {
    "scipy": "shearzone_graph.engines.scipy_engine:ScipyEngine",
    "networkx": "shearzone_graph.engines.networkx_engine:NetworkxEngine",
    "dag": "shearzone_graph.engines.dag:DagEngine",
    "dag-numba": "shearzone_graph.engines.dag_numba:NumbaDagEngine",
    "incremental": "shearzone_graph.engines.incremental:IncrementalEngine",
}

#: The entry-point group an installed distribution declares its engines in.
ENTRY_POINT_GROUP = "shearzone_graph.engines"

#: The variable that runs the engine tests against one engine (beside the oracle).
TEST_ENGINE_ENV = "SHEARZONE_TEST_ENGINE"

_plugins_loaded = False


def _load_plugins() -> None:
    """Add the engines that installed distributions declare (once; imported on first use)."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY or ep.name == "auto":
            warnings.warn(f"engine entry point {ep.name!r} ({ep.value}) is ignored: the name is "
                          "taken", RuntimeWarning, stacklevel=3)
            continue
        _REGISTRY[ep.name] = ep.value


def reload_plugins() -> None:
    """Read the entry points again (after installing a distribution in this process)."""
    global _plugins_loaded
    _plugins_loaded = False
    _load_plugins()


def register_engine(name: str, factory: Callable[[], Engine] | None = None) -> Callable:
    """Make an engine available by ``name``: ``register_engine("mine", MyEngine)``.

    Every test that loops over :func:`registered` then runs on the new engine.

    Parameters
    ----------
    name : str
        The name ``engine=`` will accept (not ``"auto"``).
    factory : Engine subclass or callable, optional
        An :class:`Engine` subclass (its capabilities are read from the class)
        or a callable returning an :class:`Engine`. Without it,
        ``register_engine(name)`` is a class decorator.

    Returns
    -------
    callable
        ``factory`` itself, or the decorator when ``factory`` is None.
    """
    if not isinstance(name, str) or not name or name == "auto":
        raise ValueError(f"engine name must be a non-empty string other than 'auto', got {name!r}")

    def add(f):
        if not callable(f):
            raise ValueError(f"engine factory for {name!r} must be callable, got {f!r}")
        _REGISTRY[name] = f
        return f

    return add if factory is None else add(factory)


def engine_class(name: str):
    """The factory registered under ``name`` (importing a built-in engine's module on first use)."""
    _load_plugins()
    try:
        f = _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"engine must be one of {', '.join(map(repr, available_engines()))}; "
                         f"got {name!r}") from None
    if isinstance(f, str):
        mod, _, attr = f.partition(":")
        try:
            obj = importlib.import_module(mod)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"engine {name!r} cannot be loaded from {f!r}: {exc}") from None
        f = _REGISTRY[name] = obj
    return f


def registered() -> list[str]:
    """Names of every registered engine (``"auto"`` excluded), sorted."""
    _load_plugins()
    return sorted(_REGISTRY)


def available_engines() -> list[str]:
    """List the names ``engine=`` accepts: the registered engines and ``"auto"``.

    Returns
    -------
    list of str
        Sorted registered names, then ``"auto"``.
    """
    return registered() + ["auto"]


def _unsupported(name: str, scene) -> str | None:
    f = engine_class(name)
    if isinstance(f, type) and issubclass(f, Engine):
        return f.unsupported(scene)
    return f().unsupported(scene)


def engines_for(scene) -> list[str]:
    """The registered engines that can serve ``scene`` here (their declared capabilities).

    With ``SHEARZONE_TEST_ENGINE=NAME`` set: the oracle (``scipy``) and ``NAME`` only.
    """
    names = registered()
    from ..environment import value

    under_test = value(TEST_ENGINE_ENV)    # a name that is not registered: BadEnvironment
    if under_test:
        names = sorted({"scipy", under_test})
    return [n for n in names if _unsupported(n, scene) is None]


def fastest_engine(scene) -> str:
    """The quickest engine that can serve ``scene`` here (all give the oracle's band).

    The lowest ``speed_rank`` each engine's class declares for the scene's paths: today
    ``dag-numba``, then ``incremental``, ``dag``, ``scipy`` on directed scenes and
    ``incremental``, then ``scipy`` on free ones (docs/speed.md). The compiled engines need
    the ``fast`` extra (numba).
    """
    ranked = []
    for name in registered():
        try:
            f = engine_class(name)
        except ValueError:
            continue                       # a plugin that does not load is not chosen
        rank = getattr(f, "speed_rank", {}).get(scene.paths)
        if rank is not None and _unsupported(name, scene) is None:
            ranked.append((rank, name))
    return min(ranked)[1] if ranked else "scipy"


def get_engine(engine: EngineLike, scene: Scene | None = None) -> Engine:
    """An :class:`Engine` from a name or an instance; unknown names raise ``ValueError``.

    Parameters
    ----------
    engine : str or Engine
        A registered name, ``"auto"`` (needs ``scene``: :func:`fastest_engine`),
        or an instance (returned as is).
    scene : Scene, optional
        The scene ``"auto"`` chooses for.

    Returns
    -------
    Engine
        A new instance of the engine (or ``engine`` itself if it is one).
    """
    if isinstance(engine, Engine):
        return engine
    if engine == "auto":
        if scene is None:
            raise ValueError("engine='auto' needs the scene to choose for")
        engine = fastest_engine(scene)
    if not isinstance(engine, str):
        raise ValueError(f"engine must be a name or an Engine, got {engine!r}")
    eng = engine_class(engine)()
    if not isinstance(eng, Engine):
        raise ValueError(f"engine factory {engine!r} returned {type(eng).__name__}, not an Engine")
    return eng


def minimal_band(scene: Scene, strength: ArrayLike, engine: EngineLike = "scipy") -> Band:
    """The instantaneous shear band of one strength field.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]`` (finite, >= 0).
    engine : str or Engine
        ``"scipy"`` (the reference), ``"networkx"``, ``"dag"``, ``"dag-numba"``
        (directed scenes), ``"incremental"``, ``"auto"`` or any registered engine.
        Every engine returns the same band: the model's one band per field
        (docs/model.md).

    Returns
    -------
    Band
        The canonical minimal-cost band from the split point to a target.

    Raises
    ------
    EngineUnavailable
        If the engine cannot serve the scene.

    Examples
    --------
    >>> from shearzone_graph import Scene, strength_field
    >>> s = Scene(split_radius=6, fill_height=2, disorder=1.0)
    >>> b = minimal_band(s, strength_field(s, rng=0))
    >>> b.kind, b.end, round(b.cost, 6)
    ('open', (6, 2), 72.0)
    """
    from ..graph import RadialCutGraph

    eng = get_engine(engine, scene)
    eng.check(scene)
    return eng.solve(RadialCutGraph(scene, strength))     # the graph validates the field
