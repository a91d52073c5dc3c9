"""Memory needed by a scene, per engine, and refusal of scenes this machine cannot hold.

The estimate counts the arrays the package allocates, from the lattice's site
and arc counts (both exact, computed without building anything):

* the graph: the shared :func:`~shearzone_graph.graph.topology` (row pointers,
  heads, tails, move indices, the in-arc index) and per graph the strengths
  and one float64 weight per arc; building the topology briefly needs one
  int64 per arc more;
* the engine's own arrays (``scipy``: distances, predecessors and csgraph's
  heap nodes; ``incremental``: the reversed graph, costs-to-go and its heap;
  ``dag-numba``: one cost array, and in the band loop the costs to the targets,
  successors, queue flags, its heap and the path; ``dag``: the skewed sweep arrays;
  ``networkx``: Python objects, about 1 KiB per arc);
* a run of the dynamics (:class:`~shearzone_graph.Simulation`): the variates,
  ``u_max`` and the block accumulators, ``2 max_blocks + 1`` int64 fields of
  each observed kind at worst; the per-band series (``SERIES_BYTES`` a band,
  Python objects in lists, and their arrays in the analysis); the analysis's
  blocks and ensemble fields; the band rule's fallback (a forward search's two arrays and,
  for a reverse engine whose field is not what it claims, a scipy solve);
* the process itself (``runtime``): the interpreter with numpy, scipy, numba
  and the compiled kernels loaded, ``RUNTIME_BYTES`` (measured about 185 MiB
  on Linux x86-64 with Python 3.11), counted only when ``runtime=True``.

With ``runtime=True`` and ``bands`` the run's length, the total is meant as an
upper bound on a run's peak resident memory; ``docs/speed.md`` compares it with
measured peaks.

``docs/speed.md`` compares the estimate with the peak memory measured at
R_s = 600 and 2400 (``python -m benchmarks scale``).

:func:`refuse_if_too_large` is called where work starts, before anything is
allocated (a run's state, which every run, replica and sweep goes through, and
the benchmarks' scenes): work that cannot fit in this machine's memory (or
``SHEARZONE_MEMORY_LIMIT``) is refused with a one-line message. A :class:`~shearzone_graph.Scene` itself is valid or not by the
model's rules alone, on any machine.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from .environment import format_bytes

__all__ = ["MemoryEstimate", "estimate", "machine_memory", "available_memory",
           "refuse_if_too_large", "lattice_counts", "RUNTIME_BYTES", "LatticeTooLarge",
           "memory_limit", "MEMORY_LIMIT_ENV",
           "SERIES_BYTES"]

GiB = 2.0 ** 30

#: Resident memory of a process that has imported the package, numpy, scipy and numba and
#: loaded the compiled kernels, rounded up (measured 180-190 MiB).
RUNTIME_BYTES = 256 * 2**20
#: Bytes per band of the per-band series: six list entries (an 8-byte slot and a float or
#: int object each) and, in the analysis, their float64/int64 arrays and temporaries.
SERIES_BYTES = 6 * (8 + 32) + 6 * 3 * 8

@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a scene needs, by part.

    Attributes
    ----------
    parts : dict
        ``{"topology", "graph", "engine", "dynamics", "build"}`` in bytes
        (``build``: the transient peak while the topology is generated).
    n_sites, n_arcs : int
    """

    n_sites: int
    n_arcs: int
    parts: dict = field(default_factory=dict)

    @property
    def total(self) -> int:
        """Steady bytes plus the transient build peak."""
        return int(sum(self.parts.values()))

    @property
    def gib(self) -> float:
        """``total`` in GiB (``inf`` for a count beyond floating point)."""
        try:
            return self.total / GiB
        except OverflowError:
            return float("inf")


def _count(n: int) -> str:
    """A site or arc count for a message: exact when short, a power of ten when huge."""
    if n < 10**12:
        return str(n)
    return f"about 10^{int(math.log10(n))}"


