"""Per-run time-to-threshold as right-censored survival data (SPEC section 7, beyond the paper).

A run's "event" is reaching the success threshold; runs that never do are right-censored at the last
grid step. Times are env steps (>= 0). Kaplan-Meier (product-limit) estimator, its median, the
restricted mean time-to-threshold (RMST) and speed-ups (baseline / new) with stratified bootstrap CIs.
"""
from typing import NamedTuple

import numpy as np

from lepjax.analysis.aggregates import ALPHA, N_BOOTSTRAP, BootstrapCI, stratified_bootstrap_ci
from lepjax.analysis.curves import check_count, check_curves, check_finite, check_threshold, first_run_of_true

CONSECUTIVE_EVALS = 3  # SPEC section 7: a run must stay above the threshold for 3 evaluations
KM_MEDIAN_LEVEL = 0.5  # median survival time: smallest t with S(t) <= 0.5 (lifelines' convention)


def time_to_threshold(steps, returns, thr, consecutive: int = CONSECUTIVE_EVALS):
    """First grid step at which each run is >= ``thr`` and stays >= thr for ``consecutive`` evaluations
    (the crossing evaluation is the first of them; the time reported is its step).

    steps (G,), returns (R, G) -> ``(times (R,) float env steps, observed (R,) bool)``. Runs without
    such a window are censored at ``steps[-1]`` (observed False); that includes a run that first crosses
    in the last ``consecutive - 1`` evaluations (the window does not fit in the grid) and a run that
    dips below thr before completing a window (a later complete window still counts).
    """
    s, r = check_curves(steps, returns)
    k = check_count("consecutive", consecutive)
    i = first_run_of_true(r >= check_threshold(thr), k)
    observed = i >= 0
    return np.where(observed, s[np.maximum(i, 0)], s[-1]), observed


def check_observed(observed, n: int, name: str = "observed") -> np.ndarray:
    o = np.asarray(observed)
    if o.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {o.shape}")
    if o.dtype != bool:
        if not np.all((o == 0) | (o == 1)):
            raise ValueError(f"{name} must be boolean (or 0/1), got values {np.unique(o)[:5].tolist()}")
        o = o.astype(bool)
    return o


def _check_times(times, observed):
    t = check_finite("times", times, ndim=1)
    if np.any(t < 0):
        raise ValueError(f"times must be >= 0 (env steps), got min {t.min()}")
    return t, check_observed(observed, t.size)


def fraction_solved(observed) -> float:
    """Fraction of runs that reached the threshold: observed (R,) bool -> float in [0, 1]."""
    o = np.asarray(observed)
    if o.ndim != 1 or o.size == 0:
        raise ValueError(f"observed must be a non-empty 1-D array, got shape {o.shape}")
    return float(np.mean(check_observed(o, o.size)))


class KaplanMeier(NamedTuple):
    """Product-limit estimate at the sorted unique observation times (events and censorings), each (K,).

    ``survival[k]`` = S(t) for t in [times[k], times[k+1]) (right-continuous); S = 1 before times[0] and
    stays ``survival[-1]`` after times[-1]. ``at_risk[k]`` counts runs with time >= times[k]: at tied
    times events happen before censorings (the censored runs are still at risk), the usual convention.
    """
    times: np.ndarray
    survival: np.ndarray
    at_risk: np.ndarray
    events: np.ndarray
    censored: np.ndarray


def kaplan_meier(times, observed) -> KaplanMeier:
    """Kaplan-Meier S(t) = prod_{t_k <= t} (1 - d_k / n_k). times (R,) >= 0, observed (R,) bool."""
    t, o = _check_times(times, observed)
    ut, inv = np.unique(t, return_inverse=True)
    events = np.bincount(inv, weights=o, minlength=ut.size).astype(np.int64)
    total = np.bincount(inv, minlength=ut.size)
    at_risk = t.size - np.concatenate([[0], np.cumsum(total)[:-1]])
    return KaplanMeier(ut, np.cumprod(1.0 - events / at_risk), at_risk, events, total - events)


def survival_at(km: KaplanMeier, t) -> np.ndarray:
    """Evaluate the KM step function at times ``t`` (any shape)."""
    k = np.searchsorted(km.times, np.asarray(t, dtype=float), side="right") - 1
    return np.where(k < 0, 1.0, km.survival[np.maximum(k, 0)])


def km_median(times, observed) -> float:
    """Smallest t with S(t) <= 0.5 (an event time); ``np.inf`` if S never gets there (>= half the runs
    censored before reaching the threshold). Other conventions average across a flat S = 0.5 stretch."""
    km = kaplan_meier(times, observed)
    hit = np.flatnonzero(km.survival <= KM_MEDIAN_LEVEL)
    return float(km.times[hit[0]]) if hit.size else float(np.inf)


