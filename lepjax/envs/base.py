"""The environment protocol every lepjax agent accepts (gymnax-style, pure functions).

An environment is any object with
  ``observation_size: int``, ``action_size: int``, ``episode_length: int`` (control steps),
  ``sample_params(key) -> EnvParams``                        one task instance (vmap for many),
  ``reset(key, params) -> (obs, state)``                     obs: (observation_size,) float32,
  ``step(key, state, action, params) -> (obs, state, reward, done, info)``
      action: (action_size,) in [-1, 1]; reward: float32 scalar; done: bool (terminated or truncated);
      info: dict with at least ``terminated`` and ``truncated`` (bool scalars).
State and params are pytrees; every function is single-example and traceable (jit / vmap / scan).
Optional: ``episode_length_of(params) -> int32 array``, where instances truncate at lengths of their
own (the multi-task KUKA env: ``episode_length`` is then the longest); ``lepjax.envs.episode_length_of``
falls back to ``episode_length``.
"""
from typing import Any, Protocol, runtime_checkable

import jax
import numpy as np

from lepjax.validation import concrete  # noqa: F401  (re-exported)


@runtime_checkable
class Environment(Protocol):
    observation_size: int
    action_size: int
    episode_length: int

    def sample_params(self, key: jax.Array) -> Any: ...

    def reset(self, key: jax.Array, params: Any) -> tuple[jax.Array, Any]: ...

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any) -> tuple: ...


def check_action(action, action_size: int, env_name: str) -> None:
    """Raise a clear error for an action of the wrong shape (always) or non-finite values (when concrete)."""
    shape = getattr(action, "shape", None)
    if shape != (action_size,):
        raise ValueError(
            f"{env_name}: action must have shape ({action_size},) for one environment "
            f"(vmap for batches), got shape {shape}"
        )
    value = concrete(action)
    if value is not None and not np.all(np.isfinite(value)):
        raise ValueError(f"{env_name}: action contains non-finite values: {value}")
