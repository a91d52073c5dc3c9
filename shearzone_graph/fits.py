"""Error-function fits of the zone on the surface and on the axis.

Surface: ``omega(r, H) = (1 - erf((r - R_c)/W)) / 2`` gives the position
``R_c`` and width ``W``. Axis: ``omega(0, h) = (1 - erf((h - h_top)/W_c)) / 2``
gives ``h_top`` and ``W_c`` of a closed zone. A fit that does not apply says
so in its ``status`` and carries NaN, never a silent number:

``ok``
    fitted; errors from the block jackknife where blocks are given.
``no_open_bands`` / ``no_closed_bands``
    the profile is identically 0 (surface) or 1 (axis): there is no zone there.
``narrower_than_lattice``
    the profile jumps from ~1 to ~0 within one site: ``W`` < 1 lattice unit
    cannot be resolved; ``position`` is the jump, ``width`` NaN. Also when
    the fitted width is below one site, even for a profile that would
    otherwise be ``at_boundary``.
``at_boundary``
    the profile does not reach 1 at its inner end or 0 at its outer end (the
    zone is pressed against the axis, the bottom or the outer wall): the
    numbers are fitted but biased; read them with care.
``fit_failed``
    the optimiser did not converge.

Goodness of fit: :func:`fit_profile_blocks` reports the fit's ``chi2``, its
degrees of freedom ``dof`` and the p-value ``p`` on the :class:`ZoneFit`, against
per-point errors from the blocks (:func:`fit_quality`, :class:`FitQuality`; the
same measure grades every fit of ``validation/``). A fit with ``p`` below
:data:`P_REJECT` is *rejected*: the erf does not describe the profile within its
errors.

Impossible numbers are never reported: a fitted centre outside the lattice
(``R_c`` beyond ``[0, R_max]``, ``h_top`` beyond ``[0, H]``, extrapolated by
the erf from a profile that never crosses 1/2) makes the position and the
width NaN; a width wider than the whole lattice makes the width NaN. The fit
keeps its status (typically ``at_boundary``) and says why in ``reason``, and
NaN is written as ``null`` in JSON, an empty CSV cell and SQL ``NULL``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


from ._typing import ArrayLike
from .stats import block_jackknife

__all__ = ["ZoneFit", "FitQuality", "P_REJECT", "erf_profile", "fit_profile", "fit_profile_blocks",
           "fit_quality", "least_squares_erf",
           "profile_quality"]

# A profile value within this of 0 or 1 counts as "reached" (one band in 200).
_EDGE_TOL = 0.005


#: A fit whose p-value lies below this is rejected by its own chi^2.
P_REJECT = 0.05


@dataclass(frozen=True)
class FitQuality:
    """A fit's chi^2 against per-point errors, its p-value, and the error scale it implies.

    Parameters
    ----------
    chi2 : float
        ``sum(((data - model) / error)^2)`` over the points with a positive error.
    dof : int
        Those points less the fitted parameters (0 or less: nothing left to test).
    p : float
        ``P(chi^2_dof >= chi2)``, the chi^2 survival function; NaN without a degree
        of freedom.
    scale : float
        ``sqrt(chi2 / dof)`` for a rejected fit (``p`` < :data:`P_REJECT`), else 1:
        the factor by which a rejected fit's parameter errors are widened (the
        Birge ratio; it is never below 1).

    Examples
    --------
    >>> q = FitQuality.of(6.0, 2)
    >>> round(q.p, 4), q.rejected, round(q.scale, 4)
    (0.0498, True, 1.7321)
    """

    chi2: float
    dof: int
    p: float
    scale: float

    @classmethod
    def of(cls, chi2: float, dof: int) -> FitQuality:
        """The quality of a fit with this ``chi2`` and ``dof``.

        Parameters
        ----------
        chi2 : float
            The fit's chi^2.
        dof : int
            Its degrees of freedom.

        Returns
        -------
        FitQuality
            ``p`` from the chi^2 survival function, ``scale`` as in the class.
        """
        from scipy.special import chdtrc

        chi2, dof = float(chi2), int(dof)
        if dof <= 0 or not math.isfinite(chi2):
            return cls(chi2, dof, float("nan"), 1.0)
        p = float(chdtrc(dof, chi2))
        scale = math.sqrt(chi2 / dof) if p < P_REJECT else 1.0
        return cls(chi2, dof, p, max(scale, 1.0))

    @property
    def rejected(self) -> bool:
        """Whether the fit's own chi^2 rejects it (``p`` < :data:`P_REJECT`)."""
        return bool(self.p < P_REJECT)

    @property
    def chi2_dof(self) -> float:
        """``chi2 / dof`` (NaN without a degree of freedom)."""
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def to_dict(self) -> dict:
        """The fields, with ``chi2_dof`` and ``rejected``.

        Returns
        -------
        dict
            ``chi2``, ``dof``, ``chi2_dof``, ``p``, ``scale``, ``rejected``.
        """
        return {"chi2": self.chi2, "dof": self.dof, "chi2_dof": self.chi2_dof, "p": self.p,
                "scale": self.scale, "rejected": self.rejected}

    def text(self) -> str:
        """``chi2/dof = 6.00/2, p = 0.05`` (and ``rejected`` where it is).

        Returns
        -------
        str
            One phrase for a report.
        """
        if self.dof <= 0:
            return f"chi2 = {self.chi2:.3g} with no degree of freedom left (not testable)"
        return (f"chi2/dof = {self.chi2:.3g}/{self.dof} = {self.chi2_dof:.2f}, p = {self.p:.2g}"
                + (" (rejected)" if self.rejected else ""))