def lattice_counts(scene) -> tuple[int, int]:
    """``(n_sites, n_arcs)`` of a scene's graph, counted without building it."""
    n_r, n_h = scene.shape
    n_arcs = n_r + n_h - 1                                # one sink arc per target
    for dr, dh in scene.moves:
        dr, dh = int(dr), int(dh)
        # live tails: r in [1, n_r - 1], h in [0, n_h - 2]; the head must be on the lattice
        rs = max(0, min(n_r - 1, n_r - 1 - dr) - max(1, -dr) + 1)
        hs = max(0, min(n_h - 2, n_h - 1 - dh) - max(0, -dh) + 1)
        n_arcs += rs * hs
    return n_r * n_h, n_arcs


def estimate(scene, engine: str = "scipy", observe=("omega", "occurrence"),
             max_blocks: int = 16, dynamics: bool = True, bands: int = 0,
             runtime: bool = False) -> MemoryEstimate:
    """Bytes that ``scene`` needs with ``engine``.

    Parameters
    ----------
    scene : Scene
    engine : str
        A registered engine name (``auto``: the engine it chooses). The engine's arrays
        are what its class declares (:meth:`Engine.memory`); an engine that declares
        none is counted as the scipy engine.
    observe : iterable of str
        Observed fields (``omega``, ``occurrence``) of a run of the dynamics.
    max_blocks : int
    dynamics : bool
        Count a run of the dynamics (False: one band of ``minimal_band``).
    bands : int
        Length of the run (its per-band series).
    runtime : bool
        Count the process itself (``RUNTIME_BYTES``): the estimate of a whole
        process's peak resident memory.

    Returns
    -------
    MemoryEstimate

    Examples
    --------
    >>> from shearzone_graph import Scene
    >>> e = estimate(Scene(split_radius=600, fill_height=450), "scipy", dynamics=False)
    >>> round(e.gib, 2) < 1.0
    True
    """
    n_sites, n_arcs = lattice_counts(scene)
    n = n_sites + 1
    idx = 4 if n_arcs < 2**31 - 1 else 8
    from .engines import engine_class, fastest_engine

    if engine == "auto":
        engine = fastest_engine(scene)
    cls = engine_class(engine)           # a ValueError naming the engine if it is unknown
    cls = cls if isinstance(cls, type) else type(cls())
    topo = idx * (n + 1) + 2 * idx * n_arcs + 2 * n_arcs + n    # ptr, head, tail, move, sink, target
    topo += idx * n_arcs + idx * (n + 1)                        # in-arc index
    graph = 8 * n_sites * 2 + 8 * n_arcs                        # strength, u_ext, weight
    build = 8 * n_arcs + (len(scene.moves) + 1) * n_sites        # flat positions, move mask
    declared = cls.memory(scene, n, n_arcs, idx)
    scipy_arrays = engine_class("scipy").memory(scene, n, n_arcs, idx)
    eng = scipy_arrays if declared is None else int(declared)
    eng += 8 * n                                                # the band rule's path buffer
    parts = {"topology": topo, "graph": graph, "engine": eng, "build": build}
    if getattr(cls, "reverse", False):
        # a reverse engine's uncertified band: the directed forward search's costs and
        # marks, and a scipy solve if the field were not what it claims (transient)
        parts["fallback"] = 9 * n + scipy_arrays
    if dynamics:
        from .observables.registry import field_names

        fields = field_names(observe)
        acc = len(fields) * (2 * int(max_blocks) + 1) * 8 * (n_sites + scene.shape[1])
        parts["dynamics"] = 8 * n_sites * 4 + acc               # xi, u_max, masks, stamp
        parts["series"] = SERIES_BYTES * int(bands)
        # bands held as their updates (up to a quarter of the lattice, positions and values,
        # twice over while blocks merge) and the Python objects that hold them
        parts["updates"] = 2**20 + len(fields) * 8 * n_sites
        # the analysis: per field its blocks as dense int64 fields, their sum, the float64
        # mean and a temporary (measured: 47 fields' worth for omega and occurrence)
        parts["analysis"] = len(fields) * (2 * int(max_blocks) + 4) * 8 * (n_sites
                                                                            + scene.shape[1])
    if runtime:
        parts["runtime"] = RUNTIME_BYTES
    return MemoryEstimate(n_sites=n_sites, n_arcs=n_arcs, parts=parts)


