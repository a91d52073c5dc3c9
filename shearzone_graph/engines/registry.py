"""The engine registry: one way to register, capabilities read as data, the public one-shot call.

Engines come from three places: the package's own (below), :func:`register_engine` at run
time, and installed distributions that declare an entry point in the group
``shearzone_graph.engines`` (``name = "module:EngineClass"``), as networkx finds its
backends. An engine from a wheel then appears in :func:`available_engines`, in
``shearzone run --engine`` and in the engine tests, with no edit to this package; what it
can serve, how fast it is (``speed_rank``, read by ``"auto"``) and what memory it holds
(:meth:`Engine.memory`, read by :mod:`shearzone_graph.sizing`) are declared on its class.

A plugin that cannot be loaded (its import, or any attribute the registry reads,
raises anything) is reported once, in one line on stderr (the ``shearzone_graph.engines``
logger: not under ``-q``) naming it, its distribution and version, and is then left out
everywhere: :func:`registered`, :func:`engines_for`, ``"auto"``, the kit and the
benchmarks. Its name alone, asked for explicitly, raises ``ValueError`` saying why.

``SHEARZONE_TEST_ENGINE=NAME`` restricts :func:`engines_for` (and so every test that loops
over the engines, and :func:`shearzone_graph.testing.engine_bands`) to the oracle and
``NAME``: the package's engine tests then run against that engine.
"""

from __future__ import annotations

import functools
import importlib
import logging
from typing import TYPE_CHECKING, Callable

from .base import Engine
from .identity import PACKAGE_DISTRIBUTION, EngineIdentity

if TYPE_CHECKING:  # pragma: no cover
    from .._typing import ArrayLike
    from .base import EngineLike
    from ..band import Band
    from ..scene import Scene

__all__ = ["register_engine", "registered", "available_engines", "engines_for", "fastest_engine",
           "get_engine", "engine_class", "engine_identity", "minimal_band", "reload_plugins",
           "broken_plugins", "package_engines_only", "ENTRY_POINT_GROUP", "TEST_ENGINE_ENV",
           "EngineIdentity"]

log = logging.getLogger("shearzone_graph.engines")

# The package's own engines, imported on first use (``import shearzone_graph`` stays quick).
_REGISTRY: dict = {
    "scipy": "shearzone_graph.engines.scipy_engine:ScipyEngine",
    "networkx": "shearzone_graph.engines.networkx_engine:NetworkxEngine",
    "dag": "shearzone_graph.engines.dag:DagEngine",
    "dag-numba": "shearzone_graph.engines.dag_numba:NumbaDagEngine",
    "incremental": "shearzone_graph.engines.incremental:IncrementalEngine",
}
#: The package's own engine names.
OWN_ENGINES = frozenset(_REGISTRY)

#: The entry-point group an installed distribution declares its engines in.
ENTRY_POINT_GROUP = "shearzone_graph.engines"

#: The variable that runs the engine tests against one engine (beside the oracle).
TEST_ENGINE_ENV = "SHEARZONE_TEST_ENGINE"

_plugins_loaded = False
#: Entry-point engines: name -> (distribution, version) of the distribution declaring it.
_PLUGINS: dict = {}
#: Plugins that failed to load (or to answer): name -> the one-line reason, reported once.
_BROKEN: dict = {}
_own_only = False


class _PluginBroken(ValueError):
    """A plugin that cannot be loaded or used; it is left out from then on."""


def _dist_of(ep) -> tuple:
    dist = getattr(ep, "dist", None)
    if dist is None:   # pragma: no cover - entry points of a path finder without metadata
        return None, None
    try:
        return dist.metadata["Name"] or dist.name, dist.version
    except Exception:  # noqa: BLE001 - broken metadata must not break the host
        return getattr(dist, "name", None), None


def _load_plugins() -> None:
    """Add the engines that installed distributions declare (once; imported on first use).

    Only the entry points are read: a plugin's module is imported when the engine is
    first used (:func:`engine_class`). A name that is taken is left out with one
    logged warning (on stderr unless ``-q``), once.
    """
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    from importlib.metadata import entry_points

    try:
        eps = list(entry_points(group=ENTRY_POINT_GROUP))
    except Exception as exc:  # noqa: BLE001 - a damaged site-packages must not break the host
        log.warning("engine plugins could not be read (%s: %s); only the package's own "
                    "engines are available", type(exc).__name__, exc)
        return
    for ep in eps:
        dist, version = _dist_of(ep)
        who = f"{dist} {version}" if dist else "an unknown distribution"
        if ep.name in OWN_ENGINES or ep.name == "auto" or (
                ep.name in _REGISTRY and ep.name not in _PLUGINS):
            log.warning("engine plugin %r (%s, %s) is ignored: the name is taken", ep.name,
                        ep.value, who)
            continue
        if ep.name in _PLUGINS and _REGISTRY.get(ep.name) != ep.value:
            log.warning("engine plugin %r (%s, %s) is ignored: %s declares the name too",
                        ep.name, ep.value, who, " ".join(filter(None, _PLUGINS[ep.name])))
            continue
        _REGISTRY[ep.name] = ep.value
        _PLUGINS[ep.name] = (dist, version)