def fit_quality(residuals: ArrayLike, errors: ArrayLike, n_params: int) -> FitQuality:
    """:class:`FitQuality` of a fit from its residuals and the data's per-point errors.

    Points whose error is not positive and finite carry no weight and are left out of
    both ``chi2`` and ``dof``. The sum is correctly rounded (as in the fit; see
    :func:`least_squares_erf`).

    Parameters
    ----------
    residuals : array_like of float
        ``data - model`` at each point.
    errors : array_like of float
        The standard error of each data point.
    n_params : int
        Parameters fitted (they take that many degrees of freedom).

    Returns
    -------
    FitQuality

    Examples
    --------
    >>> q = fit_quality([1.0, -2.0, 2.0], [1.0, 1.0, 2.0], 1)
    >>> q.chi2, q.dof
    (6.0, 2)
    """
    r = np.asarray(residuals, dtype=float).ravel()
    e = np.asarray(errors, dtype=float).ravel()
    use = np.isfinite(e) & (e > 0) & np.isfinite(r)
    z = r[use] / e[use]
    return FitQuality.of(_dot(z, z), int(use.sum()) - int(n_params))


# The names the CLI prints for a fit's position and width.
_NAMES = {"surface": ("R_c", "W", "r"), "axis": ("h_top", "W_c", "h")}


@dataclass(frozen=True)
class ZoneFit:
    """Position and width of a zone from an erf fit, with errors and a status.

    Parameters
    ----------
    position, width : float
        The fitted centre and width (NaN where they do not apply or would
        lie outside the lattice).
    position_err, width_err : float
        Their errors (jackknife over blocks, or the fit's own).
    status : str
        See the module's list (``ok``, ``at_boundary`` ...).
    reason : str
        Why a fitted number was withheld (empty when none was).
    chi2, dof, p : float, int, float
        The fit's chi^2 against the per-point errors of the blocks, its degrees of
        freedom and its p-value (:func:`fit_profile_blocks`); NaN, 0, NaN where
        they were not measured (a fit without blocks, or one that did not apply).
    """

    position: float
    width: float
    position_err: float
    width_err: float
    status: str
    reason: str = ""
    chi2: float = float("nan")
    dof: int = 0
    p: float = float("nan")

    def to_dict(self) -> dict:
        """The fields as a dict.

        Returns
        -------
        dict
            NaN kept (:func:`~shearzone_graph.persist.json_value` maps it to ``None``).
        """
        return asdict(self)

    @property
    def ok(self) -> bool:
        """Whether the fit succeeded (status ``ok``)."""
        return self.status == "ok"

    @property
    def quality(self) -> FitQuality:
        """The fit's :class:`FitQuality` (``rejected`` where ``p`` < :data:`P_REJECT`)."""
        return FitQuality.of(self.chi2, self.dof)


