"""Input checks shared across lepjax: they name the bad value and skip traced values."""
import operator

import jax
import numpy as np


def concrete(x):
    """``x`` as a numpy array when it is a concrete value, None when it is traced (jit / vmap / grad)."""
    if isinstance(x, jax.core.Tracer):
        return None
    try:
        return np.asarray(x)
    except Exception:  # abstract values of any kind
        return None


def positive_int(who: str, name: str, value) -> int:
    """``value`` as a Python int >= 1; ValueError "<who>: <name> must be a positive int" otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"{who}: {name} must be a positive int, got {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(f"{who}: {name} must be a positive int, got {value!r}") from None
    if v < 1:
        raise ValueError(f"{who}: {name} must be a positive int, got {v}")
    return v
