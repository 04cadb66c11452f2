"""Noise-free evaluation episodes (Baselines' ``eval_env`` with ``apply_noise=False``).

``evaluate(env, policy, key, env_params, n_episodes)`` runs ``n_episodes`` full episodes of
``env.episode_length`` steps on a separate copy of the environment (it never touches a training
env state), acting with the deterministic ``policy(obs) -> action`` (clipped to [-1, 1], the
protocol's range), and returns the mean undiscounted return. Rewards after the episode's end are not
counted (``lepjax.envs.rollout``'s ``alive`` mask): after a termination, and after truncation at the
instance's own length, which in the multi-task KUKA env (``envs.make("kuka")``, static length 500)
is shorter for reach / force instances (300). Normalise per lane with ``envs.episode_length_of(env,
params)``. Pure and single-lane: jit / vmap it.
"""
import jax
import jax.numpy as jnp

from lepjax.envs.rollout import rollout
from lepjax.validation import positive_int


def episode_returns(env, policy, key, env_params, n_episodes: int) -> jax.Array:
    """(n_episodes,) float32 returns of noise-free episodes (episode i uses ``split(key, n)[i]``)."""
    n = positive_int("evaluate", "n_episodes", n_episodes)

    def pol(ps, obs, env_state, params, t):
        return jnp.clip(policy(obs), -1.0, 1.0), ps

    def one(k):
        return jnp.sum(rollout(env, pol, k, env_params)["reward"])

    return jax.vmap(one)(jax.random.split(key, n))


def evaluate(env, policy, key, env_params, n_episodes: int) -> jax.Array:
    """Mean return, () float32, over ``n_episodes`` noise-free episodes (see module docstring)."""
    return jnp.mean(episode_returns(env, policy, key, env_params, n_episodes))


__all__ = ["evaluate", "episode_returns"]