def erf_profile(x, position, width):
    """``(1 - erf((x - position)/width)) / 2``."""
    from scipy.special import erf   # here, as in the fit: reading results imports no scipy

    return 0.5 * (1.0 - erf((np.asarray(x, dtype=float) - position) / width))


def _nan(status, position=np.nan):
    return ZoneFit(float(position), np.nan, np.nan, np.nan, status)


def _classify(y, kind):
    y = np.asarray(y, dtype=float)
    if kind == "surface" and np.all(y <= _EDGE_TOL):
        return "no_open_bands"
    if kind == "axis" and np.all(y >= 1 - _EDGE_TOL):
        return "no_closed_bands"
    inner = (y > _EDGE_TOL) & (y < 1 - _EDGE_TOL)
    if inner.sum() <= 1 and y[0] >= 1 - _EDGE_TOL and y[-1] <= _EDGE_TOL:
        return "narrower_than_lattice"
    if y[0] < 1 - _EDGE_TOL or y[-1] > _EDGE_TOL:
        return "at_boundary"
    return "ok"


def _initial(x, y):
    """Start at the half-height crossing; width from the integral of y(1-y) = 0.399 W."""
    c0 = _step_position(x, y) if y[0] > y[-1] else float(np.mean(x))
    w0 = float(np.sum(y * (1 - y)) * (x[1] - x[0]) / 0.3989)
    return c0, max(w0, 0.5)


def _step_position(x, y):
    y = np.asarray(y, dtype=float)
    return float(np.interp(0.5, y[::-1], np.asarray(x, float)[::-1]))


#: The fit stops when a step changes both parameters by less than this, relative.
_XTOL = 1e-12

#: ... or lowers the sum of squares by less than this, relative.
_FTOL = 1e-15

#: The fit stops once the width falls below this fraction of the data's spacing.
_STEP_WIDTH = 1e-2

#: ... or once the residuals' root mean square is below this (an exact fit: a profile of
#: band fractions has a resolution of one band in the run, far coarser).
_EXACT_RMS = 1e-9

#: ... or once the position or the width lies this many lattice extents away (a fit with
#: its minimum at infinity: the caller withholds such numbers).
_AWAY = 1e6

