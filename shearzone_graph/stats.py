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

from dataclasses import dataclass

import numpy as np

__all__ = ["integrated_time", "mser_burn_in", "stationarity", "log_drift_z", "Stationarity",
           "block_jackknife", "replica_estimate"]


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
