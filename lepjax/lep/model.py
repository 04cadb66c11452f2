"""The LEP model: an LSTM over the state sequence with a diagonal-Gaussian action head (paper Sec. II-B,
Graves 2013 style maximum likelihood; SPEC.md section 5).

Per step t of a window that starts with a zero LSTM carry::

    x_t = clip((s_t - mean) / std, -INPUT_CLIP, INPUT_CLIP)        # the model's own normaliser
    (carry, y_t) = lstm_cell(lstm, carry, x_t)                     # one layer, ``hidden`` units
    [mu_t, raw_t] = y_t @ head.w + head.b;  log_sigma_t = clip(raw_t, log_std_min, log_std_max)
    a_t ~ N(mu_t, diag(exp(log_sigma_t))^2)

so the action distribution at step t is conditioned on s_{k:t}, the states since the window start k.

Params (a pytree of float32 arrays; vmappable)::

    {"norm": {"mean": (obs,), "std": (obs,)},       # fixed: from the training data, never trained
     "lstm": lstm_init params (w_x (obs, 4H), w_h (H, 4H), b (4H,)),
     "head": {"w": (H, 2 act), "b": (2 act,)}}      # columns [:act] mean, [act:] log-std

The model normalises its inputs itself, so it takes RAW observations (the representation it was
trained on), whatever normaliser the agent using it keeps.

NLL units: ``nll`` is -log p averaged over steps and action dimensions, in nats per action dimension
(a unit Gaussian fit to N(mu, sigma^2) data has nll 0.5 log(2 pi sigma^2) + 0.5).
Sizes are ours: the paper gives none; one LSTM layer of 128 units by default (SPEC.md section 5:
"one layer of 128-256 units").
"""
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.nn import glorot_uniform, lstm_cell, lstm_init, lstm_initial_state, lstm_unroll
from lepjax.validation import positive_fields

DEFAULT_HIDDEN = 128
"""LSTM units (ours; SPEC.md section 5: one layer of 128-256 units)."""
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
"""Range the head's log-std is clipped to (ours; the SAC / Haarnoja et al. convention is [-20, 2];
-5 keeps sigma >= 6.7e-3 action units, so samples from deterministic-expert data still explore)."""
NORM_STD_FLOOR = 1e-2
"""Floor of the input normaliser's std (a state dimension constant in the data would divide by 0)."""
INPUT_CLIP = 10.0
"""Normalised inputs are clipped to +-INPUT_CLIP (out-of-distribution states at deployment)."""
LOG_2PI = math.log(2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class LEPConfig:
    """Static LEP settings: sizes, window length h (training windows and the reset period when used
    for exploration), LSTM width and log-std range."""

    obs_size: int
    act_size: int
    h: int
    hidden: int = DEFAULT_HIDDEN
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX

    def __post_init__(self):
        positive_fields("LEPConfig", self, ints=("obs_size", "act_size", "h", "hidden"))
        lo, hi = float(self.log_std_min), float(self.log_std_max)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"LEPConfig: need finite log_std_min < log_std_max, got {lo}, {hi}")
        object.__setattr__(self, "log_std_min", lo)
        object.__setattr__(self, "log_std_max", hi)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LEPConfig":
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - valid)
        if unknown:
            raise ValueError(f"LEPConfig.from_dict: unknown field(s) {unknown}; valid: {sorted(valid)}")
        return cls(**d)


def make_norm_stats(mean, std) -> dict:
    """{"mean", "std"} float32 with the std floored at NORM_STD_FLOOR."""
    mean = jnp.asarray(mean, jnp.float32)
    std = jnp.maximum(jnp.asarray(std, jnp.float32), NORM_STD_FLOOR)
    return {"mean": mean, "std": std}


def init_model(key, config: LEPConfig, norm_stats=None) -> dict:
    """Fresh params (module docstring). ``norm_stats``: {"mean", "std"} of the training states (e.g.
    ``TrajectoryDataset.norm_stats()``, which ``train_lep`` uses), default mean 0 / std 1. LSTM: Keras
    defaults (``lstm_init``); head: Glorot-uniform weights, zero biases (log-std starts near 0)."""
    if not isinstance(config, LEPConfig):
        raise ValueError(f"init_model: config must be an LEPConfig, got {type(config).__name__}")
    obs, act, hid = config.obs_size, config.act_size, config.hidden
    if norm_stats is None:
        norm_stats = {"mean": np.zeros(obs), "std": np.ones(obs)}
    norm = make_norm_stats(norm_stats["mean"], norm_stats["std"])
    if norm["mean"].shape != (obs,) or norm["std"].shape != (obs,):
        raise ValueError(
            f"init_model: norm_stats mean/std must have shape ({obs},), got {norm['mean'].shape}, {norm['std'].shape}"
        )
    k_lstm, k_head = jax.random.split(key)
    return {
        "norm": norm,
        "lstm": lstm_init(k_lstm, obs, hid),
        "head": {"w": glorot_uniform(k_head, (hid, 2 * act)), "b": jnp.zeros((2 * act,), jnp.float32)},
    }


