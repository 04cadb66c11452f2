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


def flatten(inner: GradientTransformation) -> GradientTransformation:
    """``inner`` applied to every leaf at once, as one vector (optax's ``flatten``): the same updates
    element by element, computed by one element-wise pass instead of one per leaf, which removes kernels
    from a launch-bound gradient step (BENCHMARKS.md "Kernels per iteration"). ``inner`` must be
    element-wise, like ``adam`` (not ``add_l2`` with a per-leaf predicate). Its state holds flat vectors
    (float32 or the leaves' common dtype); updates come back in the leaves' shapes and dtypes."""
    if not (callable(getattr(inner, "init", None)) and callable(getattr(inner, "update", None))):
        raise ValueError(f"flatten: argument is not a GradientTransformation, got {inner!r}")

    def ravel(tree):
        leaves = jax.tree_util.tree_leaves(tree)
        return jnp.concatenate([jnp.ravel(x) for x in leaves]) if leaves else jnp.zeros((0,), jnp.float32)

    def unravel_like(flat, tree):
        leaves, treedef = jax.tree_util.tree_flatten(tree)
        out, start = [], 0
        for x in leaves:
            size = int(jnp.size(x))
            out.append(flat[start:start + size].reshape(jnp.shape(x)).astype(jnp.asarray(x).dtype))
            start += size
        return jax.tree_util.tree_unflatten(treedef, out)

    def init(params):
        return inner.init(ravel(params))

    def update(updates, state, params=None):
        flat, state = inner.update(ravel(updates), state, None if params is None else ravel(params))
        return unravel_like(flat, updates), state

    return GradientTransformation(init, update)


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
