"""Paper Fig. 1 / Sec. II-A (SPEC.md section 6): in the point-mass world the mixture of many goal-reaching
policies' headings at a state is near uniform, while weighting each policy by how likely it was to
produce the recent state history focuses it.

    from lepjax.experiments import fig1_pointmass as f1
    summary = f1.run(Path("runs/fig1"), "quick")       # config.json, fig1_data.npz, fig1_table.md
    f1.plot(Path("runs/fig1"))                          # fig1.png from fig1_data.npz alone

Setup
-----
* Policies: ``n_pairs`` start/goal pairs (``PointMassEnv.sample_params``). Policy i is the optimal
  feedback law "head for goal i", phi_i(s) = angle(g_i - s), with Gaussian heading noise of std
  ``action_noise_std`` (ACTION_NOISE_STD): pi_i(theta | s) = WN(theta; phi_i(s), sigma^2), a wrapped normal.
* Query states: noisy rollouts of *held-out* pairs (not among the policies nor in the LEP data). Each
  query trajectory is s_0 .. s_K (K = max history length, s_0 its start); the query state is s = s_K.
  Only trajectories whose s_K lies in the central box |x|, |y| <= ``query_box`` and is still at least
  ``query_min_ahead`` from its goal are kept (so goals surround s and the generating policy is still
  heading straight). History length k uses s_{K-k} .. s_K (k transitions; k = 0: the state only).
* Analytic mixtures, exact over the finite policy set (paper eqs. 1-2)::

      pi_c(theta | s_{K-k:K}) = sum_i w_i WN(theta; phi_i(s_K), sigma^2),
      w_i ∝ p(s_{K-k:K} | pi_i) = prod_{j=K-k}^{K-1} WN(theta^obs_j; phi_i(s_j), sigma^2)

  with theta^obs_j = angle(s_{j+1} - s_j) the heading actually taken (at fixed speed the next state is
  a deterministic function of the heading, so the transition density is the heading density up to a
  Jacobian common to all policies). k = 0 gives equal weights: the state-only mixture. Circular
  variance is exact, 1 - e^{-sigma^2/2} |sum_i w_i e^{i phi_i}|; entropy by quadrature on a
  ``grid_points`` periodic grid. The weights' effective number 1 / sum w_i^2 ("ESS") is reported too.
  "analytic, visiting" (ours, beyond the paper's equations) additionally weights policy i by how close
  its path (the segment start_i -> goal_i) passes to the window's first state s_{K-k}, a Gaussian
  kernel of width ``visit_bw``: the mixture the trajectory data (and hence the LEP) actually sample,
  where only policies that pass near a state contribute actions there (paper Fig. 1(b)).
* Learned models (``lepjax.lep``): trajectories are noisy rollouts of every pair in ``PointMassEnv``,
  truncated at arrival (within ARRIVE_TOL of the goal: only the A -> B motion, the paper's "successful
  policies"), split 90/10 by trajectory. "LSTM": the LEP with window ``lep_h``; its distribution at
  s_K after a zero carry at s_{K-k} (it has read k + 1 states, as in its training windows, hence
  max k <= lep_h - 1). "state-only": the same LEP with h = 1, i.e. trained on single states and always
  read from a zero carry: one LSTM cell from a zero state is a one-hidden-layer feed-forward network of
  s (SPEC's "state-only MLP"), trained by the same code.

Action representation (``action_repr``) and the conversion to headings
----------------------------------------------------------------------
The env's action is (1,) in [-1, 1] with heading pi * a (``lepjax/envs/pointmass.py``). It has a cut at
a = +-1 (heading +-pi): a policy heading west emits actions near +1 and near -1, which a unimodal
Gaussian cannot fit (its mean would land near 0: east). So by default ("direction") the LEP is trained
on the 2-D unit direction u = (cos theta, sin theta) of the noisy heading theta actually taken (the env
is stepped with a = theta / pi); its diagonal Gaussian N(mu, diag s^2) over u is read as the
distribution of theta = atan2(u_y, u_x): the projected normal, whose density is exact in closed form
(``projected_normal_density``). "heading": the LEP is trained on the env action a = wrap(theta) / pi
itself and its N(mu, s^2) is read modulo 2: theta = pi a is a wrapped normal (``wrapped_normal_density``).
(The env would clip an a outside [-1, 1] to a heading of +-pi rather than wrap it; the density ignores
that atom.) Statistics of the learned models are computed from the density on the grid.

Resume rule: if ``fig1_data.npz`` exists and its stored config equals the requested one, ``run`` does
not recompute and returns the stored summary with ``resumed=True``; if it exists with a different
config, ``run`` raises ``ConfigMismatch`` unless ``force=True`` (recompute and overwrite).
"""
import copy
import io
import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import ndtr

