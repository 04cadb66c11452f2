"""The ``GradientTransformation`` interface (optax-like, no optax) and tree helpers.

A transformation is a pair of pure functions: ``init(params) -> state`` and
``update(updates, state, params=None) -> (updates, new_state)``; states are pytrees, returned explicitly.
"""
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp


class GradientTransformation(NamedTuple):
    """``init(params) -> state``; ``update(updates, state, params=None) -> (updates, new_state)``."""

    init: Callable[[Any], Any]
    update: Callable[..., tuple]


def global_norm(tree) -> jax.Array:
    """sqrt of the sum of squares of every element of every leaf; a float32 (or wider) scalar."""
    leaves = jax.tree_util.tree_leaves(tree)
    if not leaves:
        return jnp.zeros((), jnp.float32)
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in leaves))


def apply_updates(params, updates):
    """``params + updates`` leaf by leaf, each result cast to its parameter's dtype."""
    return jax.tree_util.tree_map(lambda p, u: (p + u).astype(jnp.asarray(p).dtype), params, updates)


def chain(*transforms: GradientTransformation) -> GradientTransformation:
    """Apply ``transforms`` in order; the state is the tuple of their states."""
    for i, t in enumerate(transforms):
        if not (callable(getattr(t, "init", None)) and callable(getattr(t, "update", None))):
            raise ValueError(f"chain: argument {i} is not a GradientTransformation, got {t!r}")

    def init(params):
        return tuple(t.init(params) for t in transforms)

    def update(updates, state, params=None):
        if not isinstance(state, tuple) or len(state) != len(transforms):
            raise ValueError(f"chain: state must be a tuple of {len(transforms)} states, got {type(state).__name__}")
        new_state = []
        for t, s in zip(transforms, state):
            updates, s = t.update(updates, s, params)
            new_state.append(s)
        return updates, tuple(new_state)

    return GradientTransformation(init, update)
