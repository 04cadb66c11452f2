"""Learning-curve summaries: the paper's mean-curve convergence time, spreads, final returns.

Data convention (shared with ``experiments/``): ``steps`` (G,) env steps of the fixed evaluation grid,
strictly increasing; ``returns`` (R, G) normalised noise-free evaluation return of each of R runs at
each grid point; ``strata`` (R,) integer task-instance id of each run (several seeds per instance).
"""
from typing import NamedTuple, Optional

import numpy as np

STD_DDOF = 1  # sample standard deviation (unbiased variance), the usual choice for run-to-run spread
Q_LOW, Q_HIGH = 25.0, 75.0  # interquartile band of the learning-curve plots (robust to outlier runs)


# ----------------------------------------------------------------------------- input checks
def check_finite(name: str, x, ndim: Optional[int] = None) -> np.ndarray:
    """``x`` as a float array; ValueError if it is not ``ndim``-D, is empty or holds NaN/inf."""
    a = np.asarray(x, dtype=float)
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape {a.shape})")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} holds a non-finite value {a[tuple(bad)]} at index {tuple(bad.tolist())}")
    return a


def check_curves(steps, returns):
    """Validated ``(steps (G,), returns (R, G))`` float arrays; steps strictly increasing."""
    s = check_finite("steps", steps, ndim=1)
    r = check_finite("returns", returns, ndim=2)
    if r.shape[1] != s.shape[0]:
        raise ValueError(f"returns has {r.shape[1]} grid points (shape {r.shape}) but steps has {s.shape[0]}")
    if s.size > 1 and not np.all(np.diff(s) > 0):
        i = int(np.argmin(np.diff(s) > 0))
        raise ValueError(f"steps must be strictly increasing: steps[{i}]={s[i]} >= steps[{i + 1}]={s[i + 1]}")
    return s, r


def check_threshold(thr) -> float:
    t = float(thr)
    if not np.isfinite(t):
        raise ValueError(f"thr must be finite, got {thr}")
    return t


def check_count(name: str, k, low: int = 1) -> int:
    if int(k) != k or k < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {k}")
    return int(k)


def check_strata(strata, n: int, name: str = "strata") -> np.ndarray:
    """Integer stratum ids of shape (n,)."""
    s = np.asarray(strata)
    if s.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one id per run), got {s.shape}")
    if not np.issubdtype(s.dtype, np.integer):
        if s.dtype.kind == "f" and np.all(np.isfinite(s)) and np.all(s == np.round(s)):
            s = s.astype(np.int64)
        else:
            raise ValueError(f"{name} must hold integer instance ids, got dtype {s.dtype}")
    return s


def first_run_of_true(mask: np.ndarray, k: int) -> np.ndarray:
    """Index of the first window of ``k`` consecutive True along the last axis, -1 if none.

    ``mask`` (..., G) bool -> (...,) int. A window must fit inside the grid (ends at index <= G-1).
    """
    g = mask.shape[-1]
    if g < k:
        return np.full(mask.shape[:-1], -1, dtype=np.int64)
    c = np.concatenate([np.zeros(mask.shape[:-1] + (1,), dtype=np.int64), np.cumsum(mask, axis=-1)], axis=-1)
    full = (c[..., k:] - c[..., :-k]) == k  # (..., G-k+1): window starting at i is all True
    return np.where(full.any(axis=-1), np.argmax(full, axis=-1), -1)


# ----------------------------------------------------------------------------- statistics
def _std(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Sample std along ``axis``; NaN (no warning) where fewer than STD_DDOF+1 values."""
    if x.shape[axis] <= STD_DDOF:
        return np.full(tuple(np.delete(np.array(x.shape), axis)), np.nan)
    return np.std(x, axis=axis, ddof=STD_DDOF)


def mean_curve_crossing(steps, returns, thr, stay: int = 1) -> float:
    """The paper's convergence time (dashed lines of Figs 3-6): first grid step where the mean curve
    over runs is >= ``thr``; with ``stay=k`` it must be >= thr for k consecutive evaluations (the window
    must fit in the grid). steps (G,), returns (R, G) -> env steps (float), ``np.inf`` if never."""
    s, r = check_curves(steps, returns)
    i = int(first_run_of_true(r.mean(axis=0) >= check_threshold(thr), check_count("stay", stay)))
    return float(s[i]) if i >= 0 else float(np.inf)


class Spread(NamedTuple):
    """Across-run summaries, each of shape ``returns.shape[1:]`` (e.g. (G,)).

    ``instance_std``: std of the per-instance means (task-instance spread); ``seed_std``: mean over
    instances with >= 2 seeds of the within-instance std (seed spread). Both None without strata.
    All stds are sample stds (ddof=STD_DDOF); NaN where too few values.
    """
    mean: np.ndarray
    std: np.ndarray
    q25: np.ndarray
    q75: np.ndarray
    instance_std: Optional[np.ndarray] = None
    seed_std: Optional[np.ndarray] = None


def mean_and_spread(returns, strata=None) -> Spread:
    """Mean, std, 25/75 percentiles across runs (axis 0) and, with strata (R,), instance and seed spread.

    returns: (R,) or (R, G) (any trailing shape).
    """
    r = check_finite("returns", returns)
    if r.ndim < 1:
        raise ValueError(f"returns must have a run axis, got shape {r.shape}")
    mean, std = r.mean(axis=0), _std(r)
    q25, q75 = np.percentile(r, [Q_LOW, Q_HIGH], axis=0)
    if strata is None:
        return Spread(mean, std, q25, q75)
    s = check_strata(strata, r.shape[0])
    ids = np.unique(s)
    inst_means = np.stack([r[s == i].mean(axis=0) for i in ids])
    within = [_std(r[s == i]) for i in ids if np.sum(s == i) > STD_DDOF]
    seed_std = np.mean(within, axis=0) if within else np.full(mean.shape, np.nan)
    return Spread(mean, std, q25, q75, _std(inst_means), seed_std)


def final_returns(returns, last: int = 1) -> np.ndarray:
    """Per-run mean of the last ``last`` evaluations: returns (R, G) -> (R,)."""
    r = check_finite("returns", returns, ndim=2)
    k = check_count("last", last)
    if k > r.shape[1]:
        raise ValueError(f"last={k} exceeds the number of evaluations G={r.shape[1]}")
    return r[:, -k:].mean(axis=1)
