"""Gradient clipping, L2 regularisation and learning-rate schedules."""
import jax
import jax.numpy as jnp

from lepjax.optim.base import GradientTransformation, global_norm
from lepjax.validation import positive_int, scalar_param

NO_DECAY_NAMES = ("b", "bias", "ln_scale", "ln_bias")
"""Leaf names ``is_weight`` never regularises: biases and LayerNorm params (Baselines DDPG regularises
only kernels, ``'kernel' in var.name``)."""


def clip_by_global_norm(max_norm) -> GradientTransformation:
    """Scale all updates by ``max_norm / max(global_norm, max_norm)`` (as ``tf.clip_by_global_norm``;
    Baselines ppo2 uses max_norm 0.5). State: ``()``."""
    scalar_param("clip_by_global_norm", "max_norm", max_norm, positive=True)

    def update(updates, state, params=None):
        norm = global_norm(updates)
        factor = max_norm / jnp.maximum(norm, max_norm)
        return jax.tree_util.tree_map(lambda u: (u * factor).astype(u.dtype), updates), state

    return GradientTransformation(lambda params: (), update)


def _plain_key(k):
    for attr in ("key", "idx", "name"):
        if hasattr(k, attr):
            return getattr(k, attr)
    return str(k)


def is_weight(path: tuple, leaf) -> bool:
    """Default ``add_l2`` predicate: a leaf of >= 2 dims whose name (last path entry) is not in
    ``NO_DECAY_NAMES``. ``path``: the leaf's keys, e.g. ``(0, "w")`` for ``params[0]["w"]``."""
    return jnp.ndim(leaf) >= 2 and not (path and path[-1] in NO_DECAY_NAMES)


def add_l2(coef, predicate=is_weight) -> GradientTransformation:
    """Add ``coef * params`` to the gradient of every leaf with ``predicate(path, leaf)`` true, i.e. the
    gradient of ``coef / 2 * sum(w^2)`` (Baselines DDPG critic: ``l2_regularizer(1e-2)`` on kernels).
    ``update`` needs ``params``; ``coef`` >= 0 (a scalar, traced allowed). State: ``()``.
    Baselines versions differ on whether the critic's output kernel is included; exclude it via
    ``predicate`` if needed."""
    scalar_param("add_l2", "coef", coef, positive=False)
    if not callable(predicate):
        raise ValueError(f"add_l2: predicate must be callable (path, leaf) -> bool, got {predicate!r}")

    def update(updates, state, params=None):
        if params is None:
            raise ValueError("add_l2: update needs params (call update(grads, state, params))")

        def add(path, g, p):
            if predicate(tuple(_plain_key(k) for k in path), p):
                return (g + coef * p).astype(g.dtype)
            return g

        return jax.tree_util.tree_map_with_path(add, updates, params), state

    return GradientTransformation(lambda params: (), update)


def linear_schedule(init_value, end_value, transition_steps: int):
    """Schedule ``count -> init + (end - init) * min(count / transition_steps, 1)`` (count clipped at 0).

    PPO (Baselines ppo2): ``linear_schedule(3e-4, 0.0, n_updates)`` evaluated at the update index
    (0-based) gives ``lr * (1 - update / n_updates)``; Adam's own count advances once per minibatch, so
    pass ``lambda c: sched(c // (n_epochs * n_minibatches))`` to ``adam`` to anneal per update.
    """
    steps = positive_int("linear_schedule", "transition_steps", transition_steps)
    scalar_param("linear_schedule", "init_value", init_value, positive=False)
    scalar_param("linear_schedule", "end_value", end_value, positive=False)

    def schedule(count):
        frac = jnp.clip(jnp.asarray(count, jnp.float32) / steps, 0.0, 1.0)
        return init_value + (end_value - init_value) * frac

    return schedule
