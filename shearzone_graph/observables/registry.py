"""What a run can measure: the :class:`Observable` type and the one registry of them.

An observable is one of two kinds:

* a **field** (:class:`FieldObservable`): an integer per site and band, summed exactly in the
  blocks of :class:`~shearzone_graph.observables.accumulator.BlockAccumulator`; its
  checkpoint state is its blocks, written as plain fields (:meth:`FieldObservable.to_field`);
* a **series** (:class:`SeriesObservable`): values per band, appended to the run's per-band
  series (:meth:`Observable.record`); its checkpoint state is those series.

Each names what it puts in the result (:meth:`Observable.result`). :data:`REGISTRY` holds
them all, in the order a run's ``observe`` is written; :data:`DEFAULT_OBSERVE` is the set a
run records unless told otherwise.

Examples
--------
>>> REGISTRY["omega"].kind, REGISTRY["costs"].kind
('field', 'series')
>>> field_names(("costs", "occurrence", "omega"))
('omega', 'occurrence')
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from .geometry import band_omega2_flood

__all__ = ["Observable", "FieldObservable", "SeriesObservable", "REGISTRY", "DEFAULT_OBSERVE",
           "FIELDS", "field_names", "observed"]


class Observable:
    """What a run measures, per band.

    Attributes
    ----------
    name : str
        The name in ``observe``.
    kind : {"field", "series"}
        A per-site field accumulated in blocks, or a per-band series.
    records : tuple of str
        The per-band series it adds to the run's (checkpointed with them).
    """

    name: str = ""
    kind: str = "series"
    records: tuple = ()

    def record(self, band) -> dict:
        """The values it appends per band: ``{series key: value}``, one per :attr:`records`."""
        return {}

    def result(self, series: dict) -> dict:
        """What it puts in the result, from the run's per-band series (``key: ndarray``).

        Keys that are fields of :class:`~shearzone_graph.analysis.SimulationResult` fill
        them; any other key goes into the result's ``per_band`` dict.
        """
        return {}

    def __repr__(self) -> str:
        return f"<{self.kind} observable {self.name!r}>"


class SeriesObservable(Observable):
    """A per-band series: what each band records and what the result exposes.

    Parameters
    ----------
    name : str
    records : dict of str to callable
        Series key and the function of the band it records (empty: the series is one the
        run always records).
    result : callable
        ``series dict -> dict`` of what it puts in the result.
    """

    kind = "series"

    def __init__(self, name: str, records: dict, result):
        self.name = name
        self._record = dict(records)
        self.records = tuple(self._record)
        self._result = result

    def record(self, band) -> dict:
        """The values it appends for ``band``."""
        return {k: f(band) for k, f in self._record.items()}

    def result(self, series: dict) -> dict:
        """What it puts in the result (see :meth:`Observable.result`)."""
        return self._result(series)


class FieldObservable(Observable):
    """A per-site integer field of each band, summed in blocks.

    Attributes
    ----------
    scale : int
        The field's integers per unit: a block's mean is ``block / (scale * bands *
        band_weight)``.
    difference : bool
        Held as a difference array along ``r`` (``(n_r + 1, n_h)``), summed when read.
    """

    kind = "field"
    scale = 1
    difference = False

    def store_shape(self, shape) -> tuple:
        """The shape of a block in its internal form."""
        n_r, n_h = shape
        return (n_r + 1, n_h) if self.difference else (n_r, n_h)

    def band_updates(self, geometry, sites: np.ndarray):
        """``(flat positions, values)`` of one band, unweighted; None: use :meth:`band_field`."""
        raise NotImplementedError

    def band_field(self, scene, sites: np.ndarray) -> np.ndarray:
        """One band's whole field (when :meth:`band_updates` returns None)."""
        raise NotImplementedError

    def add_dense(self, block: np.ndarray, arr: np.ndarray) -> None:
        """Add a whole field ``arr`` into a dense internal ``block`` (in place)."""
        if self.difference:
            block[:-1] += arr
            block[1:] -= arr
        else:
            block[...] += arr

    def to_field(self, block: np.ndarray) -> np.ndarray:
        """A dense internal block as its plain field."""
        return np.cumsum(block, axis=0)[:-1] if self.difference else block

    def from_field(self, arr: np.ndarray, shape) -> np.ndarray:
        """A plain field (``shape``) in the internal form (a new array)."""
        arr = np.asarray(arr, dtype=np.int64)
        if not self.difference:
            return arr.copy()
        if not arr.size:
            return np.zeros(self.store_shape(shape), dtype=np.int64)
        return np.diff(arr, axis=0, prepend=0, append=0)


class _Omega(FieldObservable):
    """``2 * omega`` of each band (2 inner, 1 on the band), by the row-crossing rule."""

    name = "omega"
    scale = 2
    difference = True

    def band_updates(self, geometry, sites):
        return geometry.omega2_updates(sites)

    def band_field(self, scene, sites):
        return band_omega2_flood(scene, sites).astype(np.int64)


class _Occurrence(FieldObservable):
    """1 on each band site: the fraction of bands through a site, P(r, h)."""

    name = "occurrence"

    def band_updates(self, geometry, sites):
        n_h = geometry.n_h
        return sites[:, 0] * n_h + sites[:, 1], np.ones(len(sites), dtype=np.int64)


def _kinds_open(series):
    return np.asarray(series["end_r"], dtype=np.int64) > 0


def _ends(series):
    return {"ends_r": np.asarray(series["end_r"], dtype=np.int64),
            "ends_h": np.asarray(series["end_h"], dtype=np.int64),
            "kinds_open": _kinds_open(series)}


def _costs(series):
    return {"costs": np.array(series["cost"]), "kinds_open": _kinds_open(series)}


def _lengths(series):
    return {"lengths": np.asarray(series["length"], dtype=np.int64)}


#: Every observable, by name, in the order of ``observe``.
REGISTRY: dict[str, Observable] = {o.name: o for o in (
    _Omega(), _Occurrence(),
    SeriesObservable("ends", {}, _ends),
    SeriesObservable("costs", {}, _costs),
    SeriesObservable("lengths", {"length": lambda band: len(band.sites)}, _lengths),
)}

#: What a run records unless told otherwise.
DEFAULT_OBSERVE = ("omega", "occurrence", "ends", "costs")

#: The field observables (what a block accumulator can hold).
FIELDS = tuple(n for n, o in REGISTRY.items() if o.kind == "field")


def observed(observe: Iterable[str]) -> tuple:
    """The observables of ``observe``, in registry order."""
    observe = tuple(observe)
    return tuple(o for n, o in REGISTRY.items() if n in observe)


def field_names(observe: Iterable[str]) -> tuple:
    """The names of the field observables in ``observe``, in registry order."""
    return tuple(o.name for o in observed(observe) if o.kind == "field")