from lepjax import lep
from lepjax.analysis.circular import circular_variance_from_density, entropy_from_density
from lepjax.envs.pointmass import POINTMASS_SPEED, PointMassEnv, pointmass_expert
from lepjax.envs.rollout import rollout
from lepjax.io import atomic_write_bytes, atomic_write_text, run_metadata

FORMAT = "lepjax.experiments.fig1_pointmass/1"
DATA_FILE, CONFIG_FILE, TABLE_FILE, FIGURE_FILE = "fig1_data.npz", "config.json", "fig1_table.md", "fig1.png"

# Constants not fixed by the paper (its toy has no numbers at all).
ACTION_NOISE_STD = 0.3  # ours: heading noise std [rad] (17 deg) of every policy, pi_i = WN(phi_i(s), sigma^2).
# Small enough that a noisy policy keeps e^{-sigma^2/2} = 96 % of its progress per step and still reaches
# its goal; large enough that the mixtures' entropies stay far from a point mass's and that one observed step
# pins the heading only to about +-sigma sqrt(2), so the focusing still improves over the next steps.
QUERY_BOX = 0.25  # ours: query states lie in |x|, |y| <= 0.25 of the [-1, 1]^2 arena. The arena is bounded, so
# goals surround a state evenly only near its centre: the state-only mixture's circular variance is 0.98 at
# (0, 0), 0.83 at (0.25, 0), 0.76 at (0.25, 0.25) but 0.67 at (0.5, 0) and 0.55 at (0.5, 0.5).
QUERY_MIN_AHEAD = 0.2  # ours: m (4 steps) a query state must still be from its goal (policy still straight).
QUERY_OVERSAMPLE = 64  # ours: held-out candidates drawn per query kept (the filters keep 3.4-5.8 %, k_max 15-5).
VISIT_BW = 0.05  # ours: m, path-kernel width of the "visiting" mixture (one step; the lateral noise
# spread of a path, speed * sigma * sqrt(steps), is 0.03-0.08 m).
ARRIVE_TOL = POINTMASS_SPEED  # ours: a trajectory ends at the step that brings it within one step of its goal.
GRID_POINTS = 720  # ours: 0.5-deg periodic grid for densities (sigma = 17 deg is resolved by ~34 points).
VAL_FRAC = 0.1  # ours: held-out fraction of trajectories for the LEP's validation NLL.
N_EXAMPLE_PATHS = 40  # ours: training trajectories stored for the figure's trajectory panel.
N_TOP_POLICIES = 6  # ours: highest-weight "visiting" policies drawn (start -> goal) in that panel.
ACTION_REPRS = ("direction", "heading")

LEP_LR = 1e-2  # ours: Adam step (LEPTrainConfig's default is 1e-3). The heading is carried only by position
# differences of 0.05 m (0.1 normalised units) that the LSTM must amplify ~10x; with 512 pairs, 32 units and
# 1000 steps at 3e-3 it only used histories of >= 3 states (variance 0.88, 0.53 at k = 1, 2), at 1e-2 / 2000 steps
# from k = 2 on (0.35, 0.05); the quick preset (64 units, 5000 steps) uses k = 1 too.
_BASE = {
    "seed": 0,
    "n_pairs": 512,  # policies (start/goal pairs): the analytic mixture and the LEP's data
    "rollouts_per_pair": 1,  # noisy trajectories per pair in the LEP data
    "n_queries": 64,
    "history_lengths": [0, 1, 2, 3, 5, 8],
    "action_noise_std": ACTION_NOISE_STD,
    "action_repr": "direction",
    "query_box": QUERY_BOX,
    "query_min_ahead": QUERY_MIN_AHEAD,
    "visit_bw": VISIT_BW,
    "grid_points": GRID_POINTS,
    "lep_h": 10,
    "lep_hidden": 32,
    "lep_steps": 3000,
    "lep_batch": 64,
    "lep_lr": LEP_LR,
    "lep_eval_every": 500,
    "lep_val_windows": 512,
}
PRESETS = {
    # The test's: ~10 s on 2 slow CPU cores with a warm compilation cache.
    "tiny": {**_BASE, "n_pairs": 256, "n_queries": 32, "history_lengths": [0, 1, 2, 3, 5], "lep_h": 6,
             "lep_hidden": 16, "lep_steps": 800, "lep_batch": 32, "lep_eval_every": 400, "lep_val_windows": 256},
    # CPU: ~30 s on 2 slow cores (cold compilation cache).
    "quick": {**_BASE, "n_pairs": 1000, "n_queries": 128, "lep_hidden": 64, "lep_steps": 5000},
    # One GPU (or a patient CPU): 1000 pairs x 4 rollouts, the default 128-unit LEP, 5000 steps.
    "paper": {**_BASE, "n_pairs": 1000, "rollouts_per_pair": 4, "n_queries": 256,
              "history_lengths": [0, 1, 2, 3, 5, 8, 12, 15], "lep_h": 16, "lep_hidden": lep.DEFAULT_HIDDEN,
              "lep_steps": 5000, "lep_batch": 128, "lep_lr": 3e-3, "lep_eval_every": 500, "lep_val_windows": 2048},
}


