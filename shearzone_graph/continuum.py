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

Method (primary): rays shot from the singular ends
---------------------------------------------------
The band is a geodesic of the metric ``n ds`` with ``n = r^2 (H - h)``. With
the tangent ``t = (cos theta, sin theta)`` in the ``(r, h)`` plane, the
Euler-Lagrange (ray) equation ``d(n t)/ds = grad n`` reads

.. math::  \frac{d\theta}{ds} = \frac{n_h \cos\theta - n_r \sin\theta}{n}
           = -\frac{\cos\theta}{H - h} - \frac{2 \sin\theta}{r}.

``n`` depends on both coordinates, so there is no Snell invariant; the ODE is
integrated numerically (DOP853, rtol 1e-12) together with ``dS/ds = n``.

Both targets are lines where the weight vanishes, and that fixes how a band
can meet them. Near the surface ``n ~ r^2 z`` (``z = H - h``): the first
integral of ``int z sqrt(1 + r'^2) dz``-type problems is
``z r'/sqrt(1 + r'^2) = c``, and a curve can reach ``z = 0`` only if
``c = 0``, i.e. **vertically**; expanding the Euler-Lagrange equation
``d/dz (r^2 z r_z) = 2 r z + ...`` gives the regular local solution
``r = R_c + z^2/(2 R_c) + O(z^3)``. Near the axis ``n ~ r^2 (H - h)``, the
same argument with ``r^2 h'/sqrt(1 + h'^2) = c`` forces ``c = 0``: the curve
meets the axis **horizontally**, ``h = h_top - r^2 / (6 (H - h_top)) + O(r^3)``.
All other rays turn away before reaching a zero-weight line.

So every extremal is found by shooting *backwards* from its end: start on
the local series a distance ``1e-7 H`` from the target (the perturbation
modes ``~ log z`` and ``~ 1/r`` decay away from the singular line, so this
start is stable), integrate towards the bottom, and record the radius
``G`` where the ray hits ``h = 0``. Extremals are the roots of
``G(R_c) = 1`` (open) and ``G(h_top) = 1`` (closed). ``G`` of the open
family has one minimum; ``G`` of the closed family has one maximum; both
tend to ``sqrt(2) H`` at the corner ``(0, H)``. A root on the branch where
``dG/d(end) > 0`` is a local minimum of ``S`` (the field of rays from the
target has not folded before it reaches the bottom); a root on the other
branch is a saddle. Hence

* the open family is a local minimum iff ``min G_open <= 1``; it vanishes at
  ``open_vanishes``, where ``min G_open = 1``;
* the closed family is a local minimum iff ``max G_closed >= 1``; it appears
  at ``closed_appears``, where ``max G_closed = 1``;
* between them both are local minima (hysteresis) and the global minimum
  switches where ``S_open = S_closed`` (``switch``).

Method (independent check): direct discretised-path optimisation
-----------------------------------------------------------------
:func:`discretised_band` minimises the midpoint-rule cost of an ``N``-segment
polygon with Newton's method (exact tridiagonal Hessian), from a crude
starting curve, with no use of the ray equation. Open bands are polygons
``(r_i, h_i)`` with ``h_i = H i/N`` and free ``r_1..r_N``; closed bands are
polygons ``rho_i (cos phi_i, sin phi_i)`` with ``phi_i = (pi/2) i/N`` and free
``rho_1..rho_N`` (``rho_N = h_top``). The error is ``O(N^-2)``; a Richardson
step from ``N`` and ``2N`` removes it. Measured agreement of the two methods
(``N = 400``, ``docs/continuum.md``): ``R_c`` to < 5e-7 relative, ``h_top``
to < 4e-6, ``S`` to < 1e-10 and the switch point to 2e-11. Within about
0.005 of its fold the closed family's basin is too shallow for the polygon,
which then slides onto the surface; that is reported as NaN.

Small-H asymptote of the surface position
-----------------------------------------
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

Results are cached per height (:func:`functools.lru_cache`), and
:func:`unger_transition` is computed once per process.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.optimize import brentq, minimize_scalar

__all__ = [
    "UngerBand", "UngerTransition", "unger_band", "band_curve", "unger_curves",
    "unger_transition", "small_height_gap", "bottom_radius", "discretised_band",
    "discretised_curves", "discretised_transition", "curve_cost", "RATIO_RANGE",
]

#: The range of ``H/R_s`` the solver is validated for.
RATIO_RANGE = (0.02, 3.0)

