"""Pieces shared by the agents: the environment-protocol check, config validation helpers, the
evaluation grid, one protocol-level environment step, and TrainState checkpoints (``save_state`` /
``load_state``, atomic ``.npz`` files).
"""
import re
import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.validation import concrete, positive_int  # noqa: F401  (positive_int re-exported)
from lepjax.envs.wrappers import AutoReset
from lepjax.io import atomic_writer

ENV_ATTRS = ("observation_size", "action_size", "episode_length")
ENV_METHODS = ("reset", "step")


def check_env(env, who: str) -> None:
    """ValueError unless ``env`` follows the ``lepjax.envs.base`` protocol (sizes + reset/step)."""
    for name in ENV_ATTRS:
        value = getattr(env, name, None)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(
                f"{who}: the environment must have a positive int attribute {name!r} (lepjax.envs protocol), "
                f"got {value!r} on {env!r}"
            )
    for name in ENV_METHODS:
        if not callable(getattr(env, name, None)):
            raise ValueError(f"{who}: the environment must have a method {name!r} (lepjax.envs protocol): {env!r}")


class _Named:
    """Delegating proxy that gives an environment the ``name`` attribute ``AutoReset`` reads (the
    protocol does not require one)."""

    def __init__(self, env):
        self._env = env
        self.name = type(env).__name__
        for attr in ENV_ATTRS:
            setattr(self, attr, getattr(env, attr))

    def __getattr__(self, attr):
        return getattr(self._env, attr)

    def reset(self, key, params):
        return self._env.reset(key, params)

    def step(self, key, state, action, params):
        return self._env.step(key, state, action, params)


def auto_reset(env):
    """``lepjax.envs.AutoReset(env)`` for any protocol environment (with or without a ``name``)."""
    return AutoReset(env if hasattr(env, "name") else _Named(env))


def env_flags(done, info):
    """(terminated, truncated) from a step's ``done`` and ``info``. An environment whose info lacks
    ``terminated`` is taken to terminate whenever ``done`` (no bootstrapping: the safe default)."""
    done = jnp.asarray(done, bool)
    if "terminated" in info:
        terminated = jnp.asarray(info["terminated"], bool)
    else:
        terminated = done
    if "truncated" in info:
        truncated = jnp.asarray(info["truncated"], bool) & ~terminated
    else:
        truncated = done & ~terminated
    return terminated, truncated


def positive_float(who: str, name: str, value, *, allow_zero=False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{who}: {name} must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ValueError(f"{who}: {name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def hidden_sizes(who: str, value) -> tuple:
    try:
        sizes = tuple(value)
    except TypeError:
        raise ValueError(f"{who}: hidden must be a sequence of positive ints, got {value!r}") from None
    if len(sizes) == 0:
        raise ValueError(f"{who}: hidden must hold at least one layer width, got {value!r}")
    return tuple(positive_int(who, "hidden width", s) for s in sizes)


def check_range(who: str, name: str, value, low, high, *, low_open=False) -> None:
    """ValueError if a concrete ``value`` is non-finite or outside [low, high] ((low, high] if low_open).
    Traced values pass (validate before jit)."""
    v = concrete(value)
    if v is None:
        return
    if not np.issubdtype(v.dtype, np.number) or not np.all(np.isfinite(v)):
        raise ValueError(f"{who}: {name} must be finite, got {value!r}")
    if np.any(v > high) or (np.any(v <= low) if low_open else np.any(v < low)):
        lo = "(" if low_open else "["
        raise ValueError(f"{who}: {name} must lie in {lo}{low}, {high}], got {v}")


def eval_grid(total_steps: int, eval_every: int) -> np.ndarray:
    """Env steps at which the evaluation curve is recorded: eval_every, 2 eval_every, ..., total_steps."""
    return np.arange(1, total_steps // eval_every + 1, dtype=np.int64) * eval_every


def tree_where(cond, a, b):
    """Leafwise ``where(cond, a, b)`` for two same-structure pytrees (cond a scalar bool)."""
    return jax.tree.map(lambda x, y: jnp.where(cond, x, y), a, b)


def soft_update(target, online, tau):
    """Polyak averaging ``(1 - tau) target + tau online`` (Lillicrap et al. 2016, Baselines ``tau``)."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


# --------------------------------------------------------------------------- checkpoints

def _is_key(leaf) -> bool:
    return hasattr(leaf, "dtype") and jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)


def state_to_arrays(state) -> dict:
    """The leaves of a TrainState (or any pytree) as a dict of numpy arrays ``leaf_00000, ...``
    (typed PRNG keys as their uint32 key data), plus ``__treedef__``, the structure as a string."""
    leaves, treedef = jax.tree_util.tree_flatten(state)
    out = {}
    for i, leaf in enumerate(leaves):
        if _is_key(leaf):
            leaf = jax.random.key_data(leaf)
        out[f"leaf_{i:05d}"] = np.asarray(leaf)
    out["__treedef__"] = np.asarray(treedef_string(treedef))
    return out


def treedef_string(treedef) -> str:
    """The structure as a string without object addresses (MJX data holds static numpy wrappers whose
    repr is ``<... object at 0x...>``: different in every process, the same structure)."""
    return re.sub(r" at 0x[0-9a-fA-F]+", "", str(treedef))


def save_state(path, state) -> None:
    """Write a TrainState (any pytree of arrays) to ``path`` (.npz) atomically; restore with ``load_state``.
    Streamed to the file: the host holds the state once, not also as an in-memory archive (a 300-lane
    DDPG state with 1e6-transition rings is about 48 GiB)."""
    with atomic_writer(path) as f:
        np.savez(f, **state_to_arrays(state))


def load_state(path, like):
    """The pytree saved at ``path``, with the structure of ``like`` (e.g. ``trainer.init(...)`` of the
    same config and environment; only its structure, shapes and dtypes are used). ValueError if the
    file does not match."""
    leaves, treedef = jax.tree_util.tree_flatten(like)
    with np.load(path, allow_pickle=False) as data:
        saved_def = str(data["__treedef__"]) if "__treedef__" in data else None
        n_saved = sum(1 for k in data.files if k.startswith("leaf_"))
        if n_saved != len(leaves):
            raise ValueError(f"load_state: {path} holds {n_saved} arrays, the template has {len(leaves)} leaves")
        if saved_def is not None and treedef_string(saved_def) != treedef_string(treedef):
            raise ValueError(f"load_state: the structure saved in {path} differs from the template's")
        out = []
        for i, ref in enumerate(leaves):
            arr = data[f"leaf_{i:05d}"]
            want = jax.random.key_data(ref) if _is_key(ref) else ref
            want_shape, want_dtype = np.shape(want), getattr(want, "dtype", np.asarray(want).dtype)
            if arr.shape != tuple(want_shape) or arr.dtype != want_dtype:
                raise ValueError(
                    f"load_state: leaf {i} of {path} has shape {arr.shape} dtype {arr.dtype}, "
                    f"the template wants {tuple(want_shape)} {want_dtype}"
                )
            leaf = jnp.asarray(arr)
            if _is_key(ref):
                leaf = jax.random.wrap_key_data(leaf, impl=jax.random.key_impl(ref))
            out.append(leaf)
    return jax.tree_util.tree_unflatten(treedef, out)


__all__ = ["auto_reset", "check_env", "env_flags", "eval_grid", "save_state", "load_state", "state_to_arrays",
           "soft_update", "tree_where"]
