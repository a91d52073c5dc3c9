r"""The small-``H`` asymptote of the continuum surface position.

For ``H << R_s`` write ``r = 1 - x`` with ``x = O(H^2)``, ``z = H - h =
H zeta`` and ``x = H^2 X(zeta)``. Then ``x' = dx/dz = H X'`` and

.. math::  S = H^2 \int_0^1 \zeta \,[\,1 + H^2 (X'^2/2 - 2X)
           + H^4 (X^2 - X X'^2 - X'^4/8) + O(H^6)\,]\, d\zeta .

The boundary conditions are ``X(1) = 0`` (the split point, ``zeta = 1`` is
the bottom) and regularity at the surface ``zeta = 0`` (the vertical end).
Expanding ``X = X_0 + H^2 X_1 + ...``:

* order ``H^2``: ``(zeta X_0')' = -2 zeta``, so ``X_0' = -zeta`` and
  ``X_0 = (1 - zeta^2)/2``;
* order ``H^4``: ``(zeta [X_1' - 2 X_0 X_0' - X_0'^3/2])' = zeta (2 X_0 -
  X_0'^2)``; with ``X_0`` inserted, ``zeta (X_1' + zeta - zeta^3/2) =
  zeta^2/2 - zeta^4/2``, so ``X_1' = -zeta/2`` and ``X_1 = (1 - zeta^2)/4``.

The surface gap is ``1 - R_c/R_s = H^2 X(0)``:

.. math::  1 - \frac{R_c}{R_s} = \frac12 \Big(\frac{H}{R_s}\Big)^2
           + \frac14 \Big(\frac{H}{R_s}\Big)^4 + O\Big(\big(\tfrac{H}{R_s}\big)^6\Big),

(:func:`small_height_gap`). The continuum Unger model thus has the
exponent 2 at small ``H``, not the empirical 2.5 of Fenistein et al. — the
"slight deviation from the power law at small H/R_s" noted in the paper.
"""

from __future__ import annotations

import numpy as np

__all__ = ["small_height_gap"]


def small_height_gap(H_over_Rs, order: int = 4):
    """Small-``H`` asymptote of ``1 - R_c/R_s`` (derivation in the module docstring).

    ``1 - R_c/R_s = x^2/2 + x^4/4 + O(x^6)`` with ``x = H/R_s``.

    Parameters
    ----------
    H_over_Rs : float or array_like
    order : {2, 4}
        Keep terms up to ``x^order``; the error is then ``O(x^(order+2))``.
    """
    x = np.asarray(H_over_Rs, dtype=float)
    if order == 2:
        return x ** 2 / 2
    if order == 4:
        return x ** 2 / 2 + x ** 4 / 4
    raise ValueError(f"order must be 2 or 4, got {order!r}")