_RTOL = 1e-12
_ATOL = 1e-14
_EPS = 1e-7          # start of the shot, as a fraction of H, from the singular end
_S_MAX = 50.0        # arc-length horizon of one shot (bands have length < 4)


# --------------------------------------------------------------------------
# The ray equation and the shots from the singular ends
# --------------------------------------------------------------------------

def _rhs(s, y, H):
    r, h, th, _ = y
    z = H - h
    c, sn = math.cos(th), math.sin(th)
    return [c, sn, -c / z - 2.0 * sn / r, r * r * z]


def _ev_bottom(s, y, H):
    return y[1]


def _ev_axis(s, y, H):
    return y[0]


def _ev_surface(s, y, H):
    return H - y[1]


for _e in (_ev_bottom, _ev_axis, _ev_surface):
    _e.terminal = True
    _e.direction = -1


def _check_ratio(H) -> float:
    H = float(H)
    if not math.isfinite(H) or H <= 0:
        raise ValueError(f"H/R_s must be a positive finite number, got {H!r}")
    return H


def _check_kind(kind: str) -> str:
    if kind not in ("open", "closed"):
        raise ValueError(f"kind must be 'open' or 'closed', got {kind!r}")
    return kind


def _start(kind: str, end: float, H: float):
    """Initial state on the local series, ``_EPS * H`` away from the target."""
    d = _EPS * H
    if kind == "open":          # r = R_c + z^2/(2 R_c), moving down (theta ~ -pi/2)
        Rc = end
        return [Rc + d * d / (2 * Rc), H - d, -0.5 * math.pi + math.atan(d / Rc),
                Rc * Rc * d * d / 2]
    zt = H - end                # h = h_top - r^2/(6 z_top), moving out (theta ~ 0)
    return [d, end - d * d / (6 * zt), math.atan(-d / (3 * zt)), zt * d ** 3 / 3]


def _shoot(kind: str, end: float, H: float, dense: bool = False):
    y0 = _start(kind, end, H)
    return solve_ivp(_rhs, (0.0, _S_MAX), y0, args=(H,), method="DOP853", rtol=_RTOL,
                     atol=_ATOL, events=(_ev_bottom, _ev_axis, _ev_surface),
                     dense_output=dense)


def bottom_radius(kind: str, end: float, H_over_Rs: float) -> tuple[float, float]:
    """Shoot the extremal that meets the target at ``end`` back to the bottom.

    Parameters
    ----------
    kind : {"open", "closed"}
        ``open``: ``end`` is the surface radius ``R_c/R_s`` (the ray leaves the
        surface vertically); ``closed``: ``end`` is ``h_top/R_s`` (it leaves
        the axis horizontally).
    end : float
        Where the extremal meets its target, in units of ``R_s``.
    H_over_Rs : float

    Returns
    -------
    G : float
        Radius (units of ``R_s``) where the ray reaches the bottom ``h = 0``;
        NaN if it reaches the axis or the surface first. The band from the
        split point is the ray with ``G = 1``.
    S : float
        Cost from the target to that bottom point.
    """
    H = _check_ratio(H_over_Rs)
    sol = _shoot(_check_kind(kind), float(end), H)
    if sol.t_events[0].size:
        y = sol.y_events[0][0]
        return float(y[0]), float(y[3])
    return math.nan, math.nan


def _G(kind, end, H):
    return bottom_radius(kind, end, H)[0]


def _open_gmin(H: float) -> tuple[float, float]:
    """``(argmin, min)`` of ``G_open(R_c)`` over ``0 < R_c < 1``."""
    res = minimize_scalar(lambda x: _G("open", x, H), bounds=(1e-4, 1.0), method="bounded",
                          options={"xatol": 1e-10})
    return float(res.x), float(res.fun)


def _closed_gmax(H: float) -> tuple[float, float]:
    """``(argmax, max)`` of ``G_closed(h_top)`` over ``0 < h_top < H``."""
    res = minimize_scalar(lambda f: -_G("closed", f * H, H), bounds=(1e-4, 1 - 1e-6),
                          method="bounded", options={"xatol": 1e-10})
    return float(res.x * H), float(-res.fun)


