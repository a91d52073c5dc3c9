r"""The alpha = 1 continuum limit: the Unger model of split-bottom shear zones.

At ``alpha = 1`` the lattice strength is deterministic, ``u = r^2 (H - h)``,
and in the continuum the instantaneous band becomes the curve that minimises

.. math::  S[\gamma] = \int_\gamma r^2 (H - h)\, ds

from the split point ``(R_s, 0)`` to a target: the free surface ``h = H``
(an *open* band, ending at the surface radius ``R_c``) or the axis ``r = 0``
(a *closed* band, ending at the height ``h_top``). This is the model of Unger
et al. (PRL 92, 214301, 2004), the solid lines of Figs. 2 and 4 of Torok et
al. (PRE 75, 011305). All lengths here are in units of ``R_s`` (``R_s = 1``);
a lattice cost ``S_lat`` compares with ``R_s^4 S``.

The subpackage holds the two solvers apart, so each can check the other:

``rays``
    the primary method: extremals shot backwards from their singular ends
    (:func:`unger_band`, :func:`unger_curves`, :func:`unger_transition`,
    :func:`bottom_radius`);
``discretised``
    the independent check: Newton minimisation of a discretised path
    (:func:`discretised_band`, :func:`discretised_curves`,
    :func:`discretised_transition`);
``asymptotes``
    the small-``H`` expansion of the surface gap (:func:`small_height_gap`).

Importing this package is cheap; each solver loads (with scipy) on first use.
The command ``shearzone continuum`` writes :func:`unger_curves` as CSV.
"""

from __future__ import annotations

import importlib

#: The range of ``H/R_s`` the solver is validated for.
RATIO_RANGE = (0.02, 3.0)

_WHERE = {
    "UngerBand": "rays", "UngerTransition": "rays", "unger_band": "rays",
    "band_curve": "rays", "unger_curves": "rays", "unger_transition": "rays",
    "bottom_radius": "rays", "curve_cost": "rays",
    "discretised_band": "discretised", "discretised_curves": "discretised",
    "discretised_transition": "discretised",
    "small_height_gap": "asymptotes",
}

__all__ = sorted(_WHERE) + ["RATIO_RANGE"]


def __getattr__(name):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{where}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