def check_params(params, config: LEPConfig) -> None:
    """ValueError unless ``params`` has the structure and shapes ``init_model(config)`` gives."""
    want = jax.eval_shape(lambda: init_model(jax.random.key(0), config))
    try:
        got_def, want_def = jax.tree.structure(params), jax.tree.structure(want)
    except Exception:  # noqa: BLE001
        raise ValueError(f"LEP params must be a pytree like init_model's, got {type(params).__name__}") from None
    if got_def != want_def:
        raise ValueError(f"LEP params have structure {got_def}, the config {config} wants {want_def}")
    for (path, g), w in zip(jax.tree_util.tree_flatten_with_path(params)[0], jax.tree.leaves(want)):
        if jnp.shape(g) != w.shape:
            raise ValueError(
                f"LEP param {jax.tree_util.keystr(path)} has shape {jnp.shape(g)}, the config {config} wants {w.shape}"
            )


def normalize_obs(params, obs):
    """The model's input: ``clip((obs - mean) / std, +-INPUT_CLIP)``; obs (..., obs_size) raw."""
    x = (jnp.asarray(obs, jnp.float32) - params["norm"]["mean"]) / params["norm"]["std"]
    return jnp.clip(x, -INPUT_CLIP, INPUT_CLIP)


def zero_carry(config: LEPConfig):
    """The LSTM carry at a window start / reset: (h, c), each (hidden,) zeros."""
    return lstm_initial_state(config.hidden)


def _head(config, params, y):
    out = y @ params["head"]["w"] + params["head"]["b"]
    a = out.shape[-1] // 2
    mean, raw = out[..., :a], out[..., a:]
    return mean, jnp.clip(raw, config.log_std_min, config.log_std_max)


def step(config: LEPConfig, params, carry, obs):
    """One step on one raw observation (obs_size,): (carry, mean (act,), log_std (act,))."""
    carry, y = lstm_cell(params["lstm"], carry, normalize_obs(params, obs))
    mean, log_std = _head(config, params, y)
    return carry, mean, log_std


def distribution(config: LEPConfig, params, states):
    """Per-step Gaussian over a window states (h, obs) read from a zero carry: (mean, log_std), (h, act)."""
    if states.ndim != 2 or states.shape[-1] != config.obs_size:
        raise ValueError(f"LEP: states must have shape (h, {config.obs_size}) (vmap for batches), got {states.shape}")
    _, ys = lstm_unroll(params["lstm"], zero_carry(config), normalize_obs(params, states))
    return _head(config, params, ys)


def gaussian_log_prob(mean, log_std, actions):
    """Elementwise log N(actions | mean, exp(log_std)^2)."""
    z = (actions - mean) * jnp.exp(-log_std)
    return -0.5 * jnp.square(z) - log_std - 0.5 * LOG_2PI


def log_prob(config: LEPConfig, params, states, actions):
    """(h,) log p(a_t | s_{0:t}) per step of one window (summed over action dims), nats."""
    mean, log_std = distribution(config, params, states)
    if actions.shape != mean.shape:
        raise ValueError(f"LEP: actions must have shape {mean.shape}, got {actions.shape}")
    return jnp.sum(gaussian_log_prob(mean, log_std, actions), axis=-1)


def step_nll(config: LEPConfig, params, states, actions):
    """(h,) negative log-likelihood per step of one window, averaged over action dims (nats per dim)."""
    return -log_prob(config, params, states, actions) / config.act_size


def nll(config: LEPConfig, params, states, actions, mask=None):
    """Scalar NLL of one window (h, obs), (h, act): mean over steps and action dims, nats per dim.
    ``mask`` (h,) bool: the mean over its True steps only (a shorter window padded to h; the LSTM is
    causal, so the steps after them change nothing)."""
    per_step = step_nll(config, params, states, actions)
    if mask is None:
        return jnp.mean(per_step)
    return jnp.sum(jnp.where(mask, per_step, 0.0)) / jnp.sum(mask)


def batch_nll(config: LEPConfig, params, states, actions, mask=None):
    """Mean ``nll`` over a batch of windows (B, h, obs), (B, h, act); ``mask`` (h,) as in ``nll``."""
    return jnp.mean(jax.vmap(lambda s, a: nll(config, params, s, a, mask))(states, actions))


def sample_step(config: LEPConfig, params, carry, obs, key):
    """Consume one raw obs and draw a ~ N(mean, std^2): returns (action (act,), carry)."""
    carry, mean, log_std = step(config, params, carry, obs)
    eps = jax.random.normal(key, mean.shape, jnp.float32)
    return mean + jnp.exp(log_std) * eps, carry


def gaussian_nll(sigma) -> float:
    """The NLL (nats per dim) of a Gaussian with the true std ``sigma``: 0.5 log(2 pi sigma^2) + 0.5."""
    return 0.5 * math.log(2.0 * math.pi * float(sigma) ** 2) + 0.5


__all__ = ["LEPConfig", "DEFAULT_HIDDEN", "LOG_STD_MIN", "LOG_STD_MAX", "NORM_STD_FLOOR", "INPUT_CLIP",
           "make_norm_stats", "init_model", "check_params", "normalize_obs", "zero_carry", "step", "distribution",
           "gaussian_log_prob", "log_prob", "step_nll", "nll", "batch_nll", "sample_step", "gaussian_nll"]
