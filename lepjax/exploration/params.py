"""Helpers for the params of exploration processes: the shared default noise scale, stacking lanes,
and a process' ``make_params`` / ``check_params`` from one table of defaults and bounds (the checks
themselves: ``lepjax.validation``).
"""
import inspect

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


def param_functions(cls, process: str, fields: dict, *, extra_check=None):
    """``(make_params, check_params)`` of a process whose params ``cls`` hold the float32 arrays of
    ``fields`` ({field: (default, bounds)}, bounds as for ``as_param``; errors name "<process> <field>").

    ``make_params(**values)`` (signature: the fields with their defaults) builds validated params;
    ``check_params(params, action_size)`` checks a params pytree's shapes (``check_param_shape``) and
    (concrete) values; ``extra_check(params)``, if given, runs at the end of both."""
    sig = inspect.Signature([inspect.Parameter(f, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=d)
                             for f, (d, _) in fields.items()])

    def make_params(*args, **kwargs):
        values = sig.bind(*args, **kwargs)
        values.apply_defaults()
        params = cls(**{f: as_param(f"{process} {f}", values.arguments[f], **b) for f, (_, b) in fields.items()})
        if extra_check is not None:
            extra_check(params)
        return params

    def check_params(params, action_size: int) -> None:
        check_param_shape(process, params, action_size)
        for f, (_, b) in fields.items():
            as_param(f"{process} {f}", getattr(params, f), **b)
        if extra_check is not None:
            extra_check(params)

    make_params.__signature__ = sig
    make_params.__doc__ = f"Validated {process} params ({cls.__name__}, float32 arrays)."
    return make_params, check_params


__all__ = ["DEFAULT_SIGMA", "stack_params", "as_param", "check_param_shape", "param_functions"]
