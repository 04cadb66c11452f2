"""Circular statistics of heading distributions (point-mass toy, paper Fig 1 / SPEC section 6). Radians.

Samples: ``angles`` (N,) with optional non-negative ``weights`` (N,) (e.g. each policy's likelihood of
the recent state history). Densities: values on a uniform periodic grid over one turn.
"""
import numpy as np

from lepjax.analysis.curves import check_count, check_finite

TWO_PI = 2.0 * np.pi
ENTROPY_BINS = 36  # 10-degree bins; plug-in bias ~(bins-1)/(2n) < 0.02 nats for n >= 1000 samples
GRID_RTOL = 1e-6  # tolerance on a density grid being uniform and spanning exactly 2 pi


def wrap_angle(a) -> np.ndarray:
    """Angles mapped to [-pi, pi)."""
    return np.mod(np.asarray(a, dtype=float) + np.pi, TWO_PI) - np.pi


def _samples(angles, weights):
    a = check_finite("angles", angles).ravel()
    if weights is None:
        return a, np.full(a.size, 1.0 / a.size)
    w = check_finite("weights", weights).ravel()
    if w.shape != a.shape:
        raise ValueError(f"weights must match angles: {np.shape(weights)} vs {np.shape(angles)}")
    if np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"weights must be >= 0 with a positive sum, got min {w.min()}, sum {w.sum()}")
    return a, w / w.sum()


def circular_variance(angles, weights=None) -> float:
    """1 - |sum_i w_i exp(i theta_i)| / sum_i w_i, in [0, 1] (0: all equal, ~1: uniform).

    Unweighted it equals ``scipy.stats.circvar`` (scipy >= 1.8)."""
    a, w = _samples(angles, weights)
    return float(1.0 - np.abs(np.sum(w * np.exp(1j * a))))


def circular_entropy(angles, weights=None, bins: int = ENTROPY_BINS) -> float:
    """Histogram (plug-in) estimate of the differential entropy on [-pi, pi), nats.

    H = -sum_k p_k log(p_k / width), width = 2 pi / bins; uniform -> log(2 pi) ~ 1.838, a point mass ->
    log(width). Biased low for few samples (about (bins-1)/(2n) nats) and for peaks narrower than a bin.
    """
    a, w = _samples(angles, weights)
    b = check_count("bins", bins)
    p = np.bincount(np.minimum((wrap_angle(a) + np.pi) / TWO_PI * b, b - 1).astype(np.int64),
                    weights=w, minlength=b)
    p = p[p > 0]
    return float(-np.sum(p * np.log(p)) + np.log(TWO_PI / b))


def _density(density, grid):
    g = check_finite("grid", grid, ndim=1)
    d = check_finite("density", density)
    if g.size < 2 or d.shape[-1] != g.size:
        raise ValueError(f"density's last axis ({d.shape}) must match grid ({g.size} points, >= 2)")
    step = TWO_PI / g.size
    if not np.allclose(np.diff(g), step, rtol=GRID_RTOL, atol=0):
        raise ValueError(f"grid must be uniform with spacing 2 pi / {g.size} (one turn, endpoint excluded)")
    if np.any(d < 0):
        raise ValueError(f"density must be >= 0, got min {d.min()}")
    mass = d.sum(axis=-1, keepdims=True) * step
    if np.any(mass <= 0):
        raise ValueError("density integrates to 0")
    return g, d / mass, step


def entropy_from_density(density, grid) -> np.ndarray:
    """Differential entropy -int p log p (nats) of a density on a uniform periodic grid.

    density (..., N) >= 0 (normalised here, so unnormalised mixtures are fine), grid (N,) with spacing
    2 pi / N, e.g. ``np.linspace(-np.pi, np.pi, N, endpoint=False)``. Returns shape (...)."""
    _, p, step = _density(density, grid)
    plogp = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    return -plogp.sum(axis=-1) * step


def circular_variance_from_density(density, grid) -> np.ndarray:
    """1 - |int p(theta) exp(i theta) dtheta| for a density on a uniform periodic grid; shape (...)."""
    g, p, step = _density(density, grid)
    return 1.0 - np.abs((p * np.exp(1j * g)).sum(axis=-1) * step)
