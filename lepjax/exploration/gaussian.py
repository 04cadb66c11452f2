"""Gaussian action noise: i.i.d. N(0, sigma^2) per step and action dimension.

Baselines' ``NormalActionNoise`` (baselines/ddpg/noise.py) with mean 0.
"""
import jax
import jax.numpy as jnp

from lepjax.exploration import params as P
from lepjax.exploration.base import NoiseProcess, NoState
from lepjax.exploration.params import DEFAULT_SIGMA
from lepjax.pytree import pytree_dataclass
from lepjax.validation import keyword_checked, positive_int

FIELDS = {"sigma": (DEFAULT_SIGMA, dict(low=0.0))}  # field: (default, bounds)


@pytree_dataclass
class GaussianParams:
    """sigma: () or (action_size,) float32, standard deviation in action units (>= 0)."""

    sigma: jax.Array


make_params, check_params = P.param_functions(GaussianParams, "gaussian", FIELDS)


def make_gaussian(action_size: int) -> NoiseProcess:
    """The Gaussian process for ``action_size``-dimensional actions."""
    action_size = positive_int(None, "action_size", action_size)

    def init(key, params: GaussianParams) -> NoState:
        check_params(params, action_size)
        return NoState()

    def reset(key, state: NoState, params: GaussianParams) -> NoState:
        return state

    def sample(key, state: NoState, obs, t, params: GaussianParams):
        eps = jax.random.normal(key, (action_size,), jnp.float32)
        return params.sigma * eps, state

    make = keyword_checked("gaussian", make_params)
    return NoiseProcess("gaussian", action_size, make, init, reset, sample)