@lru_cache(maxsize=4096)
def _solve(kind: str, H: float):
    """End point and cost of the local-minimum extremal of ``kind``, or ``None``."""
    if kind == "open":
        lo, gmin = _open_gmin(H)
        if not gmin <= 1.0:
            return None
        hi = 1.0
        while _G("open", hi, H) < 1.0:
            hi *= 1.5
        if gmin == 1.0:
            end = lo
        else:
            end = brentq(lambda x: _G("open", x, H) - 1.0, lo, hi, xtol=1e-14, rtol=1e-14)
    else:
        hi, gmax = _closed_gmax(H)
        if not gmax >= 1.0:
            return None
        lo = 1e-9 * H
        if gmax == 1.0:
            end = hi
        else:
            end = brentq(lambda x: _G("closed", x, H) - 1.0, lo, hi, xtol=1e-14, rtol=1e-14)
    G, S = bottom_radius(kind, end, H)
    return float(end), float(S), float(G)


# --------------------------------------------------------------------------
# Public API: bands, curves, transition
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class UngerBand:
    """One continuum extremal band (a local minimum of ``S``), units of ``R_s``.

    Attributes
    ----------
    H_over_Rs : float
    kind : {"open", "closed"}
    end : float
        ``R_c/R_s`` (open) or ``h_top/R_s`` (closed).
    cost : float
        ``S`` in units ``R_s^4``.
    r, h : ndarray
        Points of the curve, split point ``(1, 0)`` first, target last (the
        last point lies exactly on the target).
    s : ndarray
        Arc length from the split point at each point.
    """

    H_over_Rs: float
    kind: str
    end: float
    cost: float
    r: np.ndarray
    h: np.ndarray
    s: np.ndarray

    @property
    def curve(self) -> np.ndarray:
        """The points as an ``(k, 2)`` array of ``(r, h)`` rows."""
        return np.column_stack([self.r, self.h])


def unger_band(H_over_Rs: float, kind: str = "open", n_points: int = 2001) -> UngerBand | None:
    """The continuum band of one family at one height, with its curve.

    Parameters
    ----------
    H_over_Rs : float
        Filling height in units of ``R_s``.
    kind : {"open", "closed"}
        Family: ends on the free surface or on the axis.
    n_points : int
        Points on the returned curve, uniform in arc length (the exact end
        point is appended, so there are ``n_points + 1``).

    Returns
    -------
    UngerBand or None
        ``None`` if the family has no local minimum at this height.

    Examples
    --------
    >>> b = unger_band(0.5, "open")
    >>> round(b.end, 6), float(b.r[0]), float(b.h[0]), float(b.h[-1])
    (0.854084, 1.0, 0.0, 0.5)
    """
    H = _check_ratio(H_over_Rs)
    kind = _check_kind(kind)
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points!r}")
    sol = _solve(kind, H)
    if sol is None:
        return None
    end, S, _ = sol
    shot = _shoot(kind, end, H, dense=True)
    s_end = float(shot.t_events[0][0])
    # Reverse: arc length from the split point. The shot starts _EPS*H from
    # the target; the last point is put exactly on it.
    s_shot = np.linspace(s_end, 0.0, n_points)
    y = shot.sol(s_shot)
    r, h = y[0].copy(), y[1].copy()
    r[0], h[0] = 1.0, 0.0          # the root is G = 1 to 1e-13
    d = _EPS * H
    if kind == "open":
        r = np.append(r, end)
        h = np.append(h, H)
    else:
        r = np.append(r, 0.0)
        h = np.append(h, end)
    s = np.append(s_end - s_shot, s_end + d)
    for a in (r, h, s):
        a.setflags(write=False)
    return UngerBand(H_over_Rs=H, kind=kind, end=end, cost=S, r=r, h=h, s=s)


def band_curve(H_over_Rs: float, kind: str = "open", n_points: int = 2001) -> np.ndarray:
    """Points ``(r, h)`` of the continuum band, split point first, as a ``(k, 2)`` array.

    Raises ``ValueError`` if the family has no local minimum at this height.
    """
    b = unger_band(H_over_Rs, kind, n_points)
    if b is None:
        raise ValueError(f"the {kind} family has no local minimum at H/R_s = {H_over_Rs}")
    return b.curve


def curve_cost(r, h, H_over_Rs: float) -> float:
    """``S = int r^2 (H - h) ds`` along a polygon, by the midpoint rule.

    Parameters
    ----------
    r, h : array_like
        Points of the curve (units of ``R_s``).
    H_over_Rs : float

    Returns
    -------
    float
    """
    r = np.asarray(r, dtype=float)
    h = np.asarray(h, dtype=float)
    rm = 0.5 * (r[1:] + r[:-1])
    hm = 0.5 * (h[1:] + h[:-1])
    ds = np.hypot(np.diff(r), np.diff(h))
    return float(np.sum(rm * rm * (float(H_over_Rs) - hm) * ds))


