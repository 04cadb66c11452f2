"""The action-noise interface shared by every exploration process, plus validation helpers.

A process is a :class:`NoiseProcess`: a name, the static ``action_size`` and four pure functions

  ``make_params(**overrides) -> params``   hyperparameters as a pytree of float32 arrays (validated),
  ``init(key, params) -> state``           a fresh state (as after ``reset``),
  ``reset(key, state, params) -> state``   called at every episode start,
  ``sample(key, state, obs, t, params) -> (noise, state)``
      obs: (observation_size,) current observation (ignored by most processes); t: int32 scalar, the
      step within the episode (0 right after ``reset``); noise: (action_size,) float32, to be added to
      the actor's action before clipping to [-1, 1] (Baselines DDPG).

Hyperparameters (sigma, theta, beta, ...) are never closed over: they are the ``params`` argument, so
``jax.vmap`` over stacked params (see :func:`stack_params`) runs lanes with different values in one
program. Everything that fixes array shapes (``action_size``, episode length, feature size, resample
period) is static and given to the factory (``lepjax.exploration.make_noise``).

The layout follows the environment protocol (``lepjax.envs.base``: params last). A learned,
observation-conditioned process fits unchanged: LEP's params are the LSTM weights, its state the
LSTM carry; ``sample`` clears the carry when ``t % h == 0``, steps the LSTM on ``obs`` and draws from
the Gaussian head.
"""
import functools
import inspect
import operator
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.envs.base import concrete
from lepjax.pytree import pytree_dataclass

# Default noise scale of the action-noise processes (Gaussian, OU, colored), in action units
# (actions lie in [-1, 1]). Source: Lillicrap et al. 2016, Sec. 7 (OU with sigma = 0.2), which is also
# Baselines' DDPG level "normal_0.2" / "ou_0.2". Experiments sweep sigma (SPEC.md section 6).
DEFAULT_SIGMA = 0.2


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


def stack_params(params_list):
    """Stack same-structure params (or states) along a new leading axis, one entry per vmap lane."""
    if len(params_list) == 0:
        raise ValueError("stack_params needs at least one params pytree, got an empty sequence")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params_list)


def keyword_checked(owner: str, fn: Callable) -> Callable:
    """``fn`` taking keyword arguments only; an unknown keyword is a ValueError listing the valid ones."""
    valid = list(inspect.signature(fn).parameters)

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        if args:
            raise ValueError(f"{owner}: pass arguments by keyword ({valid}), got positional {args}")
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise ValueError(f"{owner}: unknown argument(s) {unknown}; valid: {valid}")
        return fn(**kwargs)

    return wrapped


def check_positive_int(name: str, value, *, allow=()) -> int:
    """``value`` as a Python int >= 1 (or one of ``allow``); ValueError naming it otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a positive int, got the bool {value!r}")
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be a positive int, got {value!r}") from None
    if as_int < 1 and as_int not in allow:
        extra = f" (or one of {list(allow)})" if allow else ""
        raise ValueError(f"{name} must be a positive int{extra}, got {as_int}")
    return as_int


def as_param(name: str, value, *, low=None, low_open=False, high=None, high_open=False) -> jax.Array:
    """``value`` as a float32 array, after :func:`check_range` (0-D or 1-D)."""
    arr = jnp.asarray(value, dtype=jnp.float32)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D per-action array, got shape {arr.shape}")
    check_range(name, arr, low=low, low_open=low_open, high=high, high_open=high_open)
    return arr


def check_range(name: str, value, *, low=None, low_open=False, high=None, high_open=False) -> None:
    """ValueError if a concrete ``value`` is non-finite or outside [low, high] (open ends if asked).

    Traced values (inside jit / vmap) are not checked: validate params before entering jit.
    """
    v = concrete(value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v}")
    if low is not None and (np.any(v <= low) if low_open else np.any(v < low)):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {v}")
    if high is not None and (np.any(v >= high) if high_open else np.any(v > high)):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high}, got {v}")


def check_param_shape(process: str, params, action_size: int) -> None:
    """ValueError unless every leaf of ``params`` has shape () or (action_size,) (per lane)."""
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        shape = jnp.shape(leaf)
        if shape not in ((), (action_size,)):
            raise ValueError(
                f"{process}: param {jax.tree_util.keystr(path)} must have shape () or "
                f"({action_size},) per lane (vmap for batches), got shape {shape}"
            )


def make_no_params() -> NoParams:
    """Params of the "none" process (empty)."""
    return NoParams()


def make_none(action_size: int) -> NoiseProcess:
    """The zero process (noise-free actions; also the action noise of parameter-space noise)."""
    action_size = check_positive_int("action_size", action_size)

    def init(key, params):
        return NoState()

    def reset(key, state, params):
        return state

    def sample(key, state, obs, t, params):
        return jnp.zeros((action_size,), jnp.float32), state

    return NoiseProcess("none", action_size, keyword_checked("none", make_no_params), init, reset, sample)