class ConfigMismatch(ValueError):
    """``fig1_data.npz`` in the run folder was computed with another config (pass force=True)."""


# ---------------------------------------------------------------------------------------------- config
def make_config(preset: str = "quick", overrides: dict = None) -> dict:
    """The preset's config with ``overrides`` applied (unknown keys raise), validated."""
    if preset not in PRESETS:
        raise ValueError(f"fig1: unknown preset {preset!r}; presets: {sorted(PRESETS)}")
    cfg = copy.deepcopy(PRESETS[preset])
    unknown = sorted(set(overrides or {}) - set(cfg))
    if unknown:
        raise ValueError(f"fig1: unknown config key(s) {unknown}; keys: {sorted(cfg)}")
    cfg.update(copy.deepcopy(overrides or {}))
    cfg["preset"] = preset
    return _validate(cfg)


def _validate(cfg: dict) -> dict:
    for k in ("seed",):
        if isinstance(cfg[k], bool) or not isinstance(cfg[k], (int, np.integer)) or cfg[k] < 0:
            raise ValueError(f"fig1: {k} must be an int >= 0, got {cfg[k]!r}")
    for k in ("n_pairs", "rollouts_per_pair", "n_queries", "grid_points", "lep_h", "lep_hidden", "lep_steps",
              "lep_batch", "lep_eval_every", "lep_val_windows"):
        if isinstance(cfg[k], bool) or not isinstance(cfg[k], (int, np.integer)) or cfg[k] < 1:
            raise ValueError(f"fig1: {k} must be a positive int, got {cfg[k]!r}")
        cfg[k] = int(cfg[k])
    for k in ("action_noise_std", "query_box", "query_min_ahead", "visit_bw", "lep_lr"):
        v = cfg[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"fig1: {k} must be a positive number, got {v!r}")
        cfg[k] = float(v)
    if cfg["action_noise_std"] > 1.0:
        raise ValueError(f"fig1: action_noise_std must be <= 1 rad (wrapped-normal kernel), got {cfg['action_noise_std']}")
    if cfg["action_repr"] not in ACTION_REPRS:
        raise ValueError(f"fig1: action_repr must be one of {ACTION_REPRS}, got {cfg['action_repr']!r}")
    ks = cfg["history_lengths"]
    if (not isinstance(ks, (list, tuple)) or not ks or any(isinstance(k, bool) or not isinstance(k, (int, np.integer))
                                                             for k in ks)
            or list(ks) != sorted(set(ks)) or ks[0] != 0):
        raise ValueError(f"fig1: history_lengths must be increasing distinct ints starting at 0, got {ks!r}")
    cfg["history_lengths"] = [int(k) for k in ks]
    if ks[-1] > cfg["lep_h"] - 1:
        raise ValueError(f"fig1: max history length {ks[-1]} needs lep_h >= {ks[-1] + 1} (the LEP reads k + 1 "
                         f"states of a window), got lep_h = {cfg['lep_h']}")
    if cfg["lep_steps"] % cfg["lep_eval_every"]:
        raise ValueError(f"fig1: lep_steps {cfg['lep_steps']} must be a multiple of lep_eval_every")
    if cfg["grid_points"] < 64:
        raise ValueError(f"fig1: grid_points must be >= 64, got {cfg['grid_points']}")
    return cfg


def _config_json(cfg: dict) -> str:
    return json.dumps(cfg, sort_keys=True)


def _keys(seed: int) -> dict:
    root = jax.random.key(seed)
    names = ("pairs", "rollouts", "queries", "query_rollouts", "split", "lstm", "state_only")
    return {n: jax.random.fold_in(root, i) for i, n in enumerate(names)}


# ---------------------------------------------------------------------------------------------- angles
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


