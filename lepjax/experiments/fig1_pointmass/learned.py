"""Fig. 1's data and learned models: noisy rollouts of the point-mass policies (the LEP's trajectories,
truncated at arrival, and the held-out query histories), LEP training, and the learned models' heading
distributions at the query states.
"""
import time

import jax
import jax.numpy as jnp
import numpy as np

from lepjax import lep
from lepjax.analysis.circular import circular_variance_from_density, entropy_from_density
from lepjax.envs.pointmass import POINTMASS_SPEED, pointmass_expert
from lepjax.envs.rollout import rollout
from lepjax.experiments.fig1_pointmass.analytic import actions_to_repr, learned_heading_density, wrap

QUERY_OVERSAMPLE = 64  # ours: held-out candidates drawn per query kept (the filters keep 3.4-5.8 %, k_max 15-5).
ARRIVE_TOL = POINTMASS_SPEED  # ours: a trajectory ends at the step that brings it within one step of its goal.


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
    r = cfg.rollouts_per_pair
    rep = jax.tree.map(lambda x: jnp.repeat(x, r, axis=0), pairs)
    out = _rollouts(env, keys["rollouts"], rep, cfg.action_noise_std, env.episode_length)
    lengths = _arrival_lengths(out["dist"])
    t = out["action"].shape[1]
    ro = {"obs": np.asarray(out["obs"]), "action": actions_to_repr(cfg.action_repr, out["action"]),
          "alive": np.arange(t)[None, :] < lengths[:, None]}
    prov = {"source": "pointmass:noisy_expert", "env": "pointmass", "seed": cfg.seed, "n_pairs": cfg.n_pairs,
            "rollouts_per_pair": r, "action_noise_std": cfg.action_noise_std, "action_repr": cfg.action_repr,
            "truncated_at_arrival_tol": ARRIVE_TOL}
    return lep.from_rollouts(ro, prov), np.asarray(out["obs"]), lengths


def make_queries(env, cfg, keys):
    """Query trajectories from held-out pairs: (hist (Q, K+1, 2), goals (Q, 2), starts (Q, 2)); s = hist[:, -1]."""
    kmax, q = cfg.history_lengths[-1], cfg.n_queries
    m = q * QUERY_OVERSAMPLE
    cand = jax.vmap(env.sample_params)(jax.random.split(keys["queries"], m))
    if kmax == 0:
        hist = np.asarray(cand.start)[:, None, :]
        dmin = np.linalg.norm(np.asarray(cand.goal) - hist[:, 0], axis=-1)
    else:
        out = _rollouts(env, keys["query_rollouts"], cand, cfg.action_noise_std, kmax)
        hist = np.asarray(out["obs"])
        dmin = np.asarray(out["dist"]).min(1)
    goal = np.asarray(cand.goal)
    s = hist[:, -1]
    ok = ((np.abs(s) <= cfg.query_box).all(1) & (np.linalg.norm(goal - s, axis=-1) >= cfg.query_min_ahead)
          & (dmin >= ARRIVE_TOL))
    idx = np.flatnonzero(ok)[:q]
    if idx.size < q:
        raise ValueError(f"fig1: only {idx.size} of {m} candidate query trajectories pass the filters (need {q}); "
                         "lower n_queries, the max history length or query_min_ahead, or widen query_box")
    return hist[idx].astype(np.float32), goal[idx].astype(np.float32), np.asarray(cand.start)[idx].astype(np.float32)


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


def train_model(key, cfg, h, train, held, verbose, label):
    """An LEP of window ``h`` (``cfg.lep_*`` settings) trained on the TrajectoryDataset ``train``,
    validated on ``held``: (LEPConfig, params, history of ``lep.train_lep``)."""
    config = lep.LEPConfig(obs_size=2, act_size=train.act_size, h=h, hidden=cfg.lep_hidden)
    tcfg = lep.LEPTrainConfig(lr=cfg.lep_lr, batch_size=cfg.lep_batch, steps=cfg.lep_steps,
                              eval_every=cfg.lep_eval_every, val_windows=cfg.lep_val_windows)
    t0 = time.perf_counter()
    params, hist = lep.train_lep(key, config, train, held, tcfg)
    if verbose:
        print(f"fig1: {label} (h={h}, hidden={cfg.lep_hidden}) val NLL {hist['val_nll_init']:.3f} -> "
              f"{hist['val_nll'][-1]:.3f} in {time.perf_counter() - t0:.1f} s", flush=True)
    return config, params, hist


__all__ = ["QUERY_OVERSAMPLE", "ARRIVE_TOL", "make_dataset", "make_queries", "learned_gaussians", "learned_stats",
           "train_model"]