#: Iterations after which a fit that has not stopped counts as failed.
_MAX_ITER = 500


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum(a * b)``, correctly rounded (``math.fsum``).

    The fit's sums are exact functions of their terms, not of the BLAS kernel a CPU
    selects: ``a @ b`` goes through OpenBLAS's ``ddot``, whose summation order differs
    between kernels (on one AMD EPYC, forcing OpenBLAS's generic kernel moved a fitted
    ``R_c`` in its 12th digit). docs/reproducibility.md states the contract.
    """
    return math.fsum((a * b).tolist())


def _gauss(z: np.ndarray) -> np.ndarray:
    """``exp(-z^2)`` through the C library's ``exp``, element by element.

    numpy's ``exp`` has SIMD implementations chosen by the CPU at run time (AVX-512 on
    one CPU, the C library's on another), which may differ in the last bit; the C
    library's ``exp`` is the same function on every CPU.
    """
    return np.array([math.exp(-v * v) for v in z.tolist()], dtype=float)


def least_squares_erf(x, y, p0) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares fit of :func:`erf_profile` to ``(x, y)`` from ``p0 = (position, width)``.

    Levenberg-Marquardt with the analytic Jacobian on the two parameters. It finds the
    minimum ``scipy.optimize.curve_fit`` finds (the unweighted least squares, tested
    against it: a sum of squares no higher), without importing scipy.optimize (0.5 s a
    process, for the one model the package fits). Its arithmetic does not depend on
    the CPU: sums are correctly rounded and no BLAS, LAPACK or SIMD transcendental is
    used (docs/reproducibility.md).

    Returns
    -------
    p : ndarray, shape (2,)
        The fitted position and width (the width may come out negative: the model
        depends on it only through ``erf((x - position)/width)``).
    cov : ndarray, shape (2, 2)
        ``(J^T J)^-1 s^2`` at the minimum, ``s^2`` the residual variance (curve_fit's
        ``absolute_sigma=False``); infinite with fewer than three points or a singular
        ``J^T J``.

    Raises
    ------
    ValueError
        Non-finite data or start, or fewer than two points.
    RuntimeError
        No convergence within ``_MAX_ITER`` iterations.
    """
    from scipy.special import erfc

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    c, w = (float(v) for v in p0)
    if x.size < 2 or x.shape != y.shape:
        raise ValueError(f"an erf fit needs at least two points (got {x.size})")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.isfinite(c)
            and np.isfinite(w) and w != 0):
        raise ValueError("an erf fit needs finite data and a finite start with nonzero width")
    k = 1.0 / np.sqrt(np.pi)
    spacing = float(np.min(np.abs(np.diff(x))))
    centre, extent = 0.5 * float(x.min() + x.max()), max(float(np.ptp(x)), spacing)

    def residual(c, w):
        z = (x - c) / w
        return 0.5 * erfc(z) - y, z

    r, z = residual(c, w)
    S = _dot(r, r)
    lam = 1e-3
    for _ in range(_MAX_ITER):
        g = k * _gauss(z) / w          # d model / d position; times z: d / d width
        jw = z * g
        a11, a12, a22 = _dot(g, g), _dot(g, jw), _dot(jw, jw)
        b1, b2 = _dot(g, r), _dot(jw, r)
        if a11 == 0.0 and a22 == 0.0:        # the model is flat over the data: a stationary point
            return np.array([c, w]), np.full((2, 2), np.inf)
        scale = max(a11, a22)
        while True:
            d11 = a11 + lam * max(a11, 1e-12 * scale)
            d22 = a22 + lam * max(a22, 1e-12 * scale)
            det = d11 * d22 - a12 * a12
            if det > 0:
                dc = -(d22 * b1 - a12 * b2) / det
                dw = -(d11 * b2 - a12 * b1) / det
                cn, wn = c + dc, w + dw
            if det > 0 and np.isfinite(cn) and np.isfinite(wn) and wn != 0:
                rn, zn = residual(cn, wn)
                Sn = _dot(rn, rn)
                if Sn <= S:
                    break
            lam *= 10.0
            if lam > 1e20:          # no step lowers the sum any more: this is the minimum
                return np.array([c, w]), _covariance(x, c, w, S, k)
        small = (abs(dc) <= _XTOL * (abs(c) + _XTOL) and abs(dw) <= _XTOL * (abs(w) + _XTOL))
        flat = S - Sn <= _FTOL * S
        c, w, r, z, S = cn, wn, rn, zn, Sn
        lam = max(lam * 0.1, 1e-12)
        # a width far below the spacing: the profile is a step, which the erf approaches
        # without end (the caller reports a width under one site as not resolved)
        step = abs(w) < _STEP_WIDTH * spacing
        exact = S <= x.size * _EXACT_RMS ** 2
        # a profile with no erf-like crossing (flat, or rising) has its least squares at
        # infinity: the fit runs off, and its numbers lie far outside the lattice
        away = abs(c - centre) > _AWAY * extent or abs(w) > _AWAY * extent
        if small or flat or step or exact or away:
            return np.array([c, w]), _covariance(x, c, w, S, k)
    raise RuntimeError(f"the erf fit did not converge in {_MAX_ITER} iterations")


