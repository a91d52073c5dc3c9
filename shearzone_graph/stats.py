"""Time-series statistics of the band dynamics: burn-in, stationarity, autocorrelation.

Successive bands are correlated (a refresh changes only the band's
neighbourhood), so every error bar here is built from the integrated
autocorrelation time or from blocks much longer than it.

Conventions
-----------
* ``tau_int = 1 + 2 sum_{t>=1} rho(t)``, so ``n_eff = n / tau_int`` (emcee's
  convention); the sum is cut by Sokal's automatic window, the smallest ``M``
  with ``M >= c tau_int(M)``, ``c = 5``.
* Burn-in: **MSER-5** (White 1997). Average the series in batches of 5, and
  choose the truncation ``d`` that minimises ``var(x[d:]) / (n - d)``, the
  squared standard error of what remains, over ``d <= n/2``. A minimiser at
  the edge of that range means the transient did not end inside the run.
* Stationarity: a drift test in log time. The transient of this dynamics
  (and the creep of refresh ``path``, which the paper describes as a slow,
  continuing rise of the mean strength) is spread over decades of band
  number, so the retained series ``x(t)``, ``t`` from ``max(d, n/10)`` to
  ``n``, is regressed on ``ln t``; the slope's standard error uses the
  residuals' ``tau_int``. ``|z| > z_max`` (default 4; ``upward_only`` for a
  one-sided test) flags drift. Measured here (R_s = 30, H = 20,
  alpha = 0.5, 3000 and 6000 bands, 4 seeds each): refresh ``nn`` gave
  z in [-0.4, 3.6], refresh ``path`` z in [5.6, 9.6] on the mean of xi.
  A retained series shorter than 10 ``tau_int`` is reported as not
  (yet) stationary: under refresh ``path`` ``tau_int`` of the mean of xi grew
  to 4919 bands in a run of 40000 (R_s = 30), while under ``nn`` it stays
  at 100-500.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["integrated_time", "mser_burn_in", "stationarity", "log_drift_z", "Stationarity",
           "block_jackknife", "replica_estimate", "ErrorBlocks", "error_blocks", "group_blocks",
           "SLOW_SERIES", "BLOCK_TAUS", "MIN_BLOCKS"]


def _autocorr(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    x = x - x.mean()
    f = np.fft.rfft(x, n=2 * 1 << int(np.ceil(np.log2(max(n, 1)))))
    acf = np.fft.irfft(f * np.conj(f))[:n]
    if acf[0] <= 0:
        return np.zeros(n)
    return acf / acf[0]


def integrated_time(x, c: float = 5.0) -> float:
    """Integrated autocorrelation time of a 1-d series (1 for an uncorrelated one).

    Returns ``nan`` for a series shorter than 4 or with zero variance (a
    constant series carries no information about correlations).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> round(integrated_time(rng.normal(size=20000)), 1)
    1.0
    """
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 4 or np.var(x) == 0:
        return float("nan")
    rho = _autocorr(x)
    taus = 2.0 * np.cumsum(rho) - 1.0
    m = np.arange(len(taus))
    ok = m >= c * taus
    window = int(np.argmax(ok)) if ok.any() else len(taus) - 1
    return float(max(taus[window], 1.0))


def mser_burn_in(x, batch: int = 5) -> tuple[int, bool]:
    """MSER-``batch`` truncation point of a series.

    Returns
    -------
    d : int
        Number of leading points to discard.
    converged : bool
        False if the optimum sits at the end of the admissible range (the
        transient may not have ended within the series).
    """
    x = np.asarray(x, dtype=np.float64)
    nb = len(x) // batch
    if nb < 4:
        return 0, False
    y = x[: nb * batch].reshape(nb, batch).mean(axis=1)
    # suffix sums give var(y[d:]) for every d in one pass
    s1 = np.cumsum(y[::-1])[::-1]
    s2 = np.cumsum((y * y)[::-1])[::-1]
    k = np.arange(nb, 0, -1, dtype=np.float64)
    var = np.maximum(s2 / k - (s1 / k) ** 2, 0.0)
    mser = var / k
    dmax = nb // 2
    d = int(np.argmin(mser[: dmax + 1]))
    converged = d < dmax
    return d * batch, converged


@dataclass(frozen=True)
class Stationarity:
    """Verdict on one series: burn-in found, whether it is stationary after it, and why."""

    burn_in: int
    stationary: bool
    z: float
    tau_int: float
    reason: str


def log_drift_z(x, start: int) -> tuple[float, float]:
    """z-score of the slope of ``x[start:]`` against ``ln t`` (``t`` from 1), and residual tau."""
    x = np.asarray(x, dtype=np.float64)
    t = np.arange(start + 1, len(x) + 1, dtype=np.float64)
    y = x[start:]
    A = np.column_stack([np.ones_like(t), np.log(t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    if np.var(res) == 0:
        return (0.0 if coef[1] == 0 else float("inf") * np.sign(coef[1])), 1.0
    tau = integrated_time(res)
    tau = tau if np.isfinite(tau) else 1.0
    cov = np.linalg.inv(A.T @ A) * res.var() * tau
    return float(coef[1] / np.sqrt(cov[1, 1])), tau


def stationarity(x, z_max: float = 4.0, upward_only: bool = False) -> Stationarity:
    """Burn-in (MSER-5) and a log-time drift test on the rest of the series."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    d, converged = mser_burn_in(x)
    start = max(d, n // 10)
    if n - start < 30:
        return Stationarity(d, False, float("nan"), float("nan"),
                            f"too short to judge ({n - start} points after burn-in)")
    if np.var(x[start:]) == 0:
        return Stationarity(d, True, 0.0, 1.0, "constant")
    tau = integrated_time(x[d:])
    z, _ = log_drift_z(x, start)
    drift = z > z_max if upward_only else abs(z) > z_max
    if drift:
        return Stationarity(d, False, z, tau,
                            f"drifts in log time: slope {z:+.1f} standard errors (limit {z_max})")
    if not converged:
        return Stationarity(d, False, z, tau, "MSER found no end of the transient in the first half")
    if n - d < 10 * tau:
        # A series spanning few correlation times cannot show a steady state; a
        # creeping one (refresh "path") has a tau that keeps growing with the run.
        return Stationarity(d, False, z, tau, f"steady state not established: only "
                            f"{(n - d) / tau:.1f} correlation times (tau_int={tau:.0f}) after "
                            "the burn-in (need 10); run more bands")
    return Stationarity(d, True, z, tau, "ok")


def block_jackknife(values_per_block, estimator, weights=None):
    """Jackknife estimate and standard error of ``estimator`` over blocks.

    The one jackknife of the package: the error bars of ``m`` and of the
    fitted zones all come from here.

    Parameters
    ----------
    values_per_block : sequence
        One item per block (blocks longer than the correlation time).
    estimator : callable
        ``estimator(blocks)`` (or ``estimator(blocks, weights)`` when
        ``weights`` are given) maps a subset of blocks to a float or an array
        of floats.
    weights : sequence of float, optional
        Bands per block, passed to the estimator beside the blocks it gets.

    Returns
    -------
    estimate : float or ndarray
        The estimator on all blocks.
    error : float or ndarray
        ``sqrt((n - 1)/n * sum_i (theta_i - mean theta)^2)`` over the ``n``
        leave-one-block-out estimates ``theta_i``; NaN where fewer than two
        blocks exist or where any leave-one-out estimate is NaN (an estimate
        that fails on part of the data has no error bar).

    Examples
    --------
    >>> est, err = block_jackknife([1.0, 2.0, 3.0, 4.0], np.mean)
    >>> float(est), round(float(err), 4)
    (2.5, 0.6455)
    """
    blocks = list(values_per_block)
    nb = len(blocks)
    w = None if weights is None else np.asarray(weights, dtype=np.float64)

    def est(idx):
        sub = [blocks[i] for i in idx]
        return estimator(sub) if w is None else estimator(sub, w[idx])

    full = np.asarray(est(list(range(nb))), dtype=np.float64)
    if nb < 2:
        return full, np.full_like(full, np.nan)
    loo = np.array([est([j for j in range(nb) if j != i]) for i in range(nb)], dtype=np.float64)
    if np.isnan(loo).any():
        return full, np.full_like(full, np.nan)
    err = np.sqrt((nb - 1) / nb * ((loo - loo.mean(axis=0)) ** 2).sum(axis=0))
    return full, err


def replica_estimate(values) -> tuple[float, float, int]:
    """Mean and standard error of a number over independent replicas.

    The error is the replicas' spread, ``std(ddof=1) / sqrt(n)``: independent runs
    share no correlation, however slow, so this error covers the scatter of repeated
    measurements (``validation/calibration.py`` measures it; docs/accuracy.md has the
    table). Non-finite values (a fit that did not apply) are left out; the count used
    is returned.

    Returns
    -------
    mean, error : float
        ``nan`` error for fewer than two finite values.
    n : int

    Examples
    --------
    >>> replica_estimate([1.0, 2.0, 3.0, float("nan")])
    (2.0, 0.5773502691896258, 3)
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    n = len(v)
    mean = float(v.mean()) if n else float("nan")
    err = float(v.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    return mean, err, n


#: The per-band series whose ``tau_int`` sets the error's block length: the band cost,
#: open/closed, where the band ends, and the mean strength (the slowest: 30-500 bands).
SLOW_SERIES = ("cost", "open", "end_r", "mean_xi")
#: An error block is at least this many ``tau_int`` of the slowest series long ...
BLOCK_TAUS = 4.0
#: ... and a run bounds its own error with at least this many such blocks.
MIN_BLOCKS = 8


@dataclass(frozen=True)
class ErrorBlocks:
    """How a run's blocks are grouped for its error bars, and whether that suffices.

    Attributes
    ----------
    group : int
        Consecutive accumulator blocks summed into one error block (a power of 2).
    block_len : int
        Bands per error block.
    blocks : int
        Error blocks (the last may be shorter).
    tau : float
        ``tau_int`` of the slowest of :data:`SLOW_SERIES` (NaN if none is known).
    series : str
        Its name.
    too_short : bool
        Fewer than :data:`MIN_BLOCKS` blocks of ``BLOCK_TAUS * tau`` bands fit into the
        run: the jackknife then cannot see the slowest correlations, and its error bars
        may be too small.
    bands_needed : int
        Bands (burn-in included) that would give :data:`MIN_BLOCKS` such blocks (their
        length is a power of 2: the first at least ``BLOCK_TAUS * tau``); 0 when the
        run is long enough.
    """

    group: int
    block_len: int
    blocks: int
    tau: float
    series: str
    too_short: bool
    bands_needed: int

    @property
    def note(self) -> str:
        """The sentence a result carries when its run is too short ('' otherwise)."""
        if not self.too_short:
            return ""
        return (f"error_too_short: {self.blocks} blocks of {self.block_len} bands, but the "
                f"error needs {MIN_BLOCKS} blocks of at least {BLOCK_TAUS:g} tau_int = "
                f"{BLOCK_TAUS * self.tau:.0f} bands (tau_int of {self.series} = "
                f"{self.tau:.0f}); error bars may be too small: run about "
                f"{self.bands_needed} bands, or independent replicas")


def error_blocks(lengths, tau: dict, burn_in: int = 0, deterministic: bool = False,
                 series=SLOW_SERIES) -> ErrorBlocks:
    """Choose the error's block length from the slow relaxation of a run.

    Blocks (``lengths``, consecutive, after the burn-in) are merged in groups of
    2, 4, 8 ... until a block spans :data:`BLOCK_TAUS` ``tau_int`` of the slowest
    of ``series``, as long as at least :data:`MIN_BLOCKS` blocks remain. If the
    run cannot hold that many such blocks, it is flagged ``too_short``.

    Parameters
    ----------
    lengths : sequence of int
        Bands per accumulator block after the burn-in (the last may be shorter).
    tau : dict
        ``tau_int`` per series (``SimulationResult.tau_int``).
    burn_in : int
        Bands discarded before the blocks (for ``bands_needed``).
    deterministic : bool
        A deterministic run (one band is the answer) is never too short.
    series : sequence of str
        The series that set the block length.

    Returns
    -------
    ErrorBlocks

    Examples
    --------
    >>> e = error_blocks([50] * 24, {"cost": 3.0, "mean_xi": 40.0})
    >>> e.group, e.block_len, e.blocks, e.too_short, e.bands_needed
    (2, 100, 12, True, 2048)
    >>> error_blocks([50] * 24, {"cost": 3.0, "mean_xi": 5.0}).too_short
    False
    """
    lens = [int(x) for x in lengths]
    base = lens[0] if lens else 0
    known = {k: float(tau[k]) for k in series if k in tau and np.isfinite(tau[k])}
    name = max(known, key=known.get) if known else ""
    t = known.get(name, float("nan"))
    if deterministic or not lens or not known:
        return ErrorBlocks(1, base, len(lens), t, name, False, 0)
    need = BLOCK_TAUS * t
    g = 1
    while base * g < need and -(-len(lens) // (2 * g)) >= MIN_BLOCKS:
        g *= 2
    short = base * g < need or -(-len(lens) // g) < MIN_BLOCKS
    # error blocks are powers of 2 long: MIN_BLOCKS of the first power of 2 >= need
    needed = int(burn_in + MIN_BLOCKS * 2 ** math.ceil(math.log2(max(need, base, 1)))) if short else 0
    return ErrorBlocks(g, base * g, -(-len(lens) // g), t, name, short, needed)


def group_blocks(blocks, lengths, group: int):
    """Sum consecutive blocks in groups of ``group`` (exact for integer blocks).

    Returns
    -------
    blocks : list of ndarray
    lengths : list of int

    Examples
    --------
    >>> b, n = group_blocks([np.array([1]), np.array([2]), np.array([3])], [4, 4, 2], 2)
    >>> [int(x[0]) for x in b], n
    ([3, 3], [8, 2])
    """
    if group <= 1:
        return list(blocks), list(lengths)
    out, lens = [], []
    for i in range(0, len(lengths), group):
        out.append(np.sum(np.stack(blocks[i:i + group]), axis=0))
        lens.append(int(sum(lengths[i:i + group])))
    return out, lens
