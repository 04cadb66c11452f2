"""A frozen dataclass that is a JAX pytree (all fields are children unless marked static)."""
import dataclasses
import math

import jax
import jax.numpy as jnp


def pytree_dataclass(cls=None, *, static=()):
    """Decorator: frozen dataclass registered with ``jax.tree_util``; names in ``static`` are metadata."""

    def wrap(c):
        c = dataclasses.dataclass(frozen=True)(c)
        names = [f.name for f in dataclasses.fields(c)]
        data = [n for n in names if n not in static]
        jax.tree_util.register_dataclass(c, data_fields=data, meta_fields=list(static))
        c.replace = lambda self, **kw: dataclasses.replace(self, **kw)
        return c

    return wrap if cls is None else wrap(cls)


def tree_bytes(tree) -> int:
    """Bytes of all leaves of ``tree`` (arrays or ``jax.ShapeDtypeStruct``s, e.g. from ``jax.eval_shape``;
    a typed PRNG key counts its key data)."""
    return int(sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(tree)))


def varying_with(tree, key):
    """``tree`` with every array leaf marked as depending on ``key`` (a typed PRNG key), at no cost:
    ``select(k >= 0, x, x)`` with k the key's unsigned data, which XLA folds away. Under ``vmap`` the
    leaves are then batched wherever the key is, so a ``lax.scan`` whose carry starts from ``tree``
    (constants such as a reset's zero velocities, which only the first step makes batched) is batched
    in one pass of jax's scan batching rule instead of one more pass, each re-batching the whole
    body and the scans nested in it, per carry that turns batched. The values are unchanged."""
    always = jax.random.key_data(key).reshape(-1)[0] >= 0  # uint32: always True

    def mark(x):  # (lax.select, not jnp.where, which returns an empty array as it is)
        return jax.lax.select(jnp.broadcast_to(always, jnp.shape(x)), x, x) if isinstance(x, jax.Array) else x

    return jax.tree.map(mark, tree)
