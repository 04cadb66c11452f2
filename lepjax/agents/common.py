"""Pieces shared by the agents: any protocol environment under ``AutoReset``, one protocol-level
environment step's flags, tree helpers, and TrainState checkpoints (``save_state`` / ``load_state``,
atomic ``.npz`` files). The input checks are ``lepjax.validation``'s (re-exported here).
"""
import re

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.agents.loop import eval_grid  # noqa: F401  (re-exported: it lived here)
from lepjax.envs.wrappers import AutoReset
from lepjax.io import save_npz
# re-exported: the checks lived here (lepjax.experiments.compare still calls common.positive_int)
from lepjax.validation import (  # noqa: F401
    ENV_ATTRS, check_env, check_range, hidden_sizes, positive_float, positive_int,
)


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
    save_npz(path, **state_to_arrays(state))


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
