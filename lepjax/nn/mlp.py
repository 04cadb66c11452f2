"""Multi-layer perceptron and LayerNorm as pure functions on a parameter pytree.

Params of ``mlp_init``: a list, one dict per linear layer, ``{"w": (in, out), "b": (out,)}``; hidden
layers of a ``layer_norm=True`` net also hold ``"ln_scale"``, ``"ln_bias"`` (out,) (init 1 and 0).
"""
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from lepjax.nn.init import DDPG_FINAL_INIT_SCALE, fan_in_uniform, uniform
from lepjax.validation import positive_ints, scalar_param

LAYER_NORM_EPS = 1e-5
"""Variance epsilon of ``layer_norm`` (Ba et al. 2016 give none; 1e-5 is the PyTorch ``nn.LayerNorm`` default)."""

BASELINES_LAYER_NORM_EPS = 1e-12
"""The variance epsilon of ``tf.contrib.layers.layer_norm``, which OpenAI Baselines DDPG uses (``ddpg/models.py``)."""


def layer_norm(x, scale, bias, eps=LAYER_NORM_EPS):
    """LayerNorm over the last axis (Ba et al. 2016): ``(x - mean) / sqrt(var + eps) * scale + bias``.

    x: (..., n); scale, bias: (n,); the variance is the biased (1/n) one. Returns x's shape.
    """
    scalar_param("layer_norm", "eps", eps, positive=True)
    n = x.shape[-1] if x.ndim else None
    if n is None or scale.shape != (n,) or bias.shape != (n,):
        raise ValueError(
            f"layer_norm: scale and bias must have shape ({n},) to match x {x.shape}, "
            f"got {scale.shape} and {bias.shape}"
        )
    mean = jnp.mean(x, axis=-1, keepdims=True)
    var = jnp.mean(jnp.square(x - mean), axis=-1, keepdims=True)
    return (x - mean) * jax.lax.rsqrt(var + eps) * scale + bias


def mlp_init(
    key,
    sizes: Sequence[int],
    *,
    layer_norm: bool = False,
    hidden_init=fan_in_uniform,
    final_init=uniform(DDPG_FINAL_INIT_SCALE),
    hidden_bias_init=fan_in_uniform,
    final_bias_init=uniform(DDPG_FINAL_INIT_SCALE),
    dtype=jnp.float32,
) -> list:
    """Parameters of an MLP with layer widths ``sizes = (in, h1, ..., out)``; see the module docstring.

    Defaults are Lillicrap et al. 2015 (Sec. 7): hidden weights and biases fan-in uniform, final ones
    U(+-3e-3). Baselines DDPG: ``hidden_init=glorot_uniform``, both bias inits ``zeros``. Baselines PPO:
    ``orthogonal(PPO_HIDDEN_GAIN)`` / ``orthogonal(PPO_POLICY_GAIN or PPO_VALUE_GAIN)``, biases ``zeros``.
    Weight initialisers are called as ``init(key, (in, out), dtype)``, bias ones with ``fan_in=in``.
    """
    sizes = positive_ints("mlp_init", "sizes", sizes, min_len=2)
    n_layers = len(sizes) - 1
    keys = jax.random.split(key, 2 * n_layers)
    params = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        last = i == n_layers - 1
        w_init, b_init = (final_init, final_bias_init) if last else (hidden_init, hidden_bias_init)
        layer = {
            "w": w_init(keys[2 * i], (n_in, n_out), dtype),
            "b": b_init(keys[2 * i + 1], (n_out,), dtype, fan_in=n_in),
        }
        if layer_norm and not last:
            layer["ln_scale"] = jnp.ones((n_out,), dtype)
            layer["ln_bias"] = jnp.zeros((n_out,), dtype)
        params.append(layer)
    return params


def mlp_apply(params, x, *, activation=jax.nn.relu, final_activation=None, ln_eps=LAYER_NORM_EPS):
    """MLP forward pass. x: (..., in) -> (..., out), any leading batch axes.

    Hidden layer: ``activation(layer_norm(x @ w + b))`` (LayerNorm only where the layer has
    ``ln_scale``/``ln_bias``; after the linear map, before the activation, as Baselines DDPG).
    Final layer: ``x @ w + b``, then ``final_activation`` if given (e.g. ``jnp.tanh`` for the DDPG actor).
    """
    if not isinstance(params, (list, tuple)) or len(params) == 0:
        raise ValueError(f"mlp_apply: params must be a non-empty list of layer dicts, got {type(params).__name__}")
    if "ln_scale" in params[-1] or "ln_bias" in params[-1]:
        raise ValueError("mlp_apply: the final layer holds LayerNorm params; LayerNorm is for hidden layers only")
    n_in = params[0]["w"].shape[0]
    if x.ndim == 0 or x.shape[-1] != n_in:
        raise ValueError(f"mlp_apply: x must have shape (..., {n_in}), got {x.shape}")
    h = x
    for i, layer in enumerate(params):
        h = h @ layer["w"] + layer["b"]
        if i < len(params) - 1:
            if "ln_scale" in layer:
                h = layer_norm(h, layer["ln_scale"], layer["ln_bias"], ln_eps)
            h = activation(h)
    return h if final_activation is None else final_activation(h)