def machine_memory() -> int:
    """Physical memory of this machine in bytes (or of its cgroup, if smaller)."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                v = fh.read().strip()
            if v.isdigit():
                total = min(total, int(v))
        except OSError:
            pass
    return int(total)


def available_memory() -> int:
    """Memory available to a new allocation now (``MemAvailable``), in bytes."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return min(int(line.split()[1]) * 1024, machine_memory())
    except OSError:
        pass
    return machine_memory()


class LatticeTooLarge(ValueError):
    """The work asked for needs more memory than the limit (:func:`memory_limit`)."""


#: The variable that sets the memory limit: bytes (``512M``, ``40G`` ...) or ``off``.
MEMORY_LIMIT_ENV = "SHEARZONE_MEMORY_LIMIT"


def memory_limit() -> int | None:
    """The bytes a lattice may need: ``SHEARZONE_MEMORY_LIMIT``, else this machine's memory.

    ``SHEARZONE_MEMORY_LIMIT=off`` turns the check off (None); a number may end in ``K``,
    ``M``, ``G`` or ``T`` (powers of 1024); a bare number is bytes. Read through
    :func:`shearzone_graph.environment.value`.

    Raises
    ------
    ValueError
        A value that is neither ``off`` nor a size of at least one byte
        (:class:`~shearzone_graph.environment.BadEnvironment`, one line).
    """
    from .environment import value

    limit = value(MEMORY_LIMIT_ENV)
    return machine_memory() if limit == "machine" else limit


def _limit_source() -> str:
    raw = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if raw:
        return f"{MEMORY_LIMIT_ENV}={raw!r}" + ("; a bare number is bytes" if raw[-1].isdigit()
                                                 else "")
    return f"this machine's memory; {MEMORY_LIMIT_ENV} sets another"


def refuse_if_too_large(scene, engine: str = "scipy", limit: int | None = None,
                        dynamics: bool = False) -> None:
    """Raise :class:`LatticeTooLarge` (one line) if the work cannot fit in memory.

    Called where work starts (a run's state; the benchmarks), not by
    :class:`~shearzone_graph.Scene`: a scene is valid by the model's rules alone.

    Parameters
    ----------
    scene : Scene
    engine : str
        The engine to count (the cheapest general one, ``scipy``, by default).
    limit : int, optional
        Bytes allowed; default :func:`memory_limit` (``SHEARZONE_MEMORY_LIMIT`` or this
        machine's memory; ``off``: no check).
    dynamics : bool
        Count a run of the dynamics, not one band.
    """
    source = "the limit asked for"
    if limit is None:
        limit = memory_limit()
        if limit is None:
            return
        source = _limit_source()
    limit = int(limit)
    e = estimate(scene, engine, dynamics=dynamics)
    if e.total > limit:
        need, allowed = format_bytes(e.total), format_bytes(limit)
        if need == allowed:         # close: in bytes, so the two differ
            need, allowed = f"{int(e.total):,} bytes", f"{limit:,} bytes"
        raise LatticeTooLarge(
            f"lattice of {_count(e.n_sites)} sites ({_count(e.n_arcs)} arcs) needs about "
            f"{need} for "
            f"{'a run on ' if dynamics else 'one '}{engine}{'' if dynamics else ' band'}, more "
            f"than the {allowed} allowed ({source}) "
            f"(split_radius={scene.split_radius}, fill_height={scene.fill_height}, "
            f"margin={scene.margin}, outer_radius={scene.outer_radius})")
