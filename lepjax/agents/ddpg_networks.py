"""DDPG's actor and critic (Lillicrap et al. 2016; OpenAI Baselines ``ddpg/models.py``) as pure functions.

Actor: obs -> hidden layers (LayerNorm + ReLU) -> tanh, an ``mlp_init`` list. Critic: the same hidden
layers with the action concatenated to the input of layer ``config.critic_action_layer`` (1: after the
first hidden layer, Lillicrap et al. Sec. 7; 0: with the observation), then a linear Q output.
Initialisers by ``config.init``: "glorot" (Baselines: Glorot weights, zero biases) or "fan_in"
(Lillicrap et al.: fan-in uniform weights and biases, final biases U(+-3e-3)); final weights
U(+-3e-3) in both. ``config``: a ``DDPGConfig`` (hidden, init, ln_eps, critic_action_layer).
"""
import jax
import jax.numpy as jnp

from lepjax.nn import DDPG_FINAL_INIT_SCALE, fan_in_uniform, glorot_uniform, uniform, zeros
from lepjax.nn.mlp import layer_norm, mlp_apply, mlp_init
from lepjax.optim import is_weight


def _inits(config):
    """(hidden weight, hidden bias, final weight, final bias) initialisers of ``config.init``."""
    if config.init == "glorot":
        return glorot_uniform, zeros, uniform(DDPG_FINAL_INIT_SCALE), zeros
    return fan_in_uniform, fan_in_uniform, uniform(DDPG_FINAL_INIT_SCALE), uniform(DDPG_FINAL_INIT_SCALE)


def actor_init(key, config, obs_size, act_size):
    """``mlp_init`` list (obs_size, *hidden, act_size), LayerNorm on the hidden layers."""
    hw, hb, fw, fb = _inits(config)
    return mlp_init(key, (obs_size, *config.hidden, act_size), layer_norm=True, hidden_init=hw,
                    hidden_bias_init=hb, final_init=fw, final_bias_init=fb)


def actor_apply(config, params, obs):
    """mu(obs): (..., obs) -> (..., act) in (-1, 1)."""
    return mlp_apply(params, obs, activation=jax.nn.relu, final_activation=jnp.tanh, ln_eps=config.ln_eps)


def critic_init(key, config, obs_size, act_size):
    """List of layer dicts like ``mlp_init``; layer ``critic_action_layer``'s input is (h, action)."""
    hw, hb, fw, fb = _inits(config)
    sizes = (obs_size, *config.hidden, 1)
    keys = jax.random.split(key, 2 * (len(sizes) - 1))
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        n_in = n_in + (act_size if i == config.critic_action_layer else 0)
        last = i == len(sizes) - 2
        w_init, b_init = (fw, fb) if last else (hw, hb)
        layer = {"w": w_init(keys[2 * i], (n_in, n_out)), "b": b_init(keys[2 * i + 1], (n_out,), fan_in=n_in)}
        if not last:
            layer["ln_scale"] = jnp.ones((n_out,), jnp.float32)
            layer["ln_bias"] = jnp.zeros((n_out,), jnp.float32)
        layers.append(layer)
    return layers


def critic_apply(config, params, obs, action):
    """Q(obs, action): (..., obs), (..., act) -> (...)."""
    h = obs
    for i, layer in enumerate(params):
        if i == config.critic_action_layer:
            h = jnp.concatenate([h, action], axis=-1)
        h = h @ layer["w"] + layer["b"]
        if i < len(params) - 1:
            h = jax.nn.relu(layer_norm(h, layer["ln_scale"], layer["ln_bias"], config.ln_eps))
    return h[..., 0]


def critic_l2_predicate(n_layers):
    """``add_l2`` predicate: the critic's hidden kernels, not its output layer (later Baselines:
    ``'output' not in var.name``), biases or LayerNorm params."""

    def pred(path, leaf):
        return is_weight(path, leaf) and not (path and path[0] == n_layers - 1)

    return pred


__all__ = ["actor_init", "actor_apply", "critic_init", "critic_apply", "critic_l2_predicate"]