def reload_plugins() -> None:
    """Read the entry points again (after installing a distribution in this process)."""
    global _plugins_loaded
    for name in list(_PLUGINS):      # loaded or not: read again from the entry points
        _REGISTRY.pop(name, None)
    _PLUGINS.clear()
    _BROKEN.clear()
    _plugins_loaded = False
    _load_plugins()


def broken_plugins() -> dict[str, str]:
    """The plugins that failed to load or to answer, each with the reason (one line).

    Returns
    -------
    dict
        ``{name: reason}``; such an engine is in no list and is never chosen.
    """
    return dict(_BROKEN)


def package_engines_only(on: bool = True) -> bool:
    """Make :func:`engines_for` list the package's own engines only (the package's tests).

    An installed plugin is then tested only when ``SHEARZONE_TEST_ENGINE`` names it.

    Parameters
    ----------
    on : bool
        True: the package's own engines (and those registered at run time); False: all.

    Returns
    -------
    bool
        The previous setting.
    """
    global _own_only
    before, _own_only = _own_only, bool(on)
    return before


def _who(name: str) -> str:
    dist, version = _PLUGINS.get(name, (None, None))
    return f"{dist} {version}" if dist else "an unknown distribution"


def _mark_broken(name: str, exc: BaseException, doing: str) -> _PluginBroken:
    """Record (and report, once) a plugin that failed; the error to raise for it."""
    from .._signals import interrupt_behind

    interrupt = interrupt_behind(exc)
    if interrupt is not None:
        raise interrupt from None
    text = str(exc).strip().splitlines()
    why = f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")
    if name not in _BROKEN:
        _BROKEN[name] = f"{doing} raised {why}"
        _REGISTRY.pop(name, None)
        log.warning("engine plugin %r (%s) is left out: %s", name, _who(name), _BROKEN[name])
    return _PluginBroken(f"engine {name!r} ({_who(name)}) cannot be used: {_BROKEN[name]}")


def _plugin_call(name: str, doing: str, fn: Callable):
    """``fn()``; for a plugin, any exception marks it broken (an interrupt stays one)."""
    if name not in _PLUGINS:
        return fn()
    try:
        return fn()
    except BaseException as exc:  # noqa: BLE001 - a plugin cannot break the host
        raise _mark_broken(name, exc, doing) from None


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
        _PLUGINS.pop(name, None)
        _BROKEN.pop(name, None)
        return f

    return add if factory is None else add(factory)


def engine_class(name: str):
    """The factory registered under ``name`` (importing its module on first use).

    A plugin whose import (or attribute) raises anything is reported once, on stderr
    through the ``shearzone_graph.engines`` logger, and left out from then on; asking
    for it by name raises ``ValueError`` saying why.
    """
    _load_plugins()
    if name in _BROKEN:
        raise _PluginBroken(f"engine {name!r} ({_who(name)}) cannot be used: {_BROKEN[name]}")
    try:
        f = _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"engine must be one of {', '.join(map(repr, available_engines()))}; "
                         f"got {name!r}") from None
    if isinstance(f, str):
        def load():
            mod, _, attr = f.partition(":")
            obj = importlib.import_module(mod)
            for part in attr.split(".") if attr else ():
                obj = getattr(obj, part)
            if not callable(obj):
                raise TypeError(f"{f} is a {type(obj).__name__}, not an Engine class or "
                                "factory")
            return obj

        if name in _PLUGINS:
            obj = _plugin_call(name, f"importing {f}", load)
        else:
            try:
                obj = load()
            except (ImportError, AttributeError) as exc:
                raise ValueError(f"engine {name!r} cannot be loaded from {f!r}: {exc}") from None
        f = _REGISTRY[name] = obj
    return f


def registered() -> list[str]:
    """Names of every registered engine (``"auto"`` and plugins that failed excluded), sorted."""
    _load_plugins()
    return sorted(n for n in _REGISTRY if n not in _BROKEN)


def available_engines() -> list[str]:
    """List the names ``engine=`` accepts: the registered engines and ``"auto"``.

    Returns
    -------
    list of str
        Sorted registered names, then ``"auto"``.
    """
    return registered() + ["auto"]


def _unsupported(name: str, scene) -> str | None:
    def ask():
        f = engine_class(name)
        if isinstance(f, type) and issubclass(f, Engine):
            why = f.unsupported(scene)
        else:
            why = f().unsupported(scene)
        if why is not None and not isinstance(why, str):
            raise TypeError(f"unsupported() returned {type(why).__name__}, not a str or None")
        return why

    return _plugin_call(name, "unsupported()", ask)


