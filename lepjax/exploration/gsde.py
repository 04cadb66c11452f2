"""Generalized State-Dependent Exploration for DDPG (Raffin, Kober & Stulp 2022, "Smooth Exploration
for Robotic Reinforcement Learning", CoRL 2021 / PMLR 164).

noise_t = phi(s_t) @ theta_eps, with phi(s) a feature vector (feature_size,) and the exploration matrix
theta_eps (feature_size, action_size) ~ N(0, sigma^2) entrywise, drawn at every reset and, when
``sde_sample_freq`` > 0, again at every step t > 0 with t % sde_sample_freq == 0 (-1: only at reset;
Stable-Baselines3's convention). For a fixed matrix the noise is linear in phi, so it varies smoothly
along a trajectory. Raffin et al. use the policy's last hidden layer as phi; here phi is ``obs`` itself,
or ``feature_fn(obs)``. Its per-dimension std is sigma * ||phi(s)||: feed normalised observations (the
DDPG agent's running normalisation, clipped to +-5) so that sigma keeps its meaning across tasks.
sigma is fixed here, not learned as in SAC/PPO with gSDE.
"""
import math

import jax
import jax.numpy as jnp

from lepjax.exploration import params as P
from lepjax.exploration.base import NoiseProcess
from lepjax.pytree import pytree_dataclass
from lepjax.validation import keyword_checked, positive_int

# Stable-Baselines3 SAC Actor default log_std_init = -3, i.e. sigma = exp(-3) ~ 0.05 per matrix entry.
GSDE_SIGMA = math.exp(-3.0)
# Stable-Baselines3 default sde_sample_freq = -1: draw the matrix only at the start (here: episode).
SDE_SAMPLE_FREQ = -1
FIELDS = {"sigma": (GSDE_SIGMA, dict(low=0.0))}  # field: (default, bounds)


@pytree_dataclass
class GSDEParams:
    """sigma: () or (action_size,) float32 (>= 0), std of the exploration-matrix entries
    (per action column), action units per feature unit."""

    sigma: jax.Array


@pytree_dataclass
class GSDEState:
    """matrix: (feature_size, action_size) float32, the current exploration matrix theta_eps."""

    matrix: jax.Array


make_params, check_params = P.param_functions(GSDEParams, "gsde", FIELDS)


def make_gsde(action_size: int, feature_size: int, sde_sample_freq: int = SDE_SAMPLE_FREQ, feature_fn=None):
    """gSDE with features ``feature_fn(obs)`` (default: ``obs``) of static size ``feature_size``.

    feature_fn: None or a traceable function obs -> (feature_size,) (captured statically).
    """
    action_size = positive_int(None, "action_size", action_size)
    feature_size = positive_int(None, "gsde feature_size", feature_size)
    sde_sample_freq = positive_int(None, "gsde sde_sample_freq", sde_sample_freq, allow=(-1,))
    if feature_fn is not None and not callable(feature_fn):
        raise ValueError(f"gsde feature_fn must be None or callable, got {feature_fn!r}")

    def draw(key, params: GSDEParams) -> jax.Array:
        eps = jax.random.normal(key, (feature_size, action_size), jnp.float32)
        return params.sigma * eps

    def features(obs) -> jax.Array:
        phi = jnp.asarray(obs if feature_fn is None else feature_fn(obs), jnp.float32)
        if jnp.shape(phi) != (feature_size,):
            source = "obs" if feature_fn is None else "feature_fn(obs)"
            raise ValueError(
                f"gsde: {source} must have shape ({feature_size},) for one step (vmap for batches), "
                f"got shape {jnp.shape(phi)}"
            )
        return phi

    def init(key, params: GSDEParams) -> GSDEState:
        check_params(params, action_size)
        return GSDEState(matrix=draw(key, params))

    def reset(key, state: GSDEState, params: GSDEParams) -> GSDEState:
        return GSDEState(matrix=draw(key, params))

    def sample(key, state: GSDEState, obs, t, params: GSDEParams):
        matrix = state.matrix
        if sde_sample_freq > 0:
            t = jnp.asarray(t)
            resample = (t > 0) & (t % sde_sample_freq == 0)
            matrix = jnp.where(resample, draw(key, params), matrix)
        return features(obs) @ matrix, GSDEState(matrix=matrix)

    return NoiseProcess("gsde", action_size, keyword_checked("gsde", make_params), init, reset, sample)
