"""Every input check of lepjax, one implementation each. A check raises ValueError naming the caller
(``who``, left out of the message when None), the argument and the bad value; checks of array
contents skip traced values (validate before jit), shape checks apply to traced values too.
"""
import dataclasses
import functools
import inspect
import math
import numbers
import operator
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np


def concrete(x):
    """``x`` as a numpy array when it is a concrete value, None when it is traced (jit / vmap / grad)."""
    if isinstance(x, jax.core.Tracer):
        return None
    try:
        return np.asarray(x)
    except Exception:  # abstract values of any kind
        return None


def _prefix(who) -> str:
    return f"{who}: " if who else ""


# --------------------------------------------------------------------------- numbers

def integer(who, name: str, value, *, low: int = 1, allow=()) -> int:
    """``value`` as a Python int >= ``low`` (or one of ``allow``, e.g. (-1,) for "never"); bools are refused."""
    extra = f" (or one of {list(allow)})" if allow else ""
    msg = f"{_prefix(who)}{name} must be {'a positive int' if low == 1 else f'an int >= {low}'}{extra}, got "
    if isinstance(value, bool):
        raise ValueError(msg + repr(value))
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(msg + repr(value)) from None
    if v < low and v not in allow:
        raise ValueError(msg + str(v))
    return v


def positive_int(who, name: str, value, *, allow=()) -> int:
    """``integer(who, name, value, low=1, allow=allow)``: "<who>: <name> must be a positive int"."""
    return integer(who, name, value, low=1, allow=allow)


def positive_ints(who, name: str, value, *, min_len: int = 1) -> tuple:
    """``value`` (a sequence of at least ``min_len`` positive ints: layer widths, a shape) as a tuple of ints."""
    msg = f"{_prefix(who)}{name} must be a sequence of >= {min_len} positive ints, got {value!r}"
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(msg) from None
    if len(items) < min_len:
        raise ValueError(msg)
    try:
        return tuple(positive_int(who, name, v) for v in items)
    except ValueError:
        raise ValueError(msg) from None


def hidden_sizes(who, value) -> tuple:
    """Hidden-layer widths (at least one) as a tuple of ints."""
    return positive_ints(who, "hidden", value)


def positive_float(who, name: str, value, *, allow_zero=False) -> float:
    """``value`` (a finite Python or numpy real, not a bool) as a float > 0 (>= 0 with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{_prefix(who)}{name} must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ValueError(f"{_prefix(who)}{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def check_range(who, name: str, value, low=None, high=None, *, low_open=False, high_open=False) -> None:
    """ValueError if a concrete ``value`` (any shape) is not real, not finite or outside the bounds
    (None: unbounded; ``*_open``: strict). With both bounds the message reads "must lie in [low, high]"."""
    v = concrete(value)
    if v is None:
        return
    head = f"{_prefix(who)}{name} must"
    if not np.issubdtype(v.dtype, np.number) or np.issubdtype(v.dtype, np.complexfloating):
        raise ValueError(f"{head} be a real number, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{head} be finite, got {v}")
    below = low is not None and (np.any(v <= low) if low_open else np.any(v < low))
    above = high is not None and (np.any(v >= high) if high_open else np.any(v > high))
    if not (below or above):
        return
    if low is not None and high is not None:
        raise ValueError(f"{head} lie in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}, got {v}")
    if below:
        raise ValueError(f"{head} be {'>' if low_open else '>='} {low}, got {v}")
    raise ValueError(f"{head} be {'<' if high_open else '<='} {high}, got {v}")


def scalar(who, name: str, value) -> None:
    """ValueError unless ``value`` is 0-D (one value per lane; traced values too)."""
    if jnp.ndim(value) != 0:
        raise ValueError(f"{_prefix(who)}{name} must be a scalar per lane (vmap / stack_params for lanes), "
                         f"got shape {jnp.shape(value)}")


def scalar_param(who, name: str, value, *, positive: bool) -> None:
    """A 0-D hyperparameter that is >= 0 (> 0 if ``positive``) and finite (contents when concrete)."""
    scalar(who, name, value)
    check_range(who, name, value, 0.0, low_open=positive)


# --------------------------------------------------------------------------- environments

ENV_ATTRS = ("observation_size", "action_size", "episode_length")
ENV_METHODS = ("reset", "step")


def check_env(env, who: str) -> None:
    """ValueError unless ``env`` follows the ``lepjax.envs.base`` protocol (sizes + reset/step)."""
    for name in ENV_ATTRS:
        value = getattr(env, name, None)
        try:
            positive_int(who, name, value)
        except ValueError:
            raise ValueError(
                f"{who}: the environment must have a positive int attribute {name!r} (lepjax.envs protocol), "
                f"got {value!r} on {env!r}"
            ) from None
    for name in ENV_METHODS:
        if not callable(getattr(env, name, None)):
            raise ValueError(f"{who}: the environment must have a method {name!r} (lepjax.envs protocol): {env!r}")


# --------------------------------------------------------------------------- names and fields

def one_of(who, what: str, value, valid) -> None:
    """ValueError "unknown <what> <value>; valid: [...]" unless ``value`` is in ``valid``."""
    if value not in valid:
        raise ValueError(f"{_prefix(who)}unknown {what} {value!r}; valid: {list(valid)}")


def known_keys(who, what: str, given, valid) -> None:
    """ValueError "unknown <what>(s) [...]; valid: [...]" for keys of ``given`` not in ``valid``
    (listed in ``valid``'s order: pass it sorted where the order means nothing)."""
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise ValueError(f"{_prefix(who)}unknown {what}(s) {unknown}; valid: {list(valid)}")


def keyword_checked(owner: str, fn: Callable) -> Callable:
    """``fn`` taking keyword arguments only; an unknown keyword is a ValueError listing the valid ones."""
    valid = list(inspect.signature(fn).parameters)

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        if args:
            raise ValueError(f"{owner}: pass arguments by keyword ({valid}), got positional {args}")
        known_keys(owner, "argument", kwargs, valid)
        return fn(**kwargs)

    return wrapped


def positive_fields(who, config, ints=(), floats=()) -> None:
    """Check and normalise fields of a frozen dataclass in place (from its ``__post_init__``): ``ints``
    to Python ints >= 1, ``floats`` to finite floats > 0."""
    for name in ints:
        object.__setattr__(config, name, positive_int(who, name, getattr(config, name)))
    for name in floats:
        object.__setattr__(config, name, positive_float(who, name, getattr(config, name)))


def dataclass_from_preset(cls, who, presets: dict, preset: str, overrides: dict, *, what="config field"):
    """``cls(preset=preset, **{**presets[preset], **overrides})`` after checking the preset name and
    the override names (``cls``'s fields other than ``preset``; ``what`` they are called in errors)."""
    one_of(who, "preset", preset, tuple(presets))
    valid = sorted({f.name for f in dataclasses.fields(cls)} - {"preset"})
    known_keys(who, what, overrides, valid)
    return cls(preset=preset, **{**presets[preset], **overrides})


__all__ = ["concrete", "integer", "positive_int", "positive_ints", "hidden_sizes", "positive_float", "check_range", "scalar",
           "scalar_param", "ENV_ATTRS", "check_env", "one_of", "known_keys", "keyword_checked", "positive_fields", "dataclass_from_preset"]