# ---------------------------------------------------------------------------------------------- data
def _noisy_policy(sigma):
    """Rollout policy: the expert heading plus N(0, sigma^2) rad, wrapped; env action = heading / pi.
    policy_state is a PRNG key."""

    def policy(key, obs, env_state, params, t):
        del env_state, t
        key, k = jax.random.split(key)
        theta = wrap(jnp.pi * pointmass_expert(obs, params)[0] + sigma * jax.random.normal(k, ()))
        return (theta / jnp.pi)[None], key

    return policy


def _rollouts(env, key, params, sigma, length):
    """Noisy rollouts vmapped over params (leading axis N): obs (N, T+1, 2), action (N, T, 1), dist (N, T)."""
    pol = _noisy_policy(sigma)
    keys = jax.random.split(key, jax.tree.leaves(params)[0].shape[0])

    def one(k, p):
        k1, k2 = jax.random.split(k)
        return rollout(env, pol, k1, p, policy_state=k2, length=length)

    return jax.jit(jax.vmap(one))(keys, params)


def _arrival_lengths(dist, tol=ARRIVE_TOL):
    """(N,) steps up to and including the first one that ends within tol of the goal (T if none)."""
    dist = np.asarray(dist)
    hit = dist < tol
    return np.where(hit.any(1), hit.argmax(1) + 1, dist.shape[1]).astype(np.int32)


def make_dataset(env, cfg, keys, pairs):
    """Noisy, arrival-truncated trajectories of every pair (``rollouts_per_pair`` each) as a TrajectoryDataset
    in the config's action representation."""
    r = cfg["rollouts_per_pair"]
    rep = jax.tree.map(lambda x: jnp.repeat(x, r, axis=0), pairs)
    out = _rollouts(env, keys["rollouts"], rep, cfg["action_noise_std"], env.episode_length)
    lengths = _arrival_lengths(out["dist"])
    t = out["action"].shape[1]
    ro = {"obs": np.asarray(out["obs"]), "action": actions_to_repr(cfg["action_repr"], out["action"]),
          "alive": np.arange(t)[None, :] < lengths[:, None]}
    prov = {"source": "pointmass:noisy_expert", "env": "pointmass", "seed": cfg["seed"], "n_pairs": cfg["n_pairs"],
            "rollouts_per_pair": r, "action_noise_std": cfg["action_noise_std"], "action_repr": cfg["action_repr"],
            "truncated_at_arrival_tol": ARRIVE_TOL}
    return lep.from_rollouts(ro, prov), np.asarray(out["obs"]), lengths


def make_queries(env, cfg, keys):
    """Query trajectories from held-out pairs: (hist (Q, K+1, 2), goals (Q, 2), starts (Q, 2)); s = hist[:, -1]."""
    kmax, q = cfg["history_lengths"][-1], cfg["n_queries"]
    m = q * QUERY_OVERSAMPLE
    cand = jax.vmap(env.sample_params)(jax.random.split(keys["queries"], m))
    if kmax == 0:
        hist = np.asarray(cand.start)[:, None, :]
        dmin = np.linalg.norm(np.asarray(cand.goal) - hist[:, 0], axis=-1)
    else:
        out = _rollouts(env, keys["query_rollouts"], cand, cfg["action_noise_std"], kmax)
        hist = np.asarray(out["obs"])
        dmin = np.asarray(out["dist"]).min(1)
    goal = np.asarray(cand.goal)
    s = hist[:, -1]
    ok = ((np.abs(s) <= cfg["query_box"]).all(1) & (np.linalg.norm(goal - s, axis=-1) >= cfg["query_min_ahead"])
          & (dmin >= ARRIVE_TOL))
    idx = np.flatnonzero(ok)[:q]
    if idx.size < q:
        raise ValueError(f"fig1: only {idx.size} of {m} candidate query trajectories pass the filters (need {q}); "
                         "lower n_queries, the max history length or query_min_ahead, or widen query_box")
    return hist[idx].astype(np.float32), goal[idx].astype(np.float32), np.asarray(cand.start)[idx].astype(np.float32)


# ---------------------------------------------------------------------------------------------- analytic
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


# ---------------------------------------------------------------------------------------------- learned
def learned_gaussians(config: lep.LEPConfig, params, hist, ks):
    """The LEP's (mean, log_std) at the query state s_K after a zero carry at s_{K-k}, for every query and
    k in ks: hist (Q, K+1, obs) -> (Q, nk, act) each. One jitted program (vmap over queries and k; the
    carry is reset before step K-k, earlier steps are discarded)."""
    return _learned_gaussians(config, params, jnp.asarray(hist), jnp.asarray(ks, jnp.int32))


