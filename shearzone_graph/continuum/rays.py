r"""The primary solver of the continuum (Unger) model: rays shot from the singular ends.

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

All lengths are in units of ``R_s``. Results are cached per height
(:func:`functools.lru_cache`), and :func:`unger_transition` is computed once per process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import ode, solve_ivp
from scipy.optimize import brentq, minimize_scalar

from .._signals import held
from ._checks import check_kind, check_ratio

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from numpy.typing import ArrayLike

__all__ = ["UngerBand", "UngerTransition", "unger_band", "band_curve", "unger_curves",
           "unger_transition", "bottom_radius", "curve_cost"]

_RTOL = 1e-12
_ATOL = 1e-14
_EPS = 1e-7          # start of the shot, as a fraction of H, from the singular end
_S_MAX = 50.0        # arc-length horizon of one shot (bands have length < 4)


# --------------------------------------------------------------------------
# The ray equation and the shots from the singular ends
# --------------------------------------------------------------------------

def _rhs(s, y, H):
    r, h, th, _ = y.tolist()      # Python floats: the same arithmetic, 4x faster than numpy's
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


def _dop853(H: float, solout=None):
    """Hairer's DOP853 (Fortran, through ``scipy.integrate.ode``) on the ray equation."""
    # the right-hand side closes over H: scipy passes f_params on to solout as well
    sol = ode(lambda s, y: _rhs(s, y, H)).set_integrator("dop853", rtol=_RTOL, atol=_ATOL,
                                                         nsteps=1_000_000)
    if solout is not None:
        sol.set_solout(solout)
    return sol


def _targets(y, H: float):
    """The three lines a shot can reach: ``h = 0`` (bottom), ``r = 0`` (axis), ``h = H``."""
    return (y[1], y[0], H - y[1])


def _shot_end(kind: str, end: float, H: float):
    """Which line the shot from ``end`` reaches first (0 bottom, 1 axis, 2 surface, or
    ``None`` within the arc-length horizon), and the state ``(r, h, theta, S)`` there.

    The same integration as :func:`_shoot` (DOP853, rtol 1e-12) without its Python-level
    stepping, which costs most of the time: the Fortran integrator runs until a step ends on
    or past a line; the crossing inside that step is then found by Newton's method in the arc
    length (each iterate integrated from the step's start; ``d h/ds = sin theta``,
    ``d r/ds = cos theta``). It agrees with :func:`_shoot`'s events to about 1e-11 and is
    about 4x faster (tests/unit/test_continuum.py).
    """
    # an interrupt inside the integrator's callbacks would not stop it: it would read as a
    # failed shot. Held, it acts as soon as the shot is over.
    with held():
        return _shot_end_held(kind, end, H)


def _shot_end_held(kind: str, end: float, H: float):
    y0 = _start(kind, end, H)
    last = {"before": (0.0, np.asarray(y0, float))}

    def solout(s, y):
        if min(_targets(y, H)) <= 0.0:
            last["after"] = (s, np.array(y))
            return -1
        last["before"] = (s, np.array(y))
        return 0

    _dop853(H, solout).set_initial_value(y0, 0.0).integrate(_S_MAX)
    if "after" not in last:
        return None, None
    (s0, y_0), (s1, y_1) = last["before"], last["after"]
    first = None
    for k in range(3):
        g0, g1 = _targets(y_0, H)[k], _targets(y_1, H)[k]
        if g1 > 0.0:
            continue
        s = s0 + (s1 - s0) * g0 / (g0 - g1)
        for _ in range(12):
            y = _dop853(H).set_initial_value(y_0, s0).integrate(s)
            slope = (math.sin(y[2]), math.cos(y[2]), -math.sin(y[2]))[k]
            if slope == 0.0:
                break
            ds = _targets(y, H)[k] / slope
            s -= ds
            if abs(ds) <= 1e-15 * (1.0 + abs(s)):
                break
        if first is None or s < first[0]:
            first = (s, k)
    s, k = first
    return k, _dop853(H).set_initial_value(y_0, s0).integrate(s)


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
    H = check_ratio(H_over_Rs)
    line, y = _shot_end(check_kind(kind), float(end), H)
    if line == 0:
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
    H = check_ratio(H_over_Rs)
    kind = check_kind(kind)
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


def unger_curves(ratios: ArrayLike) -> pd.DataFrame:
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
        H = check_ratio(H)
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