def unger_curves(ratios) -> "pandas.DataFrame":  # noqa: F821
    """Open and closed continuum bands over a set of heights.

    Parameters
    ----------
    ratios : array_like of float
        Values of ``H/R_s`` (validated range 0.02..3).

    Returns
    -------
    pandas.DataFrame
        One row per ratio, columns ``H_over_Rs``, ``S_open``, ``Rc_over_Rs``,
        ``S_closed``, ``htop_over_Rs``, ``global_branch``. Costs are in units
        ``R_s^4``. A family without a local minimum has NaN in its columns.
        ``global_branch`` is ``"open"`` or ``"closed"``, the family of lower
        cost among those that exist.

    Examples
    --------
    >>> df = unger_curves([0.5, 1.0])
    >>> list(df.global_branch)
    ['open', 'closed']
    """
    import pandas as pd

    rows = []
    for H in np.atleast_1d(np.asarray(ratios, dtype=float)):
        H = _check_ratio(H)
        o = _solve("open", H)
        c = _solve("closed", H)
        S_o, Rc = (o[1], o[0]) if o else (math.nan, math.nan)
        S_c, ht = (c[1], c[0]) if c else (math.nan, math.nan)
        if o and c:
            branch = "open" if S_o <= S_c else "closed"
        else:
            branch = "open" if o else "closed"
        rows.append((H, S_o, Rc, S_c, ht, branch))
    return pd.DataFrame(rows, columns=["H_over_Rs", "S_open", "Rc_over_Rs", "S_closed",
                                       "htop_over_Rs", "global_branch"])


@dataclass(frozen=True)
class UngerTransition:
    """The open/closed transition of the continuum model (values of ``H/R_s``).

    Attributes
    ----------
    switch : float
        Where ``S_open = S_closed``: the global minimum changes family.
    closed_appears : float
        Lower hysteresis limit: the closed family is a local minimum above it.
    open_vanishes : float
        Upper hysteresis limit: the open family is a local minimum below it.
    Rc_at_switch, htop_at_switch : float
        ``R_c/R_s`` and ``h_top/R_s`` of the two bands at the switch.
    Rc_at_vanish, htop_at_appear : float
        End points of the families at their fold (where they are marginal).
    """

    switch: float
    closed_appears: float
    open_vanishes: float
    Rc_at_switch: float
    htop_at_switch: float
    Rc_at_vanish: float
    htop_at_appear: float


@lru_cache(maxsize=1)
def unger_transition() -> UngerTransition:
    """Switch point and hysteresis limits of the continuum model (cached).

    Returns
    -------
    UngerTransition

    Examples
    --------
    >>> t = unger_transition()
    >>> t.closed_appears < t.switch < t.open_vanishes
    True
    """
    # Folds: the extremum of G over the family's end point touches 1.
    closed_appears = brentq(lambda H: _closed_gmax(H)[1] - 1.0, 0.5, 0.9, xtol=1e-12)
    open_vanishes = brentq(lambda H: _open_gmin(H)[1] - 1.0, 0.6, 1.0, xtol=1e-12)
    a = closed_appears + 1e-6
    b = open_vanishes - 1e-6
    switch = brentq(lambda H: _solve("open", H)[1] - _solve("closed", H)[1], a, b, xtol=1e-12)
    return UngerTransition(
        switch=float(switch), closed_appears=float(closed_appears),
        open_vanishes=float(open_vanishes),
        Rc_at_switch=_solve("open", switch)[0], htop_at_switch=_solve("closed", switch)[0],
        Rc_at_vanish=_open_gmin(open_vanishes)[0],
        htop_at_appear=_closed_gmax(closed_appears)[0])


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


# --------------------------------------------------------------------------
# Independent method: Newton on a discretised path
# --------------------------------------------------------------------------

def _polygon_parts(kind, H, N, b=1.0):
    """Base points ``A_i`` and directions ``d_i``: ``P_i = A_i + q_i d_i``.

    Open: ``P_i = (q_i, H i/N)``. Closed: ``P_i = q_i (cos phi_i, b sin phi_i)``,
    elliptic-polar coordinates whose aspect ``b`` is a guess of ``h_top`` (so
    the points spread evenly along a flat dome too).
    """
    i = np.arange(N + 1)
    if kind == "open":
        A = np.column_stack([np.zeros(N + 1), H * i / N])
        d = np.tile([1.0, 0.0], (N + 1, 1))
    else:
        phi = 0.5 * math.pi * i / N
        A = np.zeros((N + 1, 2))
        d = np.column_stack([np.cos(phi), b * np.sin(phi)])
        d[-1] = [0.0, b]
    return A, d