def _learned_one(config, params, hist, k):
    kmax = hist.shape[0] - 1
    zero = lep.zero_carry(config)

    def body(carry, inp):
        j, s = inp
        carry = jax.tree.map(lambda c, z: jnp.where(j == kmax - k, z, c), carry, zero)
        carry, mean, log_std = lep.step(config, params, carry, s)
        return carry, (mean, log_std)

    _, (mean, log_std) = jax.lax.scan(body, zero, (jnp.arange(kmax + 1), hist))
    return mean[-1], log_std[-1]


def _learned_gaussians_impl(config, params, hist, ks):
    f = jax.vmap(jax.vmap(lambda h, k: _learned_one(config, params, h, k), (None, 0)), (0, None))
    return f(hist, ks)


_learned_gaussians = jax.jit(_learned_gaussians_impl, static_argnums=0)


def learned_stats(action_repr, config, params, hist, ks, grid):
    """{"var", "ent"} (Q, nk) and "density" (Q, nk, G) of a trained LEP at the query states."""
    mean, log_std = learned_gaussians(config, params, hist, ks)
    dens = learned_heading_density(action_repr, mean, log_std, grid)
    return {"var": circular_variance_from_density(dens, grid), "ent": entropy_from_density(dens, grid),
            "density": dens, "mean": np.asarray(mean), "log_std": np.asarray(log_std)}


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


def _train(key, cfg, h, train, held, verbose, label):
    config = lep.LEPConfig(obs_size=2, act_size=train.act_size, h=h, hidden=cfg["lep_hidden"])
    tcfg = lep.LEPTrainConfig(lr=cfg["lep_lr"], batch_size=cfg["lep_batch"], steps=cfg["lep_steps"],
                              eval_every=cfg["lep_eval_every"], val_windows=cfg["lep_val_windows"])
    t0 = time.perf_counter()
    params, hist = lep.train_lep(key, config, train, held, tcfg)
    if verbose:
        print(f"fig1: {label} (h={h}, hidden={cfg['lep_hidden']}) val NLL {hist['val_nll_init']:.3f} -> "
              f"{hist['val_nll'][-1]:.3f} in {time.perf_counter() - t0:.1f} s", flush=True)
    return config, params, hist


# ---------------------------------------------------------------------------------------------- run
def _summary(data: dict, resumed: bool) -> dict:
    """JSON-able summary from the saved arrays (means over query states)."""
    out = {"resumed": resumed, "config": json.loads(str(data["config_json"])),
           "history_lengths": [int(k) for k in data["history_lengths"]]}
    for name in ("analytic", "visit", "lstm", "state_only"):
        for stat in ("var", "ent"):
            out[f"{name}_{stat}"] = [float(v) for v in np.atleast_1d(data[f"{name}_{stat}_mean"])]
    for name in ("analytic", "visit"):
        out[f"{name}_ess"] = [float(v) for v in data[f"{name}_ess_mean"]]
    out["val_nll"] = {"lstm": float(data["lstm_val_nll"][-1]), "state_only": float(data["state_only_val_nll"][-1])}
    out["val_nll_init"] = {"lstm": float(data["lstm_val_nll_init"]),
                           "state_only": float(data["state_only_val_nll_init"])}
    for name in ("oracle", "true"):
        for stat in ("var", "ent"):
            out[f"{name}_{stat}"] = float(data[f"{name}_{stat}_mean"])
    out["seconds"] = float(data["seconds"])
    return out


