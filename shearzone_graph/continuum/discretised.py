r"""The independent check of the continuum solver: direct discretised-path optimisation.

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
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.optimize import brentq

from ._checks import check_kind, check_ratio

__all__ = ["discretised_band", "discretised_curves", "discretised_transition"]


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
    H = check_ratio(H_over_Rs)
    kind = check_kind(kind)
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
