"""PPO's advantage estimate and losses (Schulman et al. 2016, 2017) as pure functions, in OpenAI
Baselines ppo2's form (``ppo2/runner.py``, ``ppo2/model.py``); ``ppo.loss`` composes them.

Shapes: T steps, any batch axes ``...`` (envs); a minibatch is flat (B,).
"""
import math

import jax
import jax.numpy as jnp

ADV_EPS = 1e-8  # ppo2 model.py: advs = (advs - advs.mean()) / (advs.std() + 1e-8)


def gae(reward, value, done, stop, v_term, last_value, gamma, lam):
    """Generalised advantage estimation over one rollout, backwards in time.

    reward, value, v_term: (T, ...) float32; done, stop: (T, ...) bool; last_value (...): V of the
    state after the last step. ``done``: the episode ended at this step (the next state is a reset);
    ``stop``: it ended for good (terminated: no bootstrap). At a ``done & ~stop`` step (a time-limit
    cut) the bootstrap value is ``v_term`` = V(terminal observation); otherwise V of the next state::

        delta_t = r_t + gamma boot_t - V(s_t),   A_t = delta_t + gamma lam (1 - done_t) A_{t+1}

    Returns (advantages, returns = advantages + value), each (T, ...)."""
    next_values = jnp.concatenate([value[1:], last_value[None]], axis=0)
    boot = jnp.where(done, jnp.where(stop, 0.0, v_term), next_values)
    delta = reward + gamma * boot - value
    cont = 1.0 - done.astype(jnp.float32)

    def back(adv_next, inp):
        d, c = inp
        adv = d + gamma * lam * c * adv_next
        return adv, adv

    _, adv = jax.lax.scan(back, jnp.zeros_like(last_value), (delta, cont), reverse=True)
    return adv, adv + value


def normalize_advantages(adv):
    """(adv - mean) / (std + ADV_EPS) over the minibatch (ppo2: per minibatch)."""
    return (adv - jnp.mean(adv)) / (jnp.std(adv) + ADV_EPS)


def policy_loss(logp, old_logp, adv, clip):
    """Clipped surrogate ``mean(max(-A r, -A clip(r, 1 - clip, 1 + clip)))``, r = exp(logp - old_logp).
    logp, old_logp, adv (B,) (adv normalised); clip: scalar. Returns (loss, {"approx_kl":
    0.5 mean((logp - old_logp)^2), "clipfrac": fraction of |r - 1| > clip})."""
    ratio = jnp.exp(logp - old_logp)
    pg = jnp.mean(jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1.0 - clip, 1.0 + clip)))
    approx_kl = 0.5 * jnp.mean(jnp.square(logp - old_logp))
    clipfrac = jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32))
    return pg, {"approx_kl": approx_kl, "clipfrac": clipfrac}


def value_loss(v, old_v, ret, clip, *, clipped: bool = True):
    """``0.5 mean(max((v - R)^2, (old_v + clip(v - old_v, +-clip) - R)^2))`` (ppo2's clipped value
    loss; ``clipped=False``: ``0.5 mean((v - R)^2)``). v, old_v, ret (B,); clip: scalar."""
    vf1 = jnp.square(v - ret)
    if not clipped:
        return 0.5 * jnp.mean(vf1)
    v_clipped = old_v + jnp.clip(v - old_v, -clip, clip)
    return 0.5 * jnp.mean(jnp.maximum(vf1, jnp.square(v_clipped - ret)))


def log_prob(mean, log_std, action):
    """log N(action; mean, diag(exp(log_std)^2)), summed over the last (action) axis: (..., act) -> (...)."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * jnp.square(z) - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def entropy(log_std):
    """Entropy of the diagonal Gaussian with log-stds ``log_std`` (act,), nats: sum(log_std + 0.5 log(2 pi e))."""
    return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))


__all__ = ["ADV_EPS", "gae", "normalize_advantages", "policy_loss", "value_loss", "log_prob", "entropy"]
