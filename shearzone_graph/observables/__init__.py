"""What one band does to the cut, and how the ensemble is accumulated.

* :mod:`~shearzone_graph.observables.geometry` - the ``2 * omega`` field of one band: the
  flood-fill oracle :func:`band_omega2_flood` and the row-crossing rule :func:`band_omega2`
  (:func:`band_omega2_directed` for directed bands), with their compiled kernels.
* :mod:`~shearzone_graph.observables.accumulator` - :class:`BlockAccumulator`, the exact
  integer sums of per-band fields in blocks whose length doubles.
* :mod:`~shearzone_graph.observables.registry` - the :class:`Observable` type (a per-site
  field or a per-band series) and :data:`REGISTRY`, the one registry of them.
"""

from __future__ import annotations

from .accumulator import BlockAccumulator
from .geometry import band_omega2, band_omega2_directed, band_omega2_flood
from .registry import DEFAULT_OBSERVE, REGISTRY, Observable

__all__ = ["band_omega2", "band_omega2_flood", "band_omega2_directed", "BlockAccumulator",
           "OBSERVABLES", "Observable", "REGISTRY", "DEFAULT_OBSERVE"]

#: The names of every registered observable.
OBSERVABLES = tuple(REGISTRY)
