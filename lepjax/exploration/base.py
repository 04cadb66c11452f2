"""The action-noise interface shared by every exploration process (interfaces only; helpers for
params are in ``lepjax.exploration.params``, the checks in ``lepjax.validation``).

A process is a :class:`NoiseProcess`: a name, the static ``action_size`` and four pure functions

  ``make_params(**overrides) -> params``   hyperparameters as a pytree of float32 arrays (validated),
  ``init(key, params) -> state``           a fresh state (as after ``reset``),
  ``reset(key, state, params) -> state``   called at every episode start,
  ``sample(key, state, obs, t, params) -> (noise, state)``
      obs: (observation_size,) current observation (ignored by most processes); t: int32 scalar, the
      step within the episode (0 right after ``reset``); noise: (action_size,) float32, to be added to
      the actor's action before clipping to [-1, 1] (Baselines DDPG).

Hyperparameters (sigma, theta, beta, ...) are never closed over: they are the ``params`` argument, so
``jax.vmap`` over stacked params (``lepjax.exploration.stack_params``) runs lanes with different values
in one program. Everything that fixes array shapes (``action_size``, episode length, feature size,
resample period) is static and given to the factory (``lepjax.exploration.make_noise``).

The layout follows the environment protocol (``lepjax.envs.base``: params last). A learned,
observation-conditioned process fits unchanged: LEP's params are the LSTM weights, its state the
LSTM carry; ``sample`` clears the carry when ``t % h == 0``, steps the LSTM on ``obs`` and draws from
the Gaussian head.
"""
from typing import Any, Callable, NamedTuple

import jax

from lepjax.pytree import pytree_dataclass


class NoiseProcess(NamedTuple):
    """An exploration process: pure functions over explicit ``params`` and ``state`` pytrees."""

    name: str
    action_size: int
    make_params: Callable[..., Any]
    init: Callable[[jax.Array, Any], Any]
    reset: Callable[[jax.Array, Any, Any], Any]
    sample: Callable[[jax.Array, Any, jax.Array, jax.Array, Any], tuple[jax.Array, Any]]


@pytree_dataclass
class NoState:
    """State of a memoryless process (no fields)."""


@pytree_dataclass
class NoParams:
    """Params of a process without hyperparameters (no fields)."""
