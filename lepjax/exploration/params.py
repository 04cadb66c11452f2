"""Helpers for the params of exploration processes: the shared default noise scale, stacking lanes,
and building / checking params from one table of ranges per process (the checks: ``lepjax.validation``).
"""
import jax
import jax.numpy as jnp

from lepjax.validation import check_range

DEFAULT_SIGMA = 0.2
"""Default noise scale of the action-noise processes (Gaussian, OU, colored), in action units (actions
lie in [-1, 1]). Source: Lillicrap et al. 2016, Sec. 7 (OU with sigma = 0.2), which is also Baselines'
DDPG level "normal_0.2" / "ou_0.2". Experiments sweep sigma (SPEC.md section 6)."""


def stack_params(params_list):
    """Stack same-structure params (or states) along a new leading axis, one entry per vmap lane."""
    if len(params_list) == 0:
        raise ValueError("stack_params needs at least one params pytree, got an empty sequence")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params_list)


def as_param(name: str, value, **bounds) -> jax.Array:
    """``value`` as a float32 array, 0-D or 1-D (per action), after ``validation.check_range(None, name,
    value, **bounds)`` (bounds: low, high, low_open, high_open)."""
    arr = jnp.asarray(value, dtype=jnp.float32)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D per-action array, got shape {arr.shape}")
    check_range(None, name, arr, **bounds)
    return arr


def check_param_shape(process: str, params, action_size: int) -> None:
    """ValueError unless every leaf of ``params`` has shape () or (action_size,) (per lane)."""
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        shape = jnp.shape(leaf)
        if shape not in ((), (action_size,)):
            raise ValueError(
                f"{process}: param {jax.tree_util.keystr(path)} must have shape () or "
                f"({action_size},) per lane (vmap for batches), got shape {shape}"
            )


def build_params(cls, process: str, bounds: dict, **values):
    """``cls(field=as_param(...), ...)`` for every field of ``bounds`` ({field: as_param bounds}),
    named "<process> <field>" in errors."""
    return cls(**{f: as_param(f"{process} {f}", values[f], **b) for f, b in bounds.items()})


def check_params(process: str, params, action_size: int, bounds: dict) -> None:
    """ValueError for a leaf of a bad shape (``check_param_shape``) or a (concrete) field outside its
    ``bounds`` (as in ``build_params``)."""
    check_param_shape(process, params, action_size)
    for f, b in bounds.items():
        as_param(f"{process} {f}", getattr(params, f), **b)


__all__ = ["DEFAULT_SIGMA", "stack_params", "as_param", "check_param_shape", "build_params", "check_params"]