def _path_terms(P, H, need_hess=True):
    a, b = P[:-1], P[1:]
    D = b - a
    L = np.hypot(D[:, 0], D[:, 1])
    u = D / L[:, None]
    M = 0.5 * (a + b)
    r, z = M[:, 0], H - M[:, 1]
    n = r * r * z
    g = np.column_stack([2 * r * z, -r * r])
    f = n * L
    fa = 0.5 * g * L[:, None] - n[:, None] * u
    fb = 0.5 * g * L[:, None] + n[:, None] * u
    if not need_hess:
        return f, fa, fb, None
    K = np.zeros((len(L), 2, 2))
    K[:, 0, 0] = 2 * z
    K[:, 0, 1] = K[:, 1, 0] = -2 * r
    KL = 0.25 * K * L[:, None, None]
    gu = g[:, :, None] * u[:, None, :]        # g u^T
    ug = np.swapaxes(gu, 1, 2)                # u g^T
    Pp = (np.eye(2)[None] - u[:, :, None] * u[:, None, :]) * (n / L)[:, None, None]
    faa = KL - 0.5 * (gu + ug) + Pp
    fbb = KL + 0.5 * (gu + ug) + Pp
    fab = KL + 0.5 * gu - 0.5 * ug - Pp
    return f, fa, fb, (faa, fbb, fab)


def _newton(kind, H, N, q, b=1.0, tol=1e-13, maxit=500, max_step=0.02):
    A, d = _polygon_parts(kind, H, N, b)

    def terms(q, hess=True):
        P = A + q[:, None] * d
        return _path_terms(P, H, hess)

    def value(q):
        if kind == "closed" and np.any(q * d[:, 1] >= H):
            return math.inf
        return float(np.sum(terms(q, False)[0]))

    converged = False
    for _ in range(maxit):
        f, fa, fb, (faa, fbb, fab) = terms(q)
        S = float(np.sum(f))
        grad = np.zeros(N + 1)
        grad[:-1] += np.einsum("ij,ij->i", fa, d[:-1])
        grad[1:] += np.einsum("ij,ij->i", fb, d[1:])
        diag = np.zeros(N + 1)
        diag[:-1] += np.einsum("ij,ijk,ik->i", d[:-1], faa, d[:-1])
        diag[1:] += np.einsum("ij,ijk,ik->i", d[1:], fbb, d[1:])
        off = np.einsum("ij,ijk,ik->i", d[:-1], fab, d[1:])
        # q_0 is fixed (the split point): solve for q_1..q_N.
        g1, dg, od = grad[1:], diag[1:], off[1:]
        if np.max(np.abs(g1)) < tol * max(S, 1e-300) * N:
            converged = True
            break
        # Modified Newton: shift the tridiagonal Hessian until it is positive
        # definite (Cholesky succeeds), so every step is a descent step.
        lam = 0.0
        scale = float(np.max(np.abs(dg)))
        while True:
            ab = np.zeros((2, N))
            ab[0, 1:] = od
            ab[1] = dg + lam
            try:
                c = cholesky_banded(ab)
                step = -cho_solve_banded((c, False), g1)
                if np.all(np.isfinite(step)):
                    break
            except np.linalg.LinAlgError:
                pass
            lam = max(1e-10 * scale, 10 * lam)
        # A trust radius keeps the iteration in the basin of the local minimum
        # it starts in (the closed family's basin is shallow near its fold).
        t = min(1.0, max_step / max(float(np.max(np.abs(step))), 1e-300))
        while t > 1e-12:
            qn = q.copy()
            qn[1:] += t * step
            if np.all(qn[1:] > 0) and value(qn) <= S + 1e-4 * t * (step @ g1):
                break
            t *= 0.5
        else:
            break
        q = qn
        if lam == 0.0 and t == 1.0 and np.max(np.abs(step)) < 1e-11:
            converged = True        # a full, unshifted Newton step of negligible size
            break
    return q, value(q), converged


