"""Running mean / variance of a stream (OpenAI Baselines ``RunningMeanStd``) as pure functions.

State ``RunningMeanStd(mean, var, count)``; ``update`` folds in a batch with the parallel merge of
Chan, Golub & LeVeque (1979), exactly Baselines' ``update_mean_var_count_from_moments``::

    delta = m_b - m_a;  n = n_a + n_b
    mean = m_a + delta n_b / n;   var = (v_a n_a + v_b n_b + delta^2 n_a n_b / n) / n

(population variances). ``init`` starts at mean 0, var 1 with a tiny prior ``count`` (Baselines:
1e-4 in ``common/running_mean_std.py``, used by ppo2's ``VecNormalize``; 1e-2 in DDPG's
``common/mpi_running_mean_std.py``, whose sum / sum-of-squares form gives the same mean and
variance).

``normalize`` is ``clip((x - mean) / std, -clip, clip)`` with ``std = sqrt(max(var, min_var) + eps)``:
  * ppo2 / ``VecNormalize``: ``eps=1e-8``, ``min_var=0``, clip 10;
  * DDPG (``mpi_running_mean_std``: ``std = sqrt(max(var, 1e-2))``): ``eps=0``, ``min_var=1e-2``, clip 5
    (SPEC.md section 4, Baselines ``observation_range=(-5, 5)``).
Everything is float32 and single-lane; vmap for lanes.
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.validation import concrete
from lepjax.pytree import pytree_dataclass

PPO_RMS_EPSILON = 1e-4
"""Prior count of ``baselines/common/running_mean_std.RunningMeanStd`` (ppo2 ``VecNormalize``)."""
DDPG_RMS_EPSILON = 1e-2
"""Prior count of ``baselines/common/mpi_running_mean_std.RunningMeanStd`` (DDPG)."""
DDPG_MIN_VAR = 1e-2
"""Variance floor of DDPG's normaliser (``mpi_running_mean_std``: ``sqrt(max(var, 1e-2))``)."""
DDPG_OBS_CLIP = 5.0
"""DDPG observation clip after normalisation (Baselines ``observation_range=(-5., 5.)``; SPEC.md section 4)."""
VECNORMALIZE_CLIP = 10.0
"""ppo2 ``VecNormalize`` clips normalised observations (``clipob``) and rewards (``cliprew``) to +-10."""
VECNORMALIZE_EPS = 1e-8
"""``VecNormalize`` epsilon inside the square root."""


@pytree_dataclass
class RunningMeanStd:
    """mean, var: (*shape) float32 (population variance); count: () float32, samples seen (+ prior)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init(shape=(), epsilon: float = PPO_RMS_EPSILON) -> RunningMeanStd:
    """Fresh statistics: mean 0, var 1, count ``epsilon`` (> 0)."""
    if not np.isfinite(epsilon) or epsilon <= 0:
        raise ValueError(f"normalize.init: epsilon must be a positive finite number, got {epsilon!r}")
    shape = tuple(shape)
    return RunningMeanStd(jnp.zeros(shape, jnp.float32), jnp.ones(shape, jnp.float32),
                          jnp.asarray(epsilon, jnp.float32))


def merge(a: RunningMeanStd, b: RunningMeanStd) -> RunningMeanStd:
    """The statistics of the union of the two streams (parallel merge; see module docstring)."""
    tot = a.count + b.count
    delta = b.mean - a.mean
    mean = a.mean + delta * (b.count / tot)
    m2 = a.var * a.count + b.var * b.count + jnp.square(delta) * (a.count * b.count / tot)
    return RunningMeanStd(mean, m2 / tot, tot)


def from_batch(x) -> RunningMeanStd:
    """Statistics of a batch ``x`` (n, *shape): its mean, population variance and count n."""
    x = jnp.asarray(x, jnp.float32)
    if x.ndim == 0:
        raise ValueError("normalize.from_batch: x must have a leading batch axis (n, *shape), got a scalar")
    n = x.shape[0]
    return RunningMeanStd(jnp.mean(x, 0), jnp.var(x, 0), jnp.asarray(n, jnp.float32))


def update(rms: RunningMeanStd, x) -> RunningMeanStd:
    """``rms`` updated with a batch ``x`` of shape (n, *shape) (Baselines ``RunningMeanStd.update``)."""
    x = jnp.asarray(x, jnp.float32)
    if x.shape[1:] != rms.mean.shape:
        raise ValueError(
            f"normalize.update: x must have shape (n, *{rms.mean.shape}) (a batch), got {x.shape}"
        )
    return merge(rms, from_batch(x))


def std(rms: RunningMeanStd, *, eps=VECNORMALIZE_EPS, min_var=0.0) -> jax.Array:
    """``sqrt(max(var, min_var) + eps)``."""
    return jnp.sqrt(jnp.maximum(rms.var, min_var) + eps)


def normalize(rms: RunningMeanStd, x, *, clip=None, eps=VECNORMALIZE_EPS, min_var=0.0) -> jax.Array:
    """``(x - mean) / std(rms)``, clipped to ``[-clip, clip]`` if ``clip`` is given (> 0)."""
    if clip is not None:
        c = concrete(clip)
        if c is not None and not (np.all(np.isfinite(c)) and np.all(c > 0)):
            raise ValueError(f"normalize: clip must be positive and finite, got {clip!r}")
    # an explicit rsqrt (not a division by sqrt): XLA rewrites one into the other in some programs
    # and not in others (1 ulp apart), which made lane-sharded runs differ from one-device runs.
    inv_std = jax.lax.rsqrt(jnp.maximum(rms.var, min_var) + eps)
    out = (jnp.asarray(x, jnp.float32) - rms.mean) * inv_std
    return out if clip is None else jnp.clip(out, -clip, clip)


def scale(rms: RunningMeanStd, x, *, clip=None, eps=VECNORMALIZE_EPS) -> jax.Array:
    """``x / sqrt(var + eps)`` (no centring), clipped if asked: ``VecNormalize``'s reward scaling."""
    out = jnp.asarray(x, jnp.float32) / std(rms, eps=eps)
    return out if clip is None else jnp.clip(out, -clip, clip)


__all__ = [
    "RunningMeanStd", "init", "merge", "from_batch", "update", "std", "normalize", "scale",
    "PPO_RMS_EPSILON", "DDPG_RMS_EPSILON", "DDPG_MIN_VAR", "DDPG_OBS_CLIP", "VECNORMALIZE_CLIP",
    "VECNORMALIZE_EPS",
]
