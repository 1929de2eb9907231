"""Step-response and synchronisation metrics, exactly as docs/theory.md §11 defines them.

The metrics are computed on the times given, which in a run are the integrator's own steps
(:attr:`~afsmc_blocks.engines.result.SimulationResult.every_step`), not the output samples. With the
derivative of the response (``x2`` for ``x1``, docs/theory.md §2), every quantity between two steps
comes from the cubic Hermite interpolant through both ends: level crossings (``t10``, ``t90``,
settling) are its roots, the peak its extremum, IAE and the sync ISE its exact integrals, all of
order ``h^4`` like RK4. Without it the interpolant is linear (order ``h^2``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["StepMetrics", "SyncMetrics", "step_metrics", "sync_metrics", "crossing_time",
           "reduced_percentage"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one channel's response (docs/theory.md §11); ``None`` where a level is never reached.

    Attributes
    ----------
    rise_time : float or None
        ``t90 - t10`` (MATLAB ``stepinfo`` convention).
    t10, t90 : float or None
        First times the normalised response reaches 10 % and 90 %.
    overshoot_pct, undershoot_pct : float
        ``100 max(0, max y~ - 1)`` and ``100 max(0, -min y~)``.
    peak : float
        ``y`` at the maximum of the normalised response (of the interpolant between the samples).
    settling_time : float or None
        Smallest ``t_s`` after which ``|y~ - 1| <= band`` up to the horizon (the last entry into the band,
        located on the interpolant).
    iae : float
        ``integral |y - y_ref| dt`` (of the interpolant: exact for the Hermite cubic, else trapezoidal).
    """

    rise_time: float | None
    t10: float | None
    t90: float | None
    overshoot_pct: float
    undershoot_pct: float
    peak: float
    settling_time: float | None
    iae: float

    def as_dict(self) -> dict:
        """Plain dict (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class SyncMetrics:
    """Synchronisation against agent 1 (docs/theory.md §11).

    Attributes
    ----------
    error : ndarray
        ``E(t) = (sum_{i != 1} ||x_i^1(t) - x_1^1(t)||^2)^(1/2)``.
    ise : float
        ``integral E^2 dt`` (of the Hermite cubic of ``E^2`` with ``x2``, else trapezoidal).
    final_error : float
        ``E(t_f)``.
    final_tracking : float
        ``max_i ||x_i^1(t_f) - x_d||_inf``.
    holds : bool
        Not diverged, ``E(t_f) < tol`` and ``final_tracking < tol``.
    """

    error: np.ndarray
    ise: float
    final_error: float
    final_tracking: float
    holds: bool


def _check_series(t, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or len(t) < 2 or y.shape[0] != len(t):
        raise ValueError(f"need a time vector of length >= 2 and a matching series, got {t.shape}, {y.shape}")
    if not np.all(np.diff(t) > 0):
        raise ValueError("time vector must be strictly increasing")
    if not np.all(np.isfinite(y)):
        raise ValueError("the response contains non-finite values (the simulation diverged)")
    return t, y


def _cubic(ya, fa, yb, fb, h):
    """The coefficients ``(c0, c1, c2, c3)`` in ``theta`` of the Hermite cubic of a step of length ``h``."""
    return ya, h * fa, 3 * (yb - ya) - h * (2 * fa + fb), 2 * (ya - yb) + h * (fa + fb)


def _at(c, theta):
    return c[0] + theta * (c[1] + theta * (c[2] + theta * c[3]))


def _root(g, lo: float, hi: float) -> float:
    """The point of ``[lo, hi]`` where ``g`` turns from negative to non-negative (bisection to rounding)."""
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if g(mid) >= 0:
            hi = mid
        else:
            lo = mid
    return hi


def _piece(t, y, dy, k):
    """The interpolant of ``y`` over ``[t_k, t_{k+1}]`` as a function of ``theta`` (Hermite, or linear)."""
    h = t[k + 1] - t[k]
    if dy is None:
        c = (y[k], y[k + 1] - y[k], 0.0, 0.0)
    else:
        c = _cubic(y[k], dy[k], y[k + 1], dy[k + 1], h)
    return c, h


def crossing_time(t, y_norm, level: float, dy_norm=None) -> float | None:
    """First time ``y_norm >= level``, interpolated between the samples; ``None`` if never.

    Parameters
    ----------
    t : array_like
        Strictly increasing times.
    y_norm : array_like
        The (normalised) response.
    level : float
        The level.
    dy_norm : array_like, optional
        The derivative of ``y_norm``: the crossing is the root of the cubic Hermite interpolant (else of the
        line) between the last sample below the level and the first at or above it.
    """
    y_norm = np.asarray(y_norm, dtype=float)
    above = np.flatnonzero(y_norm >= level)
    if above.size == 0:
        return None
    k = above[0]
    if k == 0:
        return float(t[0])
    c, h = _piece(t, y_norm, None if dy_norm is None else np.asarray(dy_norm, dtype=float), k - 1)
    theta = _root(lambda th: _at(c, th) - level, 0.0, 1.0)
    return float(t[k - 1] + theta * h)


def _extreme(t, y, dy, k: int, sign: float) -> float:
    """The largest ``sign * y`` of the interpolant on the steps next to sample ``k`` (the sample's own value
    without a derivative)."""
    best = sign * y[k]
    if dy is None:
        return sign * best
    for j in (k - 1, k):
        if 0 <= j < len(t) - 1:
            c, _ = _piece(t, y, dy, j)
            for theta in np.roots([3 * c[3], 2 * c[2], c[1]]) if (c[3] or c[2]) else []:
                if abs(theta.imag) < 1e-12 and 0.0 < theta.real < 1.0:
                    best = max(best, sign * _at(c, theta.real))
    return sign * best


def _integral(c, lo: float, hi: float) -> float:
    """The integral over ``theta`` in ``[lo, hi]`` of a cubic."""
    def F(x):
        return x * (c[0] + x * (c[1] / 2 + x * (c[2] / 3 + x * c[3] / 4)))
    return F(hi) - F(lo)


def _absolute_integral(t, e, de) -> float:
    """``integral |e| dt`` of the interpolant (Hermite with ``de``, else the trapezoidal rule)."""
    if de is None:
        a = np.abs(e)
        return float(np.sum((a[1:] + a[:-1]) * np.diff(t)) / 2)
    h = np.diff(t)
    c = _cubic(e[:-1], de[:-1], e[1:], de[1:], h)
    whole = h * (c[0] + c[1] / 2 + c[2] / 3 + c[3] / 4)
    total = np.abs(whole)
    for k in np.flatnonzero(np.sign(e[:-1]) * np.sign(e[1:]) < 0):  # a sign change inside: split at the root
        ck = tuple(float(v[k]) for v in c)
        sign = 1.0 if ck[0] < 0 else -1.0
        root = _root(lambda th, ck=ck, sign=sign: sign * _at(ck, th), 0.0, 1.0)
        total[k] = h[k] * (abs(_integral(ck, 0.0, root)) + abs(_integral(ck, root, 1.0)))
    return float(total.sum())


def step_metrics(t, y, y_ref: float, band: float = 0.02, dy=None) -> StepMetrics:
    """Rise time, t90, overshoot, undershoot, settling time and IAE of one response.

    Parameters
    ----------
    t : array_like
        Strictly increasing times.
    y : array_like
        The response (e.g. one channel of ``x^1``).
    y_ref : float
        Desired value; the response is normalised as ``(y - y(0)) / (y_ref - y(0))``.
    band : float, default 0.02
        Settling band on the normalised response.
    dy : array_like, optional
        The derivative of ``y`` at the same times (``x2`` for ``x1``): the metrics between the samples come
        from the cubic Hermite interpolant (else from the line through the samples).

    Returns
    -------
    StepMetrics

    Raises
    ------
    ValueError
        If ``y(0) == y_ref`` (nothing to rise to), or the inputs are malformed or non-finite.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 10, 10001)
    >>> m = step_metrics(t, 1 - np.exp(-t), 1.0)
    >>> round(m.rise_time, 3), round(m.t90, 3), m.overshoot_pct
    (2.197, 2.303, 0.0)
    """
    t, y = _check_series(t, y)
    dy = None if dy is None else _check_series(t, dy)[1]
    span = y_ref - y[0]
    if span == 0:
        raise ValueError("the response starts at its reference: rise and overshoot are undefined")
    yn = (y - y[0]) / span
    dyn = None if dy is None else dy / span
    t10, t90 = crossing_time(t, yn, 0.1, dyn), crossing_time(t, yn, 0.9, dyn)
    k_peak, k_low = int(np.argmax(yn)), int(np.argmin(yn))
    high, low = _extreme(t, yn, dyn, k_peak, 1.0), _extreme(t, yn, dyn, k_low, -1.0)
    outside = np.flatnonzero(np.abs(yn - 1) > band)
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] == len(t) - 1:
        settling = None
    else:  # the last entry into the band, between the last sample outside it and the next
        k = int(outside[-1])
        c, h = _piece(t, yn, dyn, k)
        theta = _root(lambda th: band - abs(_at(c, th) - 1), 0.0, 1.0)
        settling = float(t[k] + theta * h)
    return StepMetrics(
        rise_time=None if t10 is None or t90 is None else t90 - t10, t10=t10, t90=t90,
        overshoot_pct=float(100 * max(0.0, high - 1)), undershoot_pct=float(100 * max(0.0, -low)),
        peak=float(y[0] + high * span), settling_time=settling,
        iae=_absolute_integral(t, y - y_ref, dy))


def sync_metrics(t, x1, reference, tol: float = 1e-2, x2=None) -> SyncMetrics:
    """Synchronisation error of every agent against agent 1.

    Parameters
    ----------
    t : array_like, shape (K,)
    x1 : array_like, shape (N, K, n)
        ``x^1`` of every agent (agent 1 first).
    reference : array_like, shape (n,)
    tol : float, default 1e-2
        Threshold of "sync holds".
    x2 : array_like, shape (N, K, n), optional
        The derivative of ``x1``: the ISE is the integral of the cubic Hermite interpolant of ``E^2`` (else the
        trapezoidal rule).

    Returns
    -------
    SyncMetrics
    """
    x1 = np.asarray(x1, dtype=float)
    if x1.ndim != 3:
        raise ValueError(f"x1 must have shape (agents, samples, channels), got {x1.shape}")
    t, _ = _check_series(t, np.moveaxis(x1, 1, 0))
    diff = x1[1:] - x1[:1]
    error = np.sqrt((diff**2).sum(axis=(0, 2)))
    e2 = error**2
    ise = float(np.sum((e2[1:] + e2[:-1]) * np.diff(t)) / 2)
    if x2 is not None:
        x2 = np.asarray(x2, dtype=float)
        if x2.shape != x1.shape:
            raise ValueError(f"x2 must have the shape of x1 {x1.shape}, got {x2.shape}")
        de2 = 2 * (diff * (x2[1:] - x2[:1])).sum(axis=(0, 2))  # d(E^2)/dt
        h = np.diff(t)
        ise += float(np.sum(h * h * (de2[:-1] - de2[1:])) / 12)  # the Hermite cubic's integral
    tracking = float(np.abs(x1[:, -1, :] - np.asarray(reference, float)).max())
    return SyncMetrics(error=error, ise=ise,
                       final_error=float(error[-1]), final_tracking=tracking,
                       holds=bool(error[-1] < tol and tracking < tol))


def reduced_percentage(conventional: float, proposed: float) -> float:
    """The paper's "reduced percentage" ``100 (m_conv - m_prop) / m_conv``.

    Parameters
    ----------
    conventional : float
        The metric under the conventional controller.
    proposed : float
        The metric under the proposed controller.
    """
    if conventional == 0:
        raise ValueError("the conventional value is 0: the reduced percentage is undefined")
    return 100.0 * (conventional - proposed) / conventional
