"""A single-layer LSTM (Hochreiter & Schmidhuber 1997, with forget gate, no peepholes) as pure functions.

Params: ``{"w_x": (in, 4H), "w_h": (H, 4H), "b": (4H,)}``. The 4H columns are the gates in the order
``LSTM_GATE_ORDER`` = (i, f, g, o): input, forget, cell candidate, output (the PyTorch/Keras order)::

    z = x @ w_x + h @ w_h + b;   i, f, g, o = split(z, 4)
    c' = sigmoid(f) * c + sigmoid(i) * tanh(g);   h' = sigmoid(o) * tanh(c')

The carry is ``(h, c)``, each (H,). Functions take one example; vmap for batches.
"""
import jax
import jax.numpy as jnp

from lepjax.nn.init import glorot_uniform, orthogonal
from lepjax.validation import positive_int

LSTM_GATE_ORDER = ("i", "f", "g", "o")

LSTM_FORGET_BIAS = 1.0
"""Forget-gate bias at init (Jozefowicz et al. 2015: a bias of 1 closes the gap to the GRU)."""

LSTM_RECURRENT_GAIN = 1.0
"""Gain of the orthogonal recurrent weights (Keras LSTM default ``recurrent_initializer="orthogonal"``)."""


def lstm_init(
    key,
    input_size: int,
    hidden_size: int,
    *,
    input_init=glorot_uniform,
    recurrent_init=orthogonal(LSTM_RECURRENT_GAIN),
    forget_bias: float = LSTM_FORGET_BIAS,
    dtype=jnp.float32,
) -> dict:
    """LSTM params (module docstring). Defaults follow Keras' LSTM: ``w_x`` Glorot uniform over the whole
    (in, 4H) kernel, ``w_h`` orthogonal over (H, 4H), bias 0 except the forget gate = ``forget_bias``."""
    n_in = positive_int("lstm_init", "input_size", input_size)
    h = positive_int("lstm_init", "hidden_size", hidden_size)
    kx, kh = jax.random.split(key)
    b = jnp.zeros((4 * h,), dtype).at[h : 2 * h].set(forget_bias)
    return {"w_x": input_init(kx, (n_in, 4 * h), dtype), "w_h": recurrent_init(kh, (h, 4 * h), dtype), "b": b}


def lstm_initial_state(hidden_size: int, dtype=jnp.float32) -> tuple:
    """Zero carry ``(h, c)``, each (hidden_size,)."""
    h = positive_int("lstm_initial_state", "hidden_size", hidden_size)
    return jnp.zeros((h,), dtype), jnp.zeros((h,), dtype)


def lstm_cell(params, carry, x):
    """One LSTM step on one example. carry: (h, c) each (H,); x: (in,). Returns ((h', c'), h')."""
    h, c = carry
    n_in, four_h = params["w_x"].shape
    n_h = four_h // 4
    if x.shape != (n_in,):
        raise ValueError(f"lstm_cell: x must have shape ({n_in},) for one example (vmap for batches), got {x.shape}")
    if h.shape != (n_h,) or c.shape != (n_h,):
        raise ValueError(f"lstm_cell: carry (h, c) must each have shape ({n_h},), got {h.shape} and {c.shape}")
    z = x @ params["w_x"] + h @ params["w_h"] + params["b"]
    i, f, g, o = jnp.split(z, 4)
    c_new = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    h_new = jax.nn.sigmoid(o) * jnp.tanh(c_new)
    return (h_new, c_new), h_new


def lstm_unroll(params, carry, xs, resets=None):
    """Run the LSTM over a sequence with ``jax.lax.scan``. xs: (T, in); carry: (h, c) each (H,).

    resets: optional (T,) bool; where ``resets[t]`` the carry is set to zeros *before* step t reads
    ``xs[t]`` (e.g. episode starts, or every h steps for LEP). Returns (final carry, hs (T, H)).
    """
    if xs.ndim != 2:
        raise ValueError(f"lstm_unroll: xs must have shape (T, in) for one sequence (vmap for batches), got {xs.shape}")
    if resets is None:
        return jax.lax.scan(lambda cr, x: lstm_cell(params, cr, x), carry, xs)
    if resets.shape != xs.shape[:1]:
        raise ValueError(f"lstm_unroll: resets must have shape ({xs.shape[0]},), got {resets.shape}")
    if resets.dtype != jnp.bool_:
        raise ValueError(f"lstm_unroll: resets must be bool, got dtype {resets.dtype}")

    def step(cr, inp):
        x, r = inp
        cr = jax.tree_util.tree_map(lambda a: jnp.where(r, jnp.zeros_like(a), a), cr)
        return lstm_cell(params, cr, x)

    return jax.lax.scan(step, carry, (xs, resets))
