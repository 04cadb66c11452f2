"""Adam (Kingma & Ba 2015) as a ``GradientTransformation`` with explicit state."""
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from lepjax.optim.base import GradientTransformation
from lepjax.validation import check_range, scalar, scalar_param

ADAM_B1 = 0.9
"""First-moment decay (Kingma & Ba 2015, Algorithm 1)."""
ADAM_B2 = 0.999
"""Second-moment decay (Kingma & Ba 2015, Algorithm 1)."""
ADAM_EPS = 1e-8
"""Denominator epsilon (Kingma & Ba 2015, Algorithm 1); Baselines ppo2 uses 1e-5."""


class AdamState(NamedTuple):
    """count: int32 scalar, updates applied so far; mu, nu: first / second moments, params' structure."""

    count: jax.Array
    mu: Any
    nu: Any


def adam(learning_rate, b1=ADAM_B1, b2=ADAM_B2, eps=ADAM_EPS, *, eps_hat=False) -> GradientTransformation:
    """Adam. With t = count + 1 and g the incoming gradient::

        mu = b1 mu + (1 - b1) g;   nu = b2 nu + (1 - b2) g^2
        update = -lr * mu_hat / (sqrt(nu_hat) + eps),   mu_hat = mu / (1 - b1^t), nu_hat = nu / (1 - b2^t)

    (the optax ``adam`` / PyTorch convention). ``eps_hat=True`` instead adds eps to the uncorrected
    sqrt(nu): ``-lr sqrt(1 - b2^t) / (1 - b1^t) * mu / (sqrt(nu) + eps)`` (Kingma & Ba 2015, end of
    Sec. 2), as TF1 ``AdamOptimizer`` and Baselines ``MpiAdam`` do.

    learning_rate: a float >= 0, a scalar jax array (may be traced, e.g. one value per vmapped lane),
    or a schedule ``count -> lr`` evaluated at the count *before* this update (0 on the first one).
    """
    if callable(learning_rate):
        schedule = learning_rate
    else:
        scalar_param("adam", "learning_rate", learning_rate, positive=False)
        schedule = None
    scalar_param("adam", "eps", eps, positive=True)
    for name, b in (("b1", b1), ("b2", b2)):
        scalar("adam", name, b)
        check_range("adam", name, b, 0.0, 1.0, high_open=True)

    def init(params):
        zeros = lambda p: jnp.zeros_like(p)  # noqa: E731
        return AdamState(jnp.zeros((), jnp.int32), jax.tree_util.tree_map(zeros, params),
                         jax.tree_util.tree_map(zeros, params))

    def update(grads, state, params=None):
        lr = learning_rate if schedule is None else schedule(state.count)
        count = state.count + 1
        mu = jax.tree_util.tree_map(lambda m, g: b1 * m + (1 - b1) * g, state.mu, grads)
        nu = jax.tree_util.tree_map(lambda v, g: b2 * v + (1 - b2) * jnp.square(g), state.nu, grads)
        t = count.astype(jnp.float32)
        bc1 = 1 - jnp.power(b1, t)
        bc2 = 1 - jnp.power(b2, t)
        if eps_hat:
            step_size = lr * jnp.sqrt(bc2) / bc1
            step = lambda m, v: step_size * m / (jnp.sqrt(v) + eps)  # noqa: E731
        else:
            step = lambda m, v: lr * (m / bc1) / (jnp.sqrt(v / bc2) + eps)  # noqa: E731
        updates = jax.tree_util.tree_map(lambda g, m, v: (-step(m, v)).astype(g.dtype), grads, mu, nu)
        return updates, AdamState(count, mu, nu)

    return GradientTransformation(init, update)
