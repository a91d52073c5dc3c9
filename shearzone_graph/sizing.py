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

:func:`refuse_if_too_large` is called by :class:`~shearzone_graph.Scene`
before anything is allocated: a scene whose cheapest use (one scipy band)
cannot fit in this machine's memory is refused with a one-line message.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

__all__ = ["MemoryEstimate", "estimate", "machine_memory", "available_memory",
           "refuse_if_too_large", "lattice_counts", "ENGINE_BYTES", "RUNTIME_BYTES",
           "SERIES_BYTES"]

GiB = 2.0 ** 30

#: Resident memory of a process that has imported the package, numpy, scipy and numba and
#: loaded the compiled kernels, rounded up (measured 180-190 MiB).
RUNTIME_BYTES = 256 * 2**20
#: Bytes per band of the per-band series: six list entries (an 8-byte slot and a float or
#: int object each) and, in the analysis, their float64/int64 arrays and temporaries.
SERIES_BYTES = 6 * (8 + 32) + 6 * 3 * 8

#: Engine arrays as ``(bytes per node, bytes per arc)``; ``idx`` (4 or 8) is the
#: index size. csgraph's Dijkstra holds a heap node (about 64 bytes) per node.
ENGINE_BYTES = {
    "scipy": lambda idx: (8 + 4 + 64 + 8, 0),
    "networkx": lambda idx: (600, 1000),
    "dag": None,              # depends on the skewed layout, see _dag_bytes
    "dag-numba": lambda idx: (8 + 8 + 8 + idx + 1 + 8 + 8, 0),
    # D, succ, invalid mark, subtree queue and stack, reversed ptr, the indexed heap (key,
    # node, slot), the strengths the weights were checked on and the notified-arc count
    # per node; reversed tail, position map and weight copy per arc (its in-arc order is
    # the topology's)
    "incremental": lambda idx: (8 + idx + 1 + idx + idx + idx + 8 + idx + idx + 8 + 4,
                                idx + idx + 8),
}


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


def _dag_bytes(scene) -> int:
    n_d = scene.split_radius + scene.fill_height + 1
    n_h = scene.fill_height + 1
    k = len(scene.moves)
    return 8 * n_d * (n_h + 2) * (k + 5)


def estimate(scene, engine: str = "scipy", observe=("omega", "occurrence"),
             max_blocks: int = 16, dynamics: bool = True, bands: int = 0,
             runtime: bool = False) -> MemoryEstimate:
    """Bytes that ``scene`` needs with ``engine``.

    Parameters
    ----------
    scene : Scene
    engine : str
        A registered engine name (``auto`` counts as ``incremental`` for free
        paths and ``dag-numba`` for directed ones).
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
    if engine == "auto":
        engine = "dag-numba" if scene.paths == "directed" else "incremental"
    topo = idx * (n + 1) + 2 * idx * n_arcs + 2 * n_arcs + n    # ptr, head, tail, move, sink, target
    topo += idx * n_arcs + idx * (n + 1)                        # in-arc index
    graph = 8 * n_sites * 2 + 8 * n_arcs                        # strength, u_ext, weight
    build = 8 * n_arcs + (len(scene.moves) + 1) * n_sites        # flat positions, move mask
    if engine == "dag":
        eng = _dag_bytes(scene) + 8 * n
    elif engine in ENGINE_BYTES and ENGINE_BYTES[engine] is not None:
        per_node, per_arc = ENGINE_BYTES[engine](idx)
        eng = per_node * n + per_arc * n_arcs
    else:
        raise ValueError(f"engine must be one of {', '.join(map(repr, ENGINE_BYTES))}; "
                         f"got {engine!r}")
    eng += 8 * n                                                # the band rule's path buffer
    parts = {"topology": topo, "graph": graph, "engine": eng, "build": build}
    if engine in ("incremental", "dag-numba"):
        # a reverse engine's uncertified band: the directed forward search's costs and
        # marks, and a scipy solve if the field were not what it claims (transient)
        parts["fallback"] = 9 * n + ENGINE_BYTES["scipy"](idx)[0] * n
    if dynamics:
        fields = [f for f in observe if f in ("omega", "occurrence")]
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


def refuse_if_too_large(scene, engine: str = "scipy", limit: int | None = None) -> None:
    """Raise ``ValueError`` (one line) if one band of ``scene`` cannot fit in memory.

    Parameters
    ----------
    scene : Scene
    engine : str
        The engine to count (the cheapest general one, ``scipy``, by default).
    limit : int, optional
        Bytes allowed; default: this machine's physical memory.
    """
    limit = machine_memory() if limit is None else int(limit)
    e = estimate(scene, engine, dynamics=False)
    if e.total > limit:
        raise ValueError(
            f"lattice of {_count(e.n_sites)} sites ({_count(e.n_arcs)} arcs) needs about {e.gib:.1f} GiB for one "
            f"{engine} band, more than this machine's {limit / GiB:.1f} GiB "
            f"(split_radius={scene.split_radius}, fill_height={scene.fill_height}, "
            f"margin={scene.margin}, outer_radius={scene.outer_radius})")
