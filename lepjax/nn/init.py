"""Parameter initialisers: ``init(key, shape, dtype=jnp.float32, *, fan_in=None) -> Array``.

Weights use the (in, out) layout of ``mlp_apply`` (y = x @ w + b), so a weight's fan-in is
``shape[0]``. A bias has no fan-in of its own: initialisers that need one take ``fan_in=`` (``mlp_init``
passes ``fan_in=in_size`` to every bias initialiser); the others accept and ignore it.
"""
import math

import jax
import jax.numpy as jnp

from lepjax import linalg
from lepjax.validation import positive_float, positive_int, positive_ints

DDPG_FINAL_INIT_SCALE = 3e-3
"""Final-layer weights and biases of the DDPG actor and critic ~ U(-3e-3, 3e-3) (Lillicrap et al. 2015, Sec. 7)."""

PPO_HIDDEN_GAIN = math.sqrt(2.0)
"""Orthogonal gain of PPO hidden layers (OpenAI Baselines ppo2: ``common/models.py`` mlp, ``init_scale=np.sqrt(2)``)."""

PPO_POLICY_GAIN = 0.01
"""Orthogonal gain of the PPO policy-mean layer (OpenAI Baselines ppo2: ``pdfromlatent(latent, init_scale=0.01)``)."""

PPO_VALUE_GAIN = 1.0
"""Orthogonal gain of the PPO value layer (OpenAI Baselines ppo2: ``fc(vf_latent, 'vf', 1)``, default
``init_scale=1.0``)."""


def _fan_in(shape, fan_in, who):
    if fan_in is not None:
        return positive_int(who, "fan_in", fan_in)
    if len(shape) < 2:
        raise ValueError(f"{who}: a 1-D shape {shape} (a bias) has no fan-in; pass fan_in=")
    return math.prod(shape[:-1])


def zeros(key, shape, dtype=jnp.float32, *, fan_in=None):
    """All zeros, ``shape``; ``key`` and ``fan_in`` are unused."""
    return jnp.zeros(positive_ints("zeros", "shape", shape), dtype)


def fan_in_uniform(key, shape, dtype=jnp.float32, *, fan_in=None):
    """U(-1/sqrt(f), 1/sqrt(f)), f = the layer's fan-in: DDPG hidden layers, weights and biases
    (Lillicrap et al. 2015, Sec. 7). ``fan_in`` defaults to ``prod(shape[:-1])``; required for 1-D shapes."""
    shape = positive_ints("fan_in_uniform", "shape", shape)
    lim = 1.0 / math.sqrt(_fan_in(shape, fan_in, "fan_in_uniform"))
    return jax.random.uniform(key, shape, dtype, -lim, lim)


def uniform(scale):
    """Initialiser U(-scale, scale); ``uniform(DDPG_FINAL_INIT_SCALE)`` is the DDPG final layer."""
    scale = positive_float("uniform", "scale", scale)

    def init(key, shape, dtype=jnp.float32, *, fan_in=None):
        return jax.random.uniform(key, positive_ints("uniform", "shape", shape), dtype, -scale, scale)

    return init


def glorot_uniform(key, shape, dtype=jnp.float32, *, fan_in=None):
    """U(-l, l), l = sqrt(6 / (in + out)) for a 2-D (in, out) weight (Glorot & Bengio 2010); the TF
    ``tf.layers.dense`` default kernel initialiser, i.e. Baselines DDPG's hidden layers."""
    shape = positive_ints("glorot_uniform", "shape", shape)
    if len(shape) != 2:
        raise ValueError(f"glorot_uniform: needs a 2-D (in, out) weight shape, got {shape}")
    lim = math.sqrt(6.0 / (shape[0] + shape[1]))
    return jax.random.uniform(key, shape, dtype, -lim, lim)


def orthogonal(gain):
    """Initialiser ``gain * Q`` for a 2-D (in, out) shape, Q with orthonormal columns (in >= out) or rows
    (in < out), Haar-distributed (Saxe et al. 2014; Baselines ``ortho_init``). QR with the sign of diag(R)
    fixed (Mezzadri 2007)."""
    gain = positive_float("orthogonal", "gain", gain)

    def init(key, shape, dtype=jnp.float32, *, fan_in=None):
        shape = positive_ints("orthogonal", "shape", shape)
        if len(shape) != 2:
            raise ValueError(f"orthogonal: needs a 2-D (in, out) weight shape, got {shape}")
        n_in, n_out = shape
        a = jax.random.normal(key, (max(n_in, n_out), min(n_in, n_out)), jnp.float32)
        q, r = linalg.qr(a)  # reduced: q (max, min) with orthonormal columns (one LAPACK call per matrix)
        q = q * jnp.where(jnp.diagonal(r) < 0, -1.0, 1.0)
        if n_in < n_out:
            q = q.T
        return (gain * q).astype(dtype)

    return init