def table(summary: dict) -> str:
    """Markdown table of the summary (means over query states; var: circular variance, H: entropy [nats])."""
    c = summary["config"]
    lines = [
        f"Fig. 1 point mass ({c['preset']} preset): {c['n_pairs']} policies, {c['n_queries']} held-out query "
        f"states, heading noise {c['action_noise_std']} rad, LEP h = {c['lep_h']}, hidden {c['lep_hidden']}, "
        f"{c['lep_steps']} steps, action repr {c['action_repr']!r}. Means over query states; "
        f"var = circular variance, H = entropy [nats] (uniform: {math.log(2 * math.pi):.3f}).",
        "",
        "| k | analytic var | analytic H | ESS | visiting var | visiting H | visiting ESS | LSTM var | LSTM H "
        "| state-only var | state-only H |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    so_v, so_h = summary["state_only_var"][0], summary["state_only_ent"][0]
    for i, k in enumerate(summary["history_lengths"]):
        lines.append(
            f"| {k} | {summary['analytic_var'][i]:.3f} | {summary['analytic_ent'][i]:.3f} | "
            f"{summary['analytic_ess'][i]:.1f} | {summary['visit_var'][i]:.3f} | {summary['visit_ent'][i]:.3f} | "
            f"{summary['visit_ess'][i]:.1f} | {summary['lstm_var'][i]:.3f} | {summary['lstm_ent'][i]:.3f} | "
            f"{so_v:.3f} | {so_h:.3f} |")
    v, v0 = summary["val_nll"], summary["val_nll_init"]
    lines += ["", f"Reference at the query states: the true next-heading law WN(phi*, sigma^2) of the held-out policy "
              f"has var {summary['true_var']:.3f}, H {summary['true_ent']:.3f}; the best diagonal Gaussian over the "
              f"{c['action_repr']!r} action for it (the LEP's floor with full information) reads as var "
              f"{summary['oracle_var']:.3f}, H {summary['oracle_ent']:.3f}.",
              "", f"LEP validation NLL (nats per action dim): LSTM {v0['lstm']:.3f} -> {v['lstm']:.3f}, "
              f"state-only (h = 1) {v0['state_only']:.3f} -> {v['state_only']:.3f}."]
    return "\n".join(lines) + "\n"


def load_data(run_dir) -> dict:
    path = Path(run_dir) / DATA_FILE
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    fmt = str(data.get("format", ""))
    if fmt != FORMAT:
        raise ValueError(f"fig1: {path} is not a {FORMAT} file (format {fmt!r})")
    return data


def run(run_dir, preset: str = "quick", *, overrides: dict = None, verbose: bool = True, force: bool = False) -> dict:
    """Compute Fig. 1's numbers into ``run_dir`` (config.json, fig1_data.npz, fig1_table.md) and return the
    summary (means over query states per history length; ``resumed`` tells whether it was loaded).
    Resume rule in the module docstring."""
    run_dir = Path(run_dir)
    cfg = make_config(preset, overrides)
    cfg_json = _config_json(cfg)
    if (run_dir / DATA_FILE).exists() and not force:
        data = load_data(run_dir)
        if str(data["config_json"]) == cfg_json:
            if verbose:
                print(f"fig1: {run_dir / DATA_FILE} exists with this config: not recomputing", flush=True)
            return _summary(data, resumed=True)
        raise ConfigMismatch(f"fig1: {run_dir / DATA_FILE} was computed with another config; pass force=True to "
                             f"overwrite, or use another run folder.\n stored: {data['config_json']}\n wanted: "
                             f"{cfg_json}")
    t0 = time.perf_counter()
    env = PointMassEnv()
    keys = _keys(cfg["seed"])
    ks = np.asarray(cfg["history_lengths"])
    grid = heading_grid(cfg["grid_points"])
    sigma = cfg["action_noise_std"]

    pairs = jax.vmap(env.sample_params)(jax.random.split(keys["pairs"], cfg["n_pairs"]))
    starts, goals = np.asarray(pairs.start), np.asarray(pairs.goal)
    hist, q_goals, q_starts = make_queries(env, cfg, keys)

    an = analytic_stats(starts, goals, hist, ks, sigma, cfg["visit_bw"], grid)
    if verbose:
        print(f"fig1: analytic var by k {np.round(an['var'].mean(0), 3).tolist()} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)

    data, obs, lengths = make_dataset(env, cfg, keys, pairs)
    train, held = data.split(keys["split"], VAL_FRAC)
    lstm_cfg, lstm_p, lstm_h = _train(keys["lstm"], cfg, cfg["lep_h"], train, held, verbose, "LSTM LEP")
    so_cfg, so_p, so_h = _train(keys["state_only"], cfg, 1, train, held, verbose, "state-only LEP")
    ls = learned_stats(cfg["action_repr"], lstm_cfg, lstm_p, hist, ks, grid)
    so = learned_stats(cfg["action_repr"], so_cfg, so_p, hist[:, -1:], np.zeros(1, np.int32), grid)
    phi_true = np.arctan2(q_goals[:, 1] - hist[:, -1, 1], q_goals[:, 0] - hist[:, -1, 0])
    orc = oracle_stats(cfg["action_repr"], phi_true, sigma, grid)
    seconds = time.perf_counter() - t0

    # figure material: some training paths (NaN after arrival), query 0 and its top policies
    n_ex = min(N_EXAMPLE_PATHS, obs.shape[0])
    ex = obs[:n_ex].astype(np.float64)
    ex[np.arange(ex.shape[1])[None, :] > lengths[:n_ex, None]] = np.nan
    arrays = {
        "format": np.asarray(FORMAT), "config_json": np.asarray(cfg_json), "seconds": np.asarray(seconds),
        "history_lengths": ks, "grid": grid,
        "query_hist": hist, "query_goals": q_goals, "query_starts": q_starts,
        "example_paths": ex, "policy_starts": starts, "policy_goals": goals,
        "w_q0_kmax": an["w"][0, -1], "w_visit_q0_kmax": an["w_visit"][0, -1],
        "density_q0_analytic": an["density"][0], "density_q0_visit": an["density_visit"][0],
        "density_q0_lstm": ls["density"][0], "density_q0_state_only": so["density"][0, 0],
        "lstm_val_nll": lstm_h["val_nll"], "lstm_train_nll": lstm_h["train_nll"], "lstm_steps": lstm_h["step"],
        "lstm_val_nll_init": np.asarray(lstm_h["val_nll_init"]),
        "state_only_val_nll": so_h["val_nll"], "state_only_train_nll": so_h["train_nll"],
        "state_only_val_nll_init": np.asarray(so_h["val_nll_init"]),
        "dataset_trajectories": np.asarray(data.count), "dataset_mean_length": np.asarray(lengths.mean()),
    }
    for name, src, tags in (("analytic", an, ("var", "ent", "ess")), ("visit", an, ("var_visit", "ent_visit",
                                                                                     "ess_visit")),
                            ("lstm", ls, ("var", "ent")), ("state_only", so, ("var", "ent")),
                            ("oracle", orc, ("var", "ent")), ("true", {"var": orc["true_var"],
                                                                     "ent": orc["true_ent"]}, ("var", "ent"))):
        for tag in tags:
            stat = tag.split("_")[0]
            v = np.asarray(src[tag], float)
            if name == "state_only":
                v = v[:, 0]  # (Q,): one state-only distribution per query
            arrays[f"{name}_{stat}"] = v  # per query (Q, nk) or (Q,)
            arrays[f"{name}_{stat}_mean"] = v.mean(0)
            arrays[f"{name}_{stat}_std"] = v.std(0)
    for k, v in arrays.items():
        v = np.asarray(v)
        if k != "example_paths" and np.issubdtype(v.dtype, np.floating) and not np.all(np.isfinite(v)):
            raise FloatingPointError(f"fig1: non-finite values in {k}")

    meta = run_metadata(cfg)
    meta["seeds"] = {"seed": cfg["seed"], "derived_keys": "jax.random.fold_in(key(seed), i) for i, name in "
                     "enumerate(['pairs', 'rollouts', 'queries', 'query_rollouts', 'split', 'lstm', 'state_only'])"}
    meta["constants"] = {"ARRIVE_TOL": ARRIVE_TOL, "QUERY_OVERSAMPLE": QUERY_OVERSAMPLE, "VAL_FRAC": VAL_FRAC,
                         "POINTMASS_SPEED": POINTMASS_SPEED}
    meta["lep"] = {"lstm": {**lstm_cfg.to_dict(), "training": lep.summarize(lstm_h)},
                   "state_only": {**so_cfg.to_dict(), "training": lep.summarize(so_h)},
                   "dataset": data.provenance}
    run_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_text(run_dir / CONFIG_FILE, json.dumps(meta, indent=1, default=str) + "\n")
    atomic_write_bytes(run_dir / DATA_FILE, buf.getvalue())
    summary = _summary(load_data(run_dir), resumed=False)
    atomic_write_text(run_dir / TABLE_FILE, table(summary))
    if verbose:
        print(table(summary), flush=True)
    return summary


# ---------------------------------------------------------------------------------------------- plot
def plot(run_dir) -> list:
    """Draw ``fig1.png`` from ``fig1_data.npz`` alone: (a) example trajectories, the query history and the
    policies it singles out; (b) heading densities at that query state; (c) circular variance and (d)
    entropy against history length (analytic, LSTM, state-only). Returns [path]."""
    from lepjax.analysis.figures import plot_circular_panels, pyplot, save_figure, subplots

    run_dir = Path(run_dir)
    d = load_data(run_dir)
    cfg = json.loads(str(d["config_json"]))
    ks = d["history_lengths"]
    fig, axes = subplots(2, 2, figsize=(12, 11.5), gridspec_kw={"hspace": 0.45})
    from matplotlib.patches import Rectangle
    ax = axes[0, 0]
    for p in d["example_paths"]:
        ax.plot(p[:, 0], p[:, 1], color="0.8", linewidth=0.8)
    w = d["w_q0_kmax"]
    big = w > 1e-3
    ax.scatter(d["policy_goals"][big, 0], d["policy_goals"][big, 1], s=400 * w[big] / w.max(), color="tab:orange",
               alpha=0.7, label=f"goals weighted by p(history | policy), k = {int(ks[-1])}")
    wv = d["w_visit_q0_kmax"]
    for i in np.argsort(-wv)[:N_TOP_POLICIES]:
        a, b = d["policy_starts"][i], d["policy_goals"][i]
        ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:green", alpha=float(0.3 + 0.7 * wv[i] / wv.max()),
                linewidth=1.2)
    ax.plot([], [], color="tab:green", label=f"top-{N_TOP_POLICIES} policies, visiting weights (start -> goal)")
    qh = d["query_hist"]
    ax.scatter(qh[:, -1, 0], qh[:, -1, 1], s=6, color="tab:blue", alpha=0.5, label="query states")
    ax.plot(qh[0, :, 0], qh[0, :, 1], "k.-", label=f"query history (k = {int(ks[-1])})")
    ax.plot(*qh[0, -1], "r*", markersize=14, label="query state s")
    ax.plot(*d["query_goals"][0], "kx", markersize=10, markeredgewidth=2, zorder=5, label="its (unseen) goal")
    ax.plot([], [], color="0.8", label="training trajectories")
    box = cfg["query_box"]
    ax.add_patch(Rectangle((-box, -box), 2 * box, 2 * box, fill=False, linestyle=":", color="tab:blue"))
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_aspect("equal")
    ax.set_title("(a) point mass: trajectories, a query state and its history")
    ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2)

    ax = axes[0, 1]
    g = d["grid"]
    # colours as in panels (c), (d): plot_circular_panels draws state-only LEP, analytic, visiting, LSTM as C0-C3
    ax.plot(g, d["density_q0_analytic"][0], "--", color="C1", label="analytic, state only (k = 0)")
    ax.plot(g, d["density_q0_analytic"][-1], color="C1", label=f"analytic, history k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_visit"][-1], color="C2", label=f"analytic visiting, k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_lstm"][0], "--", color="C3", label="LSTM LEP, k = 0")
    ax.plot(g, d["density_q0_lstm"][-1], color="C3", label=f"LSTM LEP, k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_state_only"], ":", color="C0", label="state-only LEP (h = 1)")
    phi = np.arctan2(*(d["query_goals"][0] - d["query_hist"][0, -1])[::-1])
    ax.axvline(phi, color="k", linewidth=0.8, label="heading to its goal")
    ax.axhline(1 / (2 * np.pi), color="k", linestyle=":", linewidth=1, label="uniform")
    ax.set_xlabel("heading at the query state [rad]")
    ax.set_ylabel("density")
    ax.set_title("(b) action distribution at the query state")
    ax.legend(fontsize="x-small")

    var_so = {"analytic (k = 0)": float(d["analytic_var_mean"][0]),
              "LEP h = 1": np.full(len(ks), float(d["state_only_var_mean"]))}
    ent_so = {"analytic (k = 0)": float(d["analytic_ent_mean"][0]),
              "LEP h = 1": np.full(len(ks), float(d["state_only_ent_mean"]))}
    var_h = {"analytic": d["analytic_var_mean"], "analytic, visiting": d["visit_var_mean"],
             "LSTM LEP": d["lstm_var_mean"]}
    ent_h = {"analytic": d["analytic_ent_mean"], "analytic, visiting": d["visit_ent_mean"],
             "LSTM LEP": d["lstm_ent_mean"]}
    plot_circular_panels(axes[1], ks, var_so, var_h, ent_so, ent_h)
    for ax, stat in zip(axes[1], ("var", "ent")):
        ax.axhline(float(d[f"oracle_{stat}_mean"]), color="tab:green", linestyle=":", linewidth=1,
                   label="LEP floor (diag. Gaussian, full information)")
        ax.axhline(float(d[f"true_{stat}_mean"]), color="tab:purple", linestyle=":", linewidth=1,
                   label=r"true next-heading law WN($\phi^*, \sigma^2$)")
        ax.legend(fontsize="x-small")
    axes[1, 0].set_title(f"(c) circular variance, mean over {d['query_hist'].shape[0]} query states")
    axes[1, 1].set_title("(d) entropy")
    fig.suptitle(f"Fig. 1 point mass ({cfg['preset']}): {cfg['n_pairs']} policies, heading noise "
                 f"{cfg['action_noise_std']} rad")
    path = save_figure(fig, run_dir / FIGURE_FILE)
    pyplot().close(fig)
    return [path]


__all__ = ["PRESETS", "ACTION_NOISE_STD", "ConfigMismatch", "make_config", "run", "plot", "table", "load_data",
           "analytic_weights", "analytic_stats", "learned_gaussians", "learned_stats", "learned_heading_density",
           "projected_normal_density", "wrapped_normal_density", "heading_grid", "make_queries", "make_dataset"]