def _covariance(x, c, w, S, k):
    """``(J^T J)^-1 S / dof``, the 2 x 2 inverse written out (no LAPACK: see :func:`_dot`)."""
    z = (x - c) / w
    g = k * _gauss(z) / w
    jw = z * g
    dof = x.size - 2
    a11, a12, a22 = _dot(g, g), _dot(g, jw), _dot(jw, jw)
    det = a11 * a22 - a12 * a12
    # the condition number of the symmetric A: its eigenvalues' ratio
    half_trace = 0.5 * (a11 + a22)
    big = half_trace + math.hypot(0.5 * (a11 - a22), a12)
    small = det / big if big > 0 else 0.0
    if dof <= 0 or not (det > 0 and small > 0) or not math.isfinite(big / small) \
            or big / small > 1e15:
        return np.full((2, 2), np.inf)
    s = S / dof
    return np.array([[a22 / det * s, -a12 / det * s], [-a12 / det * s, a11 / det * s]])


def fit_profile(x: ArrayLike, y: ArrayLike, kind: str = "surface") -> ZoneFit:
    """Fit one profile (no error estimate beyond the fit itself).

    ``position_err``/``width_err`` are the fit's own standard errors, which
    ignore correlations between profile points: use :func:`fit_profile_blocks`
    for honest errors.

    Parameters
    ----------
    x, y : array_like of float
        The profile: ``r`` and ``omega(r, H)``, or ``h`` and ``omega(0, h)``.
    kind : {"surface", "axis"}
        Which profile it is (it decides the zone's direction and its status).

    Returns
    -------
    ZoneFit
        Centre and width with the fit's own errors, or NaN and a status.

    Examples
    --------
    >>> x = np.arange(40.0)
    >>> f = fit_profile(x, erf_profile(x, 20.3, 4.0))
    >>> f.status, round(f.position, 3), round(f.width, 3)
    ('ok', 20.3, 4.0)
    """
    status = _classify(y, kind)
    if status in ("no_open_bands", "no_closed_bands"):
        return _nan(status)
    if status == "narrower_than_lattice":
        return _nan(status, _step_position(x, y))
    try:
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        p, cov = least_squares_erf(x, y, _initial(x, y))
        err = np.sqrt(np.diag(cov)) if np.all(np.isfinite(cov)) else (np.nan, np.nan)
    except (RuntimeError, ValueError):
        return _nan("fit_failed")
    if abs(p[1]) < 1.0:
        # also under at_boundary: a fitted width below one site (0.22 for a
        # profile 1, 1, 0.5 at H = 1) is not a measurement, and the position is the
        # jump, known to within a site (as for a profile classified narrower): no error
        return _possible(ZoneFit(float(p[0]), np.nan, np.nan, np.nan,
                                 "narrower_than_lattice"), x, kind)
    return _possible(ZoneFit(float(p[0]), float(abs(p[1])), float(err[0]), float(err[1]),
                             status), x, kind)


def _possible(f: ZoneFit, x, kind: str) -> ZoneFit:
    """``f`` with the numbers the lattice cannot hold withheld (NaN), and the reason."""
    lo, hi = float(np.min(x)), float(np.max(x))
    pos_name, width_name, coord = _NAMES.get(kind, ("position", "width", "x"))
    tol = 1e-9 * max(hi - lo, 1.0)        # a centre on the edge, to rounding, is on the lattice
    if np.isfinite(f.position) and not lo - tol <= f.position <= hi + tol:
        return ZoneFit(np.nan, np.nan, np.nan, np.nan, f.status,
                       f"fitted {pos_name} = {f.position:.2f} lies outside the lattice "
                       f"({lo:g} <= {coord} <= {hi:g}); no fit")
    if np.isfinite(f.width) and f.width > hi - lo:
        return ZoneFit(f.position, np.nan, f.position_err, np.nan, f.status,
                       f"fitted {width_name} = {f.width:.2f} is wider than the lattice "
                       f"({hi - lo:g}); no width")
    return f