@lru_cache(maxsize=1024)
def _discretised(kind, H, N):
    i = np.arange(N + 1) / N
    if kind == "open":
        q, S, ok = _newton(kind, H, N, np.ones(N + 1))        # start: the vertical line
        if not ok or np.min(q) < 1e-2:
            return math.nan, math.nan, q    # slid into the corner: not an open minimum
        return float(q[-1]), float(S), q
    # Start from a low quarter ellipse (below the dome, away from the surface
    # where the polygon could slide to the corner), solve coarsely, then
    # re-solve with the coordinates' aspect matched to the coarse h_top.
    phi = 0.5 * math.pi * i
    b = 0.2 * min(H, 1.0) / max(H, 1.0)
    qc, _, _ = _newton(kind, H, 64, np.ones(65), b=b)
    b = float(qc[-1] * b)
    q, S, ok = _newton(kind, H, N, np.ones(N + 1), b=b)
    if not ok or np.max(q * b * np.sin(phi)) > H * (1 - 1e-9):
        return math.nan, math.nan, q        # slid onto the surface: not a closed minimum
    return float(q[-1] * b), float(S), q


def discretised_band(H_over_Rs: float, kind: str = "open", n_segments: int = 400,
                     richardson: bool = True) -> tuple[float, float]:
    """Independent check: the band by Newton minimisation of a discretised path.

    Parameters
    ----------
    H_over_Rs : float
    kind : {"open", "closed"}
        ``open``: polygon ``(r_i, H i/N)``; ``closed``: polygon
        ``rho_i (cos phi_i, sin phi_i)``, ``phi_i = (pi/2) i/N``.
    n_segments : int
        ``N``; with ``richardson`` also ``2N`` is solved.
    richardson : bool
        Combine ``N`` and ``2N`` as ``(4 x_2N - x_N)/3`` (the error is ``O(N^-2)``).

    Returns
    -------
    end, cost : float
        ``R_c/R_s`` or ``h_top/R_s``, and ``S``. If the family has no local
        minimum the optimiser slides to the corner or the bottom and the
        polygon slides onto the surface (closed) or into the corner (open),
        or the Newton iteration does not converge, and both are NaN.
    """
    H = _check_ratio(H_over_Rs)
    kind = _check_kind(kind)
    e1, s1, _ = _discretised(kind, H, int(n_segments))
    if not richardson:
        return e1, s1
    e2, s2, _ = _discretised(kind, H, 2 * int(n_segments))
    return (4 * e2 - e1) / 3, (4 * s2 - s1) / 3


def discretised_curves(ratios, n_segments: int = 400):
    """:func:`unger_curves` recomputed with :func:`discretised_band` (no NaN masking).

    Returns
    -------
    pandas.DataFrame
        Columns ``H_over_Rs``, ``S_open``, ``Rc_over_Rs``, ``S_closed``, ``htop_over_Rs``.
    """
    import pandas as pd

    rows = []
    for H in np.atleast_1d(np.asarray(ratios, dtype=float)):
        Rc, So = discretised_band(H, "open", n_segments)
        ht, Sc = discretised_band(H, "closed", n_segments)
        rows.append((float(H), So, Rc, Sc, ht))
    return pd.DataFrame(rows, columns=["H_over_Rs", "S_open", "Rc_over_Rs", "S_closed",
                                       "htop_over_Rs"])


@lru_cache(maxsize=4)
def discretised_transition(n_segments: int = 400) -> float:
    """The switch ``S_open = S_closed`` by the discretised-path method alone."""
    f = lambda H: (discretised_band(H, "open", n_segments)[1]  # noqa: E731
                   - discretised_band(H, "closed", n_segments)[1])
    return float(brentq(f, 0.71, 0.74, xtol=1e-10))


# --------------------------------------------------------------------------
# CLI: write the curves as CSV
# --------------------------------------------------------------------------

def main(argv=None) -> int:
    """``python -m shearzone_graph.continuum --out curves.csv``: write :func:`unger_curves`."""
    p = argparse.ArgumentParser(prog="python -m shearzone_graph.continuum",
                                description="Continuum Unger-model curves (alpha = 1) as CSV.")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--min", type=float, default=RATIO_RANGE[0], help="smallest H/R_s")
    p.add_argument("--max", type=float, default=RATIO_RANGE[1], help="largest H/R_s")
    p.add_argument("--num", type=int, default=150, help="number of heights")
    a = p.parse_args(argv)
    df = unger_curves(np.linspace(a.min, a.max, a.num))
    df.to_csv(a.out, index=False)
    t = unger_transition()
    print(f"wrote {len(df)} rows to {a.out}; switch H/R_s = {t.switch:.6f}, hysteresis "
          f"[{t.closed_appears:.6f}, {t.open_vanishes:.6f}]")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
