"""rliable-style aggregates (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

IQM, stratified bootstrap percentile CIs, probability of improvement, performance profiles. Scores are
per-run scalars (e.g. final normalised returns), shape (R,); strata (R,) integer task-instance ids.
The stratified bootstrap resamples runs with replacement *within* each stratum (rliable resamples
runs within each task), so every resample keeps the per-stratum run counts and the run-slot layout:
resampled run j always comes from the stratum of original run j.
"""
from typing import Callable, NamedTuple, Optional

import numpy as np

from lepjax.analysis.curves import check_count, check_finite, check_strata

N_BOOTSTRAP = 2000  # rliable's create_performance_profile default; MC error of a 2.5 % percentile ~6 % of the bootstrap SE
ALPHA = 0.05  # 95 % confidence intervals (SPEC section 7)
IQM_CUT = 0.25  # interquartile mean = 25 % trimmed mean (Agarwal et al. 2021; rliable.metrics.aggregate_iqm)


def iqm(x, axis: Optional[int] = None) -> np.ndarray:
    """Interquartile mean: drop ``floor(0.25 n)`` lowest and highest values, average the rest.

    Identical to ``scipy.stats.trim_mean(x, 0.25, axis)`` for every n (rliable's definition), so for n
    not divisible by 4 it trims slightly less than a quarter (n < 4: plain mean). ``axis=None``
    flattens (rliable's aggregate over all runs and tasks).
    """
    a = check_finite("x", x)
    if axis is None:
        a, axis = a.ravel(), 0
    n = a.shape[axis]
    cut = int(IQM_CUT * n)
    a = np.sort(a, axis=axis)
    return np.take(a, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


# ----------------------------------------------------------------------------- bootstrap
def stratified_resample_indices(strata, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, R) int indices; row b holds, at each position of stratum s, a run of s drawn uniformly
    with replacement. strata (R,) int."""
    s = np.asarray(strata)
    idx = np.empty((n_boot, s.shape[0]), dtype=np.int64)
    for sid in np.unique(s):
        pos = np.flatnonzero(s == sid)
        idx[:, pos] = pos[rng.integers(0, pos.size, size=(n_boot, pos.size))]
    return idx


def _percentile(v: np.ndarray, q: float, side: str) -> float:
    """Percentile of the defined (non-NaN) samples; linear interpolation (numpy/scipy/rliable default)
    when all are finite, else the conservative order statistic (lower for lo, higher for hi) so that
    infinite samples do not produce inf-inf NaNs."""
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan")
    if np.all(np.isfinite(v)):
        return float(np.percentile(v, q))
    return float(np.percentile(v, q, method="lower" if side == "lo" else "higher"))


class BootstrapCI(NamedTuple):
    """Point estimate and percentile CI (each of the statistic's shape). ``n_undefined``: bootstrap
    replicates where the statistic was NaN (left out of the percentiles); ``samples`` (n_boot, ...)."""
    estimate: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n_undefined: np.ndarray
    samples: np.ndarray


def percentile_ci(estimate, samples, alpha: float = ALPHA) -> BootstrapCI:
    """Percentile CI ``[alpha/2, 1-alpha/2]`` from bootstrap samples (n_boot, ...)."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    smp = np.asarray(samples, dtype=float)
    flat = smp.reshape(smp.shape[0], -1)
    lo = [_percentile(flat[:, j], 100 * alpha / 2, "lo") for j in range(flat.shape[1])]
    hi = [_percentile(flat[:, j], 100 * (1 - alpha / 2), "hi") for j in range(flat.shape[1])]
    shape = smp.shape[1:]
    return BootstrapCI(np.asarray(estimate, dtype=float), np.reshape(lo, shape), np.reshape(hi, shape),
                       np.isnan(smp).sum(axis=0), smp)


def stratified_bootstrap_ci(x, strata=None, statistic: Callable = np.mean, n_boot: int = N_BOOTSTRAP,
                            alpha: float = ALPHA, seed: int = 0) -> BootstrapCI:
    """Stratified bootstrap percentile CI of ``statistic``.

    x: array (R, ...) (runs on axis 0), or a tuple of such arrays resampled independently (e.g. two
    methods), in which case ``statistic(*xs)`` and ``strata`` is a tuple of the same length (or None).
    strata: (R,) int ids per array, or None (one stratum). Deterministic given ``seed``.
    """
    xs, ss = (tuple(x), strata) if isinstance(x, tuple) else ((x,), (strata,))
    ss = (None,) * len(xs) if ss is None else ss
    if not isinstance(ss, tuple) or len(ss) != len(xs):
        raise ValueError(f"with {len(xs)} arrays, strata must be a tuple of {len(xs)} (entries may be None)")
    xs = tuple(check_finite(f"x[{i}]", a) for i, a in enumerate(xs))
    if any(a.ndim < 1 for a in xs):
        raise ValueError("every x must have a run axis (axis 0)")
    ss = tuple(np.zeros(a.shape[0], dtype=np.int64) if s is None else check_strata(s, a.shape[0])
               for a, s in zip(xs, ss))
    n_boot = check_count("n_boot", n_boot)
    rng = np.random.default_rng(seed)
    idx = [stratified_resample_indices(s, n_boot, rng) for s in ss]
    with np.errstate(divide="ignore", invalid="ignore"):
        est = statistic(*xs)
        samples = np.stack([np.asarray(statistic(*(a[i[b]] for a, i in zip(xs, idx))), dtype=float)
                            for b in range(n_boot)])
    return percentile_ci(est, samples, alpha)


def cluster_bootstrap_ci(xs, clusters, statistic: Callable, n_boot: int = N_BOOTSTRAP, alpha: float = ALPHA,
                         seed: int = 0, batched: Optional[Callable] = None) -> BootstrapCI:
    """Cluster bootstrap percentile CI: the clusters (task instances) are resampled with replacement,
    each draw taking all runs of the chosen clusters, the same draws for every array (paired methods
    run on the same instances). This treats the instances as a sample from the task's distribution,
    which is what a claim about the task needs, and works with one run per instance (where the
    within-stratum bootstrap cannot vary).

    xs: tuple of arrays (R_i, ...) (runs on axis 0); clusters: tuple of (R_i,) int ids, the same id set
    in each. ``statistic(*xs_b, *clusters_b)`` gets the resampled arrays and their cluster ids, the
    k-th drawn cluster relabelled k (a cluster drawn twice counts as two).
    batched: the same statistic for all resamples at once, ``batched(*xs_B) -> (n_boot, ...)`` with
    ``xs_B[i]`` of shape (n_boot, K, r_i, ...) (resample, k-th drawn cluster of the K, its r_i runs in
    the order ``statistic`` sees them); used for the resamples when every cluster of array i holds
    r_i runs (else ``statistic`` is called per resample). The point estimate is always ``statistic``'s.
    """
    xs = tuple(check_finite(f"x[{i}]", a) for i, a in enumerate(xs))
    cs = tuple(check_strata(c, a.shape[0], f"clusters[{i}]") for i, (a, c) in enumerate(zip(xs, clusters)))
    ids = np.unique(cs[0])
    if any(not np.array_equal(np.unique(c), ids) for c in cs[1:]):
        raise ValueError("cluster_bootstrap_ci: every array needs the same set of cluster ids")
    n_boot = check_count("n_boot", n_boot)
    picks = np.random.default_rng(seed).integers(0, ids.size, (n_boot, ids.size))  # (n_boot, K) positions
    members = [[np.flatnonzero(c == k) for k in ids] for c in cs]

    def draw(pick):
        out_x, out_c = [], []
        for a, m in zip(xs, members):
            rows = [m[k] for k in pick]
            out_x.append(a[np.concatenate(rows)])
            out_c.append(np.concatenate([np.full(len(r), j) for j, r in enumerate(rows)]))
        return out_x + out_c

    layouts = [np.stack(m) if len({r.size for r in m}) == 1 else None for m in members]  # (K, r) where even
    with np.errstate(divide="ignore", invalid="ignore"):
        est = statistic(*draw(np.arange(ids.size)))
        if batched is not None and all(r is not None for r in layouts):
            samples = np.asarray(batched(*(a[r[picks]] for a, r in zip(xs, layouts))), dtype=float)
        else:
            samples = np.stack([np.asarray(statistic(*draw(p)), dtype=float) for p in picks])
    return percentile_ci(est, samples, alpha)


# ----------------------------------------------------------------------------- comparisons
def _poi_pooled(x: np.ndarray, y: np.ndarray) -> float:
    ys = np.sort(y)
    less = np.searchsorted(ys, x, side="left")
    leq = np.searchsorted(ys, x, side="right")
    return float(np.sum(less + 0.5 * (leq - less)) / (x.size * y.size))


def probability_of_improvement(x, y, strata_x=None, strata_y=None) -> float:
    """P(X > Y) + 0.5 P(X = Y) over all pairs of runs (= Mann-Whitney U_x / (n m)). x (n,), y (m,).

    With strata (both given, same set of ids) it is the mean over strata of the per-stratum value,
    each stratum weighted equally (rliable's average over tasks).
    """
    a, b = check_finite("x", x, ndim=1), check_finite("y", y, ndim=1)
    if (strata_x is None) != (strata_y is None):
        raise ValueError("give both strata_x and strata_y, or neither")
    if strata_x is None:
        return _poi_pooled(a, b)
    sa, sb = check_strata(strata_x, a.size, "strata_x"), check_strata(strata_y, b.size, "strata_y")
    ids = np.unique(sa)
    if not np.array_equal(ids, np.unique(sb)):
        raise ValueError(f"strata_x ids {ids.tolist()} differ from strata_y ids {np.unique(sb).tolist()}")
    return float(np.mean([_poi_pooled(a[sa == i], b[sb == i]) for i in ids]))


def probability_of_improvement_clusters(x, y) -> np.ndarray:
    """``probability_of_improvement`` with the clusters as strata, for many resamples at once:
    x (B, K, n), y (B, K, m) (resample, cluster, its runs) -> (B,), the mean over the K clusters of
    P(X > Y) + 0.5 P(X = Y) within each (``cluster_bootstrap_ci``'s ``batched`` form)."""
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.ndim != 3 or b.ndim != 3 or a.shape[:2] != b.shape[:2]:
        raise ValueError(f"x and y must be (B, K, runs) with the same B and K, got {a.shape} and {b.shape}")
    xa, yb = a[..., :, None], b[..., None, :]
    wins = (xa > yb).sum(axis=(-2, -1)) + 0.5 * (xa == yb).sum(axis=(-2, -1))
    return (wins / (a.shape[-1] * b.shape[-1])).mean(axis=-1)


def probability_of_improvement_ci(x, y, strata_x=None, strata_y=None, n_boot: int = N_BOOTSTRAP,
                                  alpha: float = ALPHA, seed: int = 0) -> BootstrapCI:
    """``probability_of_improvement`` with a CI; x and y resampled independently within strata."""
    stat = lambda xb, yb: probability_of_improvement(xb, yb, strata_x, strata_y)  # noqa: E731
    return stratified_bootstrap_ci((np.asarray(x), np.asarray(y)), (strata_x, strata_y), stat,
                                   n_boot, alpha, seed)


def performance_profile(x, taus) -> np.ndarray:
    """Fraction of runs with score strictly > tau (rliable's run-score distribution). x (R,) or any
    shape (flattened), taus (T,) -> (T,)."""
    a = check_finite("x", x).ravel()
    t = check_finite("taus", taus, ndim=1)
    return np.mean(a[None, :] > t[:, None], axis=1)


def performance_profile_ci(x, taus, strata=None, n_boot: int = N_BOOTSTRAP, alpha: float = ALPHA,
                           seed: int = 0) -> BootstrapCI:
    """``performance_profile`` with pointwise stratified bootstrap CIs, each of shape (T,)."""
    t = check_finite("taus", taus, ndim=1)
    return stratified_bootstrap_ci(np.asarray(x), strata, lambda xb: performance_profile(xb, t),
                                   n_boot, alpha, seed)