def fit_profile_blocks(x, profiles_per_block, weights=None, kind: str = "surface") -> ZoneFit:
    """Fit the pooled profile; errors from a jackknife over blocks of bands.

    The fit also reports its ``chi2``, ``dof`` and ``p`` (:class:`FitQuality`): the
    residuals of the pooled profile from the fitted erf, against each point's standard
    error, the block jackknife of its block mean, floored at the binomial error of the
    fitted value (:func:`profile_quality`). The chi^2 is approximate: neighbouring
    points share bands, so their errors are correlated and the chi^2 spreads wider than
    chi^2_dof (a correct erf is rejected more often than 5% of the time); the errors
    come from a few dozen blocks; and the fit it tests is the unweighted least squares
    (its chi^2 is no lower than the weighted fit's).

    The jackknife errors of position and width are **not** scaled by
    ``sqrt(chi2/dof)`` when the fit is rejected: they are the leave-one-block-out
    spread of the fitted numbers themselves, which holds whether or not the erf fits,
    and their calibration against independent runs (docs/accuracy.md) is of this
    estimator. A rejected fit says so in ``p``, and the run's notes name it: its
    position and width describe a profile that is not an erf within its errors.

    Parameters
    ----------
    x : array
    profiles_per_block : array, shape (n_blocks, len(x))
        Mean profile of each block (blocks longer than the autocorrelation time).
    weights : array, shape (n_blocks,), optional
        Bands per block (default equal).
    """
    P = np.asarray(profiles_per_block, dtype=float)
    nb = len(P)
    w = np.ones(nb) if weights is None else np.asarray(weights, dtype=float)

    def pooled(blocks, wts):
        return (wts[:, None] * np.asarray(blocks)).sum(axis=0) / wts.sum()

    def pooled_fit(blocks, wts) -> ZoneFit:
        return fit_profile(x, pooled(blocks, wts), kind)

    full = pooled_fit(P, w)
    if full.status not in ("ok", "at_boundary") or nb < 2 or full.reason:
        return full
    def position_width(blocks, wts):
        f = pooled_fit(blocks, wts)
        return f.position, f.width

    _, err = block_jackknife(P, position_width, weights=w)
    q = profile_quality(x, pooled(P, w), block_jackknife(P, pooled, weights=w)[1], full,
                        float(w.sum()) if weights is not None else float("inf"))
    return ZoneFit(full.position, full.width, float(err[0]), float(err[1]), full.status,
                   chi2=q.chi2, dof=q.dof, p=q.p)


def profile_quality(x, y, y_err, f: ZoneFit, bands: float = float("inf")) -> FitQuality:
    """:class:`FitQuality` of the erf ``f`` on the profile ``y`` with per-point errors ``y_err``.

    A profile of ``bands`` band fractions resolves no point better than the binomial
    error of the fitted value ``F``, ``sqrt(F (1 - F) / bands)``: each point's error is at
    least that (in the tails a few blocks hold the only bands, and their spread alone
    can be arbitrarily small). Points where the fit expects less than one band of either
    kind and every block agrees carry no information and are left out.

    Parameters
    ----------
    x, y, y_err : array_like of float
        The profile and the standard error of each of its points.
    f : ZoneFit
        The fit (its position and width; NaN ones give an untestable quality).
    bands : float
        Bands behind the profile (default: no binomial floor).

    Returns
    -------
    FitQuality
        Two parameters fitted.
    """
    from scipy.special import erfc

    if not (np.isfinite(f.position) and np.isfinite(f.width) and f.width > 0):
        return FitQuality.of(float("nan"), 0)
    model = 0.5 * erfc((np.asarray(x, dtype=float) - f.position) / f.width)
    e = np.asarray(y_err, dtype=float)
    floor = np.sqrt(model * (1.0 - model) / bands)
    expected = (bands * np.minimum(model, 1.0 - model) if math.isfinite(bands)
                else np.zeros_like(model))
    informative = (e > 0) | (expected >= 1.0)
    err = np.where(informative, np.maximum(e, floor), np.nan)
    return fit_quality(np.asarray(y, dtype=float) - model, err, 2)