def engines_for(scene) -> list[str]:
    """The registered engines that can serve ``scene`` here (their declared capabilities).

    With ``SHEARZONE_TEST_ENGINE=NAME`` set: the oracle (``scipy``) and ``NAME`` only.
    A plugin that fails to load or to answer is left out (reported once).
    """
    names = registered()
    from ..environment import value

    under_test = value(TEST_ENGINE_ENV)    # a name that is not registered: BadEnvironment
    if under_test:
        if under_test in _BROKEN:
            raise ValueError(f"{TEST_ENGINE_ENV}={under_test!r}: engine {under_test!r} "
                             f"({_who(under_test)}) cannot be used: {_BROKEN[under_test]}")
        if under_test not in names:
            raise ValueError(f"{TEST_ENGINE_ENV}={under_test!r} is not a registered engine; "
                             f"the registered ones: {', '.join(names)}")
        names = sorted({"scipy", under_test})
    elif _own_only:
        names = [n for n in names if n not in _PLUGINS]
    out = []
    for n in names:
        try:
            if _unsupported(n, scene) is None:
                out.append(n)
        except _PluginBroken:
            if n == under_test:
                raise
    return out


def fastest_engine(scene) -> str:
    """The quickest engine that can serve ``scene`` here (all give the oracle's band).

    The lowest ``speed_rank`` each engine's class declares for the scene's paths: today
    ``dag-numba``, then ``incremental``, ``dag``, ``scipy`` on directed scenes and
    ``incremental``, then ``scipy`` on free ones (docs/speed.md). The compiled engines need
    the ``fast`` extra (numba). A plugin that fails to load or to answer is skipped.
    """
    ranked = []
    for name in registered():
        try:
            f = engine_class(name)
            rank = _plugin_call(name, "speed_rank",
                                lambda f=f: (getattr(f, "speed_rank", None) or {}).get(scene.paths))
            if rank is not None and _unsupported(name, scene) is None:
                ranked.append((float(rank), name))
        except (_PluginBroken, TypeError, ValueError):
            continue                       # a plugin that does not load is not chosen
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
        while True:   # a plugin that fails to start is left out, and the next one chosen
            name = fastest_engine(scene)
            try:
                return get_engine(name)
            except _PluginBroken:
                if name not in _PLUGINS:  # pragma: no cover - only plugins are marked broken
                    raise
    if not isinstance(engine, str):
        raise ValueError(f"engine must be a name or an Engine, got {engine!r}")
    factory = engine_class(engine)
    eng = _plugin_call(engine, "making the engine", factory)
    if not isinstance(eng, Engine):
        raise ValueError(f"engine factory {engine!r} returned {type(eng).__name__}, not an Engine")
    return eng


@functools.lru_cache(maxsize=None)
def _distribution_of_module(top: str) -> tuple:
    from importlib.metadata import packages_distributions, version

    if top == "shearzone_graph":
        return PACKAGE_DISTRIBUTION, None
    try:
        names = packages_distributions().get(top) or []
    except Exception:  # noqa: BLE001 - metadata that cannot be read: unknown
        names = []
    if not names:
        return None, None
    try:
        return names[0], version(names[0])
    except Exception:  # noqa: BLE001
        return names[0], None


def engine_identity(engine: EngineLike) -> EngineIdentity:
    """Which engine ``engine`` is: its name, distribution and version, and the package's.

    The package's own engines belong to the ``shearzone-graph`` distribution (their
    version is the package's); a plugin to the distribution that declared its entry
    point; an engine registered at run time or passed as an instance to the
    distribution its class's module belongs to, if any.

    Parameters
    ----------
    engine : str or Engine
        A registered name or an instance (``"auto"`` is not an engine: resolve it first).

    Returns
    -------
    EngineIdentity
    """
    from .._version import __version__

    if isinstance(engine, Engine):
        name = engine.name
        registered_as = _REGISTRY.get(name)
        if (name in _PLUGINS and isinstance(registered_as, type)
                and type(engine) is registered_as):
            dist, version = _PLUGINS[name]
        else:
            dist, version = _distribution_of_module(type(engine).__module__.partition(".")[0])
    else:
        name = str(engine)
        _load_plugins()
        if name in OWN_ENGINES and name not in _PLUGINS:
            factory = _REGISTRY.get(name)
            mod = factory.partition(":")[0] if isinstance(factory, str) else \
                getattr(factory, "__module__", "") or ""
            dist, version = _distribution_of_module(mod.partition(".")[0])
        elif name in _PLUGINS:
            dist, version = _PLUGINS[name]
        else:
            factory = _REGISTRY.get(name)
            mod = getattr(factory, "__module__", "") or ""
            dist, version = _distribution_of_module(mod.partition(".")[0]) if mod else (None,
                                                                                        None)
    if dist == PACKAGE_DISTRIBUTION:
        version = __version__
    return EngineIdentity(name, dist, version, __version__)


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
