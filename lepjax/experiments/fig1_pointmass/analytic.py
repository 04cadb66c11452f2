"""Fig. 1's closed forms: angles, heading densities of wrapped and projected normals, the analytic
mixtures over the finite policy set (paper eqs. 1-2, and "visiting"), and the LEP's floor (oracle).
Numpy in / numpy out unless marked; angles in rad on [-pi, pi).
"""
import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import ndtr

from lepjax.analysis.circular import circular_variance_from_density, entropy_from_density


def wrap(a):
    """Angles to [-pi, pi) (jax or numpy)."""
    return jnp.mod(a + jnp.pi, 2 * jnp.pi) - jnp.pi


def heading_grid(n: int) -> np.ndarray:
    """(n,) uniform periodic grid over [-pi, pi), endpoint excluded (the ``lepjax.analysis.circular`` form)."""
    return np.linspace(-np.pi, np.pi, n, endpoint=False)


def wrapped_normal_density(theta, mean, std, wraps: int = 1):
    """WN(theta; mean, std^2) = sum_{|n| <= wraps} N(wrap(theta - mean) + 2 pi n; 0, std^2), broadcasting.
    With the difference wrapped first, the first omitted term is <= exp(-((2 wraps + 1) pi)^2 / (2 std^2)):
    1e-19 for std <= 1 and wraps = 1; std >= 2 pi is uniform to 1e-8, so callers may cap std there and use
    wraps = ceil(3 std_max / pi)."""
    xp = jnp if isinstance(theta, jax.Array) or isinstance(mean, jax.Array) else np
    d = xp.mod(theta - mean + np.pi, 2 * np.pi) - np.pi
    n = xp.arange(-wraps, wraps + 1) * 2 * np.pi
    z = (d[..., None] + n) / xp.asarray(std)[..., None]
    return xp.sum(xp.exp(-0.5 * z * z), axis=-1) / (np.sqrt(2 * np.pi) * xp.asarray(std))


def projected_normal_density(theta, mean, std):
    """Density of atan2(x_2, x_1) for x ~ N(mean, diag(std^2)) in R^2 (the "projected normal"), exact:
    with u = (cos theta, sin theta), A = u'S^-1 u, B = u'S^-1 mean, C = mean'S^-1 mean, D = B / sqrt(A),

        p(theta) = [exp(-C/2) + sqrt(2 pi) D Phi(D) exp((D^2 - C)/2)] / (2 pi A |S|^{1/2})

    (integrate r N(r u; mean, S) over r > 0). theta (G,) or (..., G); mean, std (..., 2): returns (..., G)."""
    theta = np.asarray(theta, float)
    mean, std = np.asarray(mean, float), np.asarray(std, float)
    c, s = np.cos(theta), np.sin(theta)
    iv = 1.0 / std**2  # (..., 2)
    a = c**2 * iv[..., :1] + s**2 * iv[..., 1:]
    b = c * (mean[..., :1] * iv[..., :1]) + s * (mean[..., 1:] * iv[..., 1:])
    cc = np.sum(mean**2 * iv, axis=-1, keepdims=True)
    d = b / np.sqrt(a)
    det_sqrt = np.prod(std, axis=-1, keepdims=True)
    val = np.exp(-0.5 * cc) + np.sqrt(2 * np.pi) * d * ndtr(d) * np.exp(0.5 * np.minimum(d * d - cc, 0.0))
    return val / (2 * np.pi * a * det_sqrt)


def learned_heading_density(action_repr: str, mean, log_std, grid):
    """Heading density on ``grid`` (G,) of the LEP's diagonal Gaussian(s) mean/log_std (..., act): (..., G).
    "direction": projected normal of the 2-D direction; "heading": wrapped normal of theta = pi a."""
    mean, std = np.asarray(mean, float), np.exp(np.asarray(log_std, float))
    g = np.asarray(grid, float)
    if action_repr == "direction":
        return projected_normal_density(g, mean, std)
    if action_repr == "heading":
        s = np.minimum(np.pi * std[..., 0], 2 * np.pi)[..., None]  # >= 2 pi: uniform to 1e-8
        wraps = int(math.ceil(3 * float(np.max(s)) / np.pi))
        return wrapped_normal_density(g, np.pi * mean[..., 0][..., None], s, wraps=wraps)
    raise ValueError(f"unknown action_repr {action_repr!r}")


def actions_to_repr(action_repr: str, env_actions):
    """Env actions (..., 1) = heading / pi -> the LEP's action representation (module docstring)."""
    theta = np.pi * np.asarray(env_actions, np.float32)[..., 0]
    if action_repr == "direction":
        return np.stack([np.cos(theta), np.sin(theta)], axis=-1).astype(np.float32)
    return np.asarray(env_actions, np.float32)