def restricted_mean(times, observed, tau) -> float:
    """Restricted mean time-to-threshold, integral_0^tau S(t) dt (env steps; = mean of min(T, tau)
    without censoring before tau). S is held flat after the last observation if tau exceeds it, as is
    usual; choose tau <= the common censoring time (the last grid step) to avoid extrapolating.
    times (R,), observed (R,): one row of ``restricted_mean_batched``."""
    t, o = _check_times(times, observed)
    return float(restricted_mean_batched(t[None], o[None], tau)[0])


def restricted_mean_batched(times, observed, tau) -> np.ndarray:
    """``restricted_mean`` of each row at once: times (B, R) >= 0, observed (B, R) bool -> (B,) env
    steps (a bootstrap's resamples, ``cluster_bootstrap_ci``'s ``batched`` form). Each row's runs are
    sorted by time, events before censorings at ties; the product-limit factor 1 - d / n of a tied
    group sits on its last run, so S is ``kaplan_meier``'s, factor for factor."""
    t, o = np.asarray(times, dtype=float), np.asarray(observed, dtype=bool)
    if t.ndim != 2 or o.shape != t.shape or t.size == 0:
        raise ValueError(f"times and observed must be the same non-empty (B, R), got {t.shape} and {o.shape}")
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError("times must be finite and >= 0 (env steps)")
    tau = float(tau)
    if not np.isfinite(tau) or tau <= 0:
        raise ValueError(f"tau must be finite and > 0, got {tau}")
    order = np.lexsort((~o, t), axis=-1)
    t, o = np.take_along_axis(t, order, -1), np.take_along_axis(o, order, -1)
    n_runs = t.shape[1]
    pos = np.broadcast_to(np.arange(n_runs), t.shape)
    new_time = np.concatenate([np.ones_like(t[:, :1], bool), t[:, 1:] != t[:, :-1]], axis=1)
    last_of_time = np.concatenate([t[:, 1:] != t[:, :-1], np.ones_like(t[:, :1], bool)], axis=1)
    first = np.maximum.accumulate(np.where(new_time, pos, 0), axis=1)  # first run of each run's time
    events_to = np.cumsum(o, axis=1)  # events up to and including each run in its row
    events = events_to - np.take_along_axis(events_to - o, first, 1)  # events of its time so far
    factor = np.where(last_of_time, 1.0 - events / (n_runs - first), 1.0)
    surv = np.cumprod(factor, axis=1)
    clipped = np.minimum(t, tau)
    widths = np.diff(np.concatenate([np.zeros_like(t[:, :1]), clipped, np.full_like(t[:, :1], tau)], axis=1))
    return np.sum(widths * np.concatenate([np.ones_like(t[:, :1]), surv], axis=1), axis=1)


STATS = ("rmst", "median")


def speedup(times_base, obs_base, strata_base, times_new, obs_new, strata_new, stat: str = "rmst",
            tau=None, n_boot: int = N_BOOTSTRAP, alpha: float = ALPHA, seed: int = 0) -> BootstrapCI:
    """Speed-up of the new method over the baseline: ``stat(baseline) / stat(new)`` (> 1: new is faster),
    with a stratified bootstrap percentile CI (runs resampled within strata, methods independently).

    stat: "rmst" (``restricted_mean`` up to ``tau``; default tau = the largest time of either method,
    i.e. the common censoring horizon; fixed across resamples) or "median" (``km_median``).
    Infinite medians: inf/finite = inf, finite/inf = 0, inf/inf = NaN (undefined). NaN replicates are
    left out of the CI and counted in ``n_undefined``; with inf replicates the CI bounds use order
    statistics (see ``aggregates.percentile_ci``). times/obs/strata: (R_base,) and (R_new,); strata may
    be None (one stratum).
    """
    tb, ob = _check_times(times_base, obs_base)
    tn, on = _check_times(times_new, obs_new)
    if stat not in STATS:
        raise ValueError(f"stat must be one of {STATS}, got {stat!r}")
    if stat == "rmst":
        tau = float(max(tb.max(), tn.max())) if tau is None else float(tau)
        if not np.isfinite(tau) or tau <= 0:
            raise ValueError(f"tau must be finite and > 0, got {tau}")
        f = lambda d: restricted_mean(d[:, 0], d[:, 1] > 0.5, tau)  # noqa: E731
    else:
        f = lambda d: km_median(d[:, 0], d[:, 1] > 0.5)  # noqa: E731

    def ratio(db, dn):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.float64(f(db)) / np.float64(f(dn))

    data = (np.column_stack([tb, ob]), np.column_stack([tn, on]))
    return stratified_bootstrap_ci(data, (strata_base, strata_new), ratio, n_boot, alpha, seed)
