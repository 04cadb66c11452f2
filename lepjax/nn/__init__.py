"""Neural-network building blocks as pure functions on parameter pytrees (no flax): initialisers,
MLP with optional LayerNorm, LSTM. All float32 by default and usable under jit / vmap / grad."""
from lepjax.nn.init import (
    DDPG_FINAL_INIT_SCALE,
    PPO_HIDDEN_GAIN,
    PPO_POLICY_GAIN,
    PPO_VALUE_GAIN,
    fan_in_uniform,
    glorot_uniform,
    orthogonal,
    uniform,
    zeros,
)
from lepjax.nn.lstm import (
    LSTM_FORGET_BIAS,
    LSTM_GATE_ORDER,
    LSTM_RECURRENT_GAIN,
    lstm_cell,
    lstm_init,
    lstm_initial_state,
    lstm_unroll,
)
from lepjax.nn.mlp import BASELINES_LAYER_NORM_EPS, LAYER_NORM_EPS, layer_norm, mlp_apply, mlp_init

__all__ = [
    "BASELINES_LAYER_NORM_EPS",
    "DDPG_FINAL_INIT_SCALE",
    "LAYER_NORM_EPS",
    "LSTM_FORGET_BIAS",
    "LSTM_GATE_ORDER",
    "LSTM_RECURRENT_GAIN",
    "PPO_HIDDEN_GAIN",
    "PPO_POLICY_GAIN",
    "PPO_VALUE_GAIN",
    "fan_in_uniform",
    "glorot_uniform",
    "layer_norm",
    "lstm_cell",
    "lstm_init",
    "lstm_initial_state",
    "lstm_unroll",
    "mlp_apply",
    "mlp_init",
    "orthogonal",
    "uniform",
    "zeros",
]