def _seg_dist2(x, a, b):
    """Squared distance from points x (..., 2) to segments [a, b] (N, 2): (..., N)."""
    ab = b - a
    t = jnp.clip(jnp.sum((x[..., None, :] - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    p = a + t[..., None] * ab
    return jnp.sum(jnp.square(x[..., None, :] - p), -1)


def analytic_weights(starts, goals, hist, ks, sigma, visit_bw):
    """Exact mixture weights over the N policies for every query and history length.

    starts, goals (N, 2); hist (Q, K+1, 2); ks (nk,) ints <= K. Returns (w, w_visit, phi):
    w, w_visit (Q, nk, N) (paper eq. 2; and with the path kernel at s_{K-k}), phi (Q, N) the policies'
    headings at the query state s_K."""
    hist = jnp.asarray(hist)
    kmax = hist.shape[1] - 1
    phi_all = jnp.arctan2(goals[None, None, :, 1] - hist[..., 1:2], goals[None, None, :, 0] - hist[..., 0:1])
    ks = jnp.asarray(ks)
    if kmax > 0:
        step = jnp.diff(hist, axis=1)
        obs_heading = jnp.arctan2(step[..., 1], step[..., 0])  # (Q, K)
        ll = -0.5 * jnp.square(wrap(obs_heading[..., None] - phi_all[:, :-1]) / sigma)  # (Q, K, N)
        mask = (jnp.arange(kmax)[None, :] >= kmax - ks[:, None]).astype(ll.dtype)  # (nk, K)
        logw = jnp.einsum("kj,qjn->qkn", mask, ll)
    else:
        logw = jnp.zeros((hist.shape[0], ks.shape[0], goals.shape[0]))
    first = hist[:, kmax - ks]  # (Q, nk, 2): the window's first state
    log_visit = -0.5 * _seg_dist2(first, starts, goals) / visit_bw**2
    return jax.nn.softmax(logw, -1), jax.nn.softmax(logw + log_visit, -1), phi_all[:, -1]


@jax.jit
def _mixture_density(w, phi, sigma, grid):
    """sum_i w_i WN(grid; phi_i, sigma^2): w (Q, nk, N), phi (Q, N), grid (G,) -> (Q, nk, G), per query."""
    def one(args):
        wq, pq = args
        return wq @ wrapped_normal_density(grid[None, :], pq[:, None], sigma)

    return jax.lax.map(one, (w, phi), batch_size=8)


def analytic_stats(starts, goals, hist, ks, sigma, visit_bw, grid):
    """{"var", "ent", "ess", "var_visit", "ent_visit", "ess_visit", "density", "density_visit", "w", "w_visit"}:
    per query and history length (Q, nk) (densities (Q, nk, G)), exact mixture weights (module docstring)."""
    w, wv, phi = analytic_weights(jnp.asarray(starts), jnp.asarray(goals), hist, ks, sigma, visit_bw)
    out = {"w": np.asarray(w), "w_visit": np.asarray(wv)}
    grid_j = jnp.asarray(grid, jnp.float32)
    for tag, ww in (("", w), ("_visit", wv)):
        res = jnp.abs(jnp.einsum("qkn,qn->qk", ww.astype(jnp.complex64), jnp.exp(1j * phi)))
        out["var" + tag] = np.asarray(1.0 - np.exp(-0.5 * sigma**2) * np.asarray(res, float))
        dens = np.asarray(_mixture_density(ww, phi, sigma, grid_j), float)
        out["density" + tag] = dens
        out["ent" + tag] = entropy_from_density(dens, grid)
        out["ess" + tag] = 1.0 / np.sum(np.square(np.asarray(ww, float)), -1)
    return out


def oracle_stats(action_repr, phi, sigma, grid):
    """The best an LEP of this representation can do with full information: the maximum-likelihood
    diagonal Gaussian over the action for the true next-heading law WN(phi, sigma^2) (exact moments by
    quadrature on ``grid``), read back as a heading density. phi (Q,) the query policies' headings at s.
    Also the true law's own statistics. Returns {"var", "ent", "true_var", "true_ent"} (Q,) each."""
    g = np.asarray(grid, float)
    dg = 2 * np.pi / g.size
    p = wrapped_normal_density(g[None, :], np.asarray(phi, float)[:, None], sigma) * dg  # (Q, G), sums to 1
    theta = g[None, :, None]
    acts = np.concatenate([np.cos(theta), np.sin(theta)], -1) if action_repr == "direction" else theta / np.pi
    mean = np.sum(p[..., None] * acts, 1)
    std = np.sqrt(np.sum(p[..., None] * np.square(acts - mean[:, None]), 1))
    dens = learned_heading_density(action_repr, mean, np.log(std), g)
    true = p / dg
    return {"var": circular_variance_from_density(dens, g), "ent": entropy_from_density(dens, g),
            "true_var": circular_variance_from_density(true, g), "true_ent": entropy_from_density(true, g)}


__all__ = ["wrap", "heading_grid", "wrapped_normal_density", "projected_normal_density", "learned_heading_density",
           "actions_to_repr", "analytic_weights", "analytic_stats", "oracle_stats"]
