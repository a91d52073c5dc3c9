"""What a run will cost, said before it starts: its time, measured on its first bands, and memory.

Every run is probed, whatever its size: no size makes a run certainly short, since an engine
may take any time a band (a pure-Python plugin takes milliseconds where the compiled engines
take microseconds). :func:`probe` times a few bands of the run itself (its first band, which
may compile kernels, is left out; the rate is the median of the later half of the bands
timed) and extrapolates; the first bands after a fresh field are the slowest (the field
relaxes), so the estimate errs long. It stops timing as soon as the bands timed put the whole
run far below :data:`SAY_SECONDS` (a short run costs a few bands of timing, no more), and it
never steps beyond the run's own bands. Memory is :func:`shearzone_graph.sizing.estimate`.

The CLI prints the estimate before a run of more than :data:`SAY_SECONDS`, and refuses one
of more than :data:`LIMIT_HOURS` unless asked (``shearzone run --long``).

A sweep grid is weighed the same way (:func:`sweep`, ``shearzone sweep --long``) before
any of its runs is planned: its runs are counted from its axes, its site-bands summed over
its scenes (all of them, or a seeded sample of :data:`~shearzone_graph.config.GRID_SAMPLE`),
and the rate is the slower of a probe of its largest and of its smallest scene.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

__all__ = ["RunBudget", "probe", "sweep", "CERTAINLY_SHORT", "SAY_SECONDS", "LIMIT_HOURS",
           "RUN_OVERHEAD", "SURELY_BELOW"]

#: Bands x sites of a whole sweep grid below which its estimate is not probed (a run's own
#: estimate always is, :func:`probe`): a band costs at least about one nanosecond a site on
#: every engine (the incremental engine about 15 at R_s = 300), so this is a few seconds.
CERTAINLY_SHORT = 3e9

#: Runs estimated longer than this (seconds) have the estimate printed first.
SAY_SECONDS = 60.0

#: Runs estimated longer than this (hours) are refused unless asked for.
LIMIT_HOURS = 24.0

#: Seconds a run of a sweep costs beside its bands (its set-up, its analysis and its store
#: transaction): measured about 0.05 s for a one-band run at R_s = 10, taken low.
RUN_OVERHEAD = 0.02
#: The probe stops timing once its bands put the whole run below this fraction of
#: :data:`SAY_SECONDS` (the first bands are the slowest: the estimate errs long).
SURELY_BELOW = 0.1


@dataclass(frozen=True)
class RunBudget:
    """The estimated cost of a run.

    Attributes
    ----------
    seconds : float
        Wall time of the whole run on ``workers`` cores.
    per_band : float
        Seconds a band, as measured.
    measured : int
        Bands timed (0: not probed, the run is certainly short).
    peak_bytes : int
        Memory of one run (the sizing estimate), times the runs held at once.
    """

    seconds: float
    per_band: float
    measured: int
    peak_bytes: int

    def describe(self) -> str:
        """One line: ``about 3.2 h of work, 41 ms a band (measured on 3 bands), memory ...``."""
        return (f"about {_duration(self.seconds)}, {_duration(self.per_band)} a band "
                f"(measured on {self.measured} bands; the first bands are the slowest), "
                f"memory about {_size(self.peak_bytes)}")


def _size(b: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 2**10:.3g} KiB"


def _duration(s: float) -> str:
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60),
                       ("s", 1)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s * 1e3:.3g} ms"


def probe(sim, bands_left: int, runs: int = 1, workers: int = 1, timed: int = 40,
          max_seconds: float = 2.0) -> RunBudget:
    """The cost of ``runs`` runs of ``bands_left`` bands each like ``sim``, on ``workers`` cores.

    Parameters
    ----------
    sim : Simulation
        A run at its start (or resumed); the bands timed here are bands of it.
    bands_left : int
        Bands each run still has to run.
    runs, workers : int
        Runs in all (replicas), and how many run at once.
    timed : int
        Bands to time after the first; the rate is the median of the later half.
    max_seconds : float
        Stop timing after this long, whatever ``timed`` says (at least one band is timed).

    Returns
    -------
    RunBudget
    """
    from .sizing import estimate

    sc = sim.scene
    engine = getattr(sim.engine, "name", "scipy")
    try:
        mem = estimate(sc, engine, bands=bands_left, runtime=True).total
    except ValueError:
        mem = estimate(sc, "scipy", bands=bands_left, runtime=True).total
    held = min(runs, workers)
    rounds = -(-runs // max(workers, 1))
    if bands_left < 1:
        return RunBudget(0.0, 0.0, 0, mem * held)
    t0 = time.perf_counter()
    sim.step()                          # compiles what it needs: not part of the rate
    first = time.perf_counter() - t0
    if bands_left < 2:                  # the run is this one band
        return RunBudget(first * rounds, first, 1, mem * held)
    start = time.perf_counter()
    times = []
    # never more bands than the run has (the bands timed are the run's own)
    while (len(times) < min(timed, bands_left - 1)
           and time.perf_counter() - start < max_seconds):
        t0 = time.perf_counter()
        sim.step()
        times.append(time.perf_counter() - t0)
        # far below the announcement even at the mean of the slowest (first) bands: done
        if (len(times) >= 3 and sum(times) / len(times) * bands_left * rounds
                < SURELY_BELOW * SAY_SECONDS):
            break
    # the later half: the first repairs after a fresh field are the largest
    later = sorted(times[len(times) // 2:])
    per = later[len(later) // 2]
    return RunBudget(per * bands_left * rounds, per, len(times), mem * held)


def sweep(grid, workers: int = 1, max_seconds: float = 1.0) -> RunBudget:
    """The cost of a sweep grid's runs on ``workers`` cores, without planning them.

    Parameters
    ----------
    grid : SweepGrid
    workers : int
        Runs at once.
    max_seconds : float
        Timing bound of each probe (:func:`probe`; at most two scenes a engine).

    Returns
    -------
    RunBudget
        ``seconds``: the site-bands of all runs at the slower measured rate, plus
        :data:`RUN_OVERHEAD` a run, shared among the workers (never less than its longest
        run); ``per_band`` of its largest scene; ``measured`` 0 if the grid is certainly
        short.
    """
    from .dynamics import Simulation

    scenes, count = grid.scene_sample()
    bands = grid.axes.get("bands", [1000])
    engines = grid.axes.get("engine", ["scipy"])
    # a deterministic scene (alpha = 1) runs one band, whatever its length says
    per_scene = [s.n_sites * (len(bands) if s.disorder == 1.0 else sum(bands)) for s in scenes]
    site_bands = sum(per_scene) * count / max(len(scenes), 1) * len(engines) * grid.replicas
    runs = grid.size
    held = min(runs, max(workers, 1))
    live = [s for s in scenes if s.disorder < 1.0]
    if not live or (site_bands < CERTAINLY_SHORT and runs * RUN_OVERHEAD < SAY_SECONDS):
        largest = max(scenes, key=lambda s: s.n_sites)
        return RunBudget(runs * RUN_OVERHEAD / held, 0.0, 0,
                         _memory(largest, engines, max(bands)) * held)
    largest = max(live, key=lambda s: s.n_sites)
    smallest = min(live, key=lambda s: s.n_sites)
    rate, per_band, measured = 0.0, 0.0, 0
    for name in engines:
        for sc in ([largest, smallest] if smallest is not largest else [largest]):
            engine = grid.engine_for(name, sc)
            sim = Simulation(sc, engine=engine, rng=grid.seed)
            # runs=: weigh the probe against the whole grid's work, not one run's
            got = probe(sim, max(bands), runs=max(runs, 1), max_seconds=max_seconds)
            del sim
            rate = max(rate, got.per_band / sc.n_sites)
            measured += got.measured
            if sc is largest:
                per_band = max(per_band, got.per_band)
    longest = rate * largest.n_sites * max(bands) + RUN_OVERHEAD
    seconds = max((rate * site_bands + runs * RUN_OVERHEAD) / held, longest)
    return RunBudget(seconds, per_band, measured, _memory(largest, engines, max(bands)) * held)


def _memory(scene, engines, bands: int) -> int:
    from .sizing import estimate

    out = 0
    for name in engines:
        try:
            out = max(out, estimate(scene, name, bands=bands, runtime=True).total)
        except ValueError:
            out = max(out, estimate(scene, "scipy", bands=bands, runtime=True).total)
    return out
