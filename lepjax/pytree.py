"""A frozen dataclass that is a JAX pytree (all fields are children unless marked static)."""
import dataclasses
import math

import jax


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
