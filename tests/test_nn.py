"""lepjax.nn: initialisers, MLP + LayerNorm, LSTM against numpy references, finite-difference gradients."""
import math

import jax
import jax.extend
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import nn

KEY = jax.random.key(0)


# ----------------------------------------------------------------------------------------- initialisers
def test_fan_in_uniform_bounds():
    w = np.asarray(nn.fan_in_uniform(KEY, (400, 300)))
    lim = 1 / math.sqrt(400)
    assert w.dtype == np.float32 and np.abs(w).max() <= lim
    assert np.abs(w).max() > 0.99 * lim and abs(w.mean()) < 0.01 * lim  # fills the interval
    b = np.asarray(nn.fan_in_uniform(KEY, (300,), fan_in=25))
    assert np.abs(b).max() <= 0.2 and np.abs(b).max() > 0.19


def test_uniform_glorot_zeros():
    w = np.asarray(nn.uniform(nn.DDPG_FINAL_INIT_SCALE)(KEY, (64, 300)))
    assert np.abs(w).max() <= 3e-3 and np.abs(w).max() > 2.9e-3
    g = np.asarray(nn.glorot_uniform(KEY, (40, 60)))
    assert np.abs(g).max() <= math.sqrt(6 / 100) and np.abs(g).max() > 0.95 * math.sqrt(6 / 100)
    assert np.all(np.asarray(nn.zeros(KEY, (3, 2))) == 0)


@pytest.mark.parametrize("shape", [(8, 4), (4, 8), (5, 5)])
def test_orthogonal(shape):
    gain = nn.PPO_HIDDEN_GAIN
    w = np.asarray(nn.orthogonal(gain)(KEY, shape), np.float64)
    gram = w.T @ w if shape[0] >= shape[1] else w @ w.T
    np.testing.assert_allclose(gram, gain**2 * np.eye(min(shape)), atol=1e-5)


# ------------------------------------------------------------------------------------------------- MLP
def test_mlp_shapes_and_init():
    sizes = [5, 64, 32, 2]
    params = nn.mlp_init(KEY, sizes, layer_norm=True)
    assert len(params) == 3
    for i, layer in enumerate(params):
        assert layer["w"].shape == (sizes[i], sizes[i + 1]) and layer["b"].shape == (sizes[i + 1],)
        assert layer["w"].dtype == jnp.float32
        hidden = i < 2
        assert ("ln_scale" in layer) == hidden and ("ln_bias" in layer) == hidden
        lim = 1 / math.sqrt(sizes[i]) if hidden else nn.DDPG_FINAL_INIT_SCALE
        for name in ("w", "b"):
            assert np.abs(np.asarray(layer[name])).max() <= lim
        assert np.abs(np.asarray(layer["w"])).max() > 0.8 * lim  # not a much tighter init
    assert np.abs(np.asarray(params[-1]["w"])).max() <= 3e-3
    x = jax.random.normal(jax.random.key(1), (7, 5))
    assert nn.mlp_apply(params, x).shape == (7, 2)
    assert nn.mlp_apply(params, x[0]).shape == (2,)
    assert nn.mlp_apply(params, x[None]).shape == (1, 7, 2)
    np.testing.assert_allclose(jax.jit(nn.mlp_apply)(params, x), nn.mlp_apply(params, x), rtol=1e-6, atol=1e-7)
    out = nn.mlp_apply(params, 100.0 * x, final_activation=jnp.tanh)
    assert np.all(np.abs(np.asarray(out)) < 1)
    no_ln = nn.mlp_init(KEY, sizes)
    assert all("ln_scale" not in layer for layer in no_ln)
    ppo = nn.mlp_init(KEY, [5, 64, 1], hidden_init=nn.orthogonal(nn.PPO_HIDDEN_GAIN),
                      final_init=nn.orthogonal(nn.PPO_VALUE_GAIN), hidden_bias_init=nn.zeros, final_bias_init=nn.zeros)
    assert np.all(np.asarray(ppo[0]["b"]) == 0)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(ppo[1]["w"])), 1.0, rtol=1e-5)


def test_layer_norm_statistics():
    x = 3.0 + 4.0 * jax.random.normal(jax.random.key(2), (6, 32))
    y = np.asarray(nn.layer_norm(x, jnp.ones(32), jnp.zeros(32)), np.float64)
    np.testing.assert_allclose(y.mean(-1), 0.0, atol=1e-5)
    np.testing.assert_allclose(y.var(-1), 1.0, rtol=1e-4)
    scale = jnp.linspace(0.5, 2.0, 32)
    bias = jnp.linspace(-1.0, 1.0, 32)
    z = nn.layer_norm(x, scale, bias)
    np.testing.assert_allclose(z, y * np.asarray(scale) + np.asarray(bias), rtol=1e-5, atol=1e-5)


def test_mlp_layer_norm_before_activation():
    rng = np.random.default_rng(3)
    params = nn.mlp_init(KEY, [4, 6, 3], layer_norm=True)
    params[0]["ln_scale"] = jnp.asarray(rng.uniform(0.5, 2, 6), jnp.float32)
    params[0]["ln_bias"] = jnp.asarray(rng.normal(size=6), jnp.float32)
    params[1]["w"] = jnp.asarray(rng.normal(size=(6, 3)), jnp.float32)
    p = [{k: np.asarray(v, np.float64) for k, v in layer.items()} for layer in params]
    x = rng.normal(size=(5, 4))

    def ln(h, s, b):
        return (h - h.mean(-1, keepdims=True)) / np.sqrt(h.var(-1, keepdims=True) + nn.LAYER_NORM_EPS) * s + b

    h = x @ p[0]["w"] + p[0]["b"]
    want = np.maximum(ln(h, p[0]["ln_scale"], p[0]["ln_bias"]), 0) @ p[1]["w"] + p[1]["b"]
    swapped = ln(np.maximum(h, 0), p[0]["ln_scale"], p[0]["ln_bias"]) @ p[1]["w"] + p[1]["b"]
    got = np.asarray(nn.mlp_apply(params, jnp.asarray(x, jnp.float32)))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    assert not np.allclose(want, swapped, atol=1e-3)


# ------------------------------------------------------------------------------------------------ LSTM
def _sigmoid(z):
    return 1 / (1 + np.exp(-z))


def _np_lstm_cell(p, h, c, x):
    """Reference with the documented gate order (i, f, g, o), written out gate by gate."""
    H = h.shape[0]
    W = np.concatenate([p["w_x"], p["w_h"]], 0)  # (in + H, 4H)
    z = np.concatenate([x, h]) @ W + p["b"]
    gate = {name: z[k * H : (k + 1) * H] for k, name in enumerate(nn.LSTM_GATE_ORDER)}
    i, f, o = _sigmoid(gate["i"]), _sigmoid(gate["f"]), _sigmoid(gate["o"])
    g = np.tanh(gate["g"])
    c_new = f * c + i * g
    return o * np.tanh(c_new), c_new


def _random_lstm(n_in=3, n_h=5, seed=4):
    params = nn.lstm_init(KEY, n_in, n_h)
    rng = np.random.default_rng(seed)
    params["b"] = params["b"] + jnp.asarray(rng.normal(size=4 * n_h), jnp.float32)
    return params, rng


def test_lstm_init():
    params = nn.lstm_init(KEY, 3, 5)
    assert params["w_x"].shape == (3, 20) and params["w_h"].shape == (5, 20) and params["b"].shape == (20,)
    assert all(v.dtype == jnp.float32 for v in params.values())
    b = np.asarray(params["b"])
    np.testing.assert_array_equal(b[5:10], nn.LSTM_FORGET_BIAS)
    np.testing.assert_array_equal(np.delete(b, np.s_[5:10]), 0.0)
    wh = np.asarray(params["w_h"], np.float64)
    np.testing.assert_allclose(wh @ wh.T, np.eye(5), atol=1e-5)
    h, c = nn.lstm_initial_state(5)
    assert h.shape == c.shape == (5,) and not np.any(np.asarray(h)) and not np.any(np.asarray(c))


def test_lstm_cell_matches_numpy():
    params, rng = _random_lstm()
    p = {k: np.asarray(v, np.float64) for k, v in params.items()}
    for _ in range(3):
        h, c, x = rng.normal(size=5), rng.normal(size=5), rng.normal(size=3)
        (h_new, c_new), out = nn.lstm_cell(params, (jnp.asarray(h, jnp.float32), jnp.asarray(c, jnp.float32)),
                                           jnp.asarray(x, jnp.float32))
        h_ref, c_ref = _np_lstm_cell(p, h, c, x)
        np.testing.assert_allclose(h_new, h_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(c_new, c_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(out, h_new)
    # the reference is sensitive to the gate order: swapping f and o changes it
    swapped = dict(p, b=p["b"].reshape(4, 5)[[0, 3, 2, 1]].ravel(),
                   w_x=p["w_x"].reshape(3, 4, 5)[:, [0, 3, 2, 1]].reshape(3, 20),
                   w_h=p["w_h"].reshape(5, 4, 5)[:, [0, 3, 2, 1]].reshape(5, 20))
    assert not np.allclose(_np_lstm_cell(swapped, h, c, x)[1], c_ref, atol=1e-3)


def test_lstm_unroll_equals_loop_and_vmap():
    params, rng = _random_lstm()
    xs = jnp.asarray(rng.normal(size=(7, 3)), jnp.float32)
    carry0 = tuple(jnp.asarray(rng.normal(size=5), jnp.float32) for _ in range(2))
    resets = jnp.array([False, False, True, False, False, True, False])
    for r in (None, resets):
        carry, hs = jax.jit(nn.lstm_unroll)(params, carry0, xs, r)
        loop_carry, loop_hs = carry0, []
        for t in range(7):
            if r is not None and bool(r[t]):
                loop_carry = nn.lstm_initial_state(5)
            loop_carry, h = nn.lstm_cell(params, loop_carry, xs[t])
            loop_hs.append(h)
        np.testing.assert_allclose(hs, jnp.stack(loop_hs), rtol=1e-5, atol=1e-6)
        for a, b in zip(carry, loop_carry):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    batch_xs = jnp.stack([xs, 2 * xs])
    batch_carry = jax.tree_util.tree_map(lambda a: jnp.stack([a, -a]), carry0)
    _, bh = jax.vmap(nn.lstm_unroll, in_axes=(None, 0, 0, None))(params, batch_carry, batch_xs, resets)
    for k in range(2):
        _, single = nn.lstm_unroll(params, jax.tree_util.tree_map(lambda a: a[k], batch_carry), batch_xs[k], resets)
        np.testing.assert_allclose(bh[k], single, rtol=1e-5, atol=1e-6)


def test_lstm_reset_cuts_history():
    params, rng = _random_lstm()
    xs_a = jnp.asarray(rng.normal(size=(8, 3)), jnp.float32)
    xs_b = xs_a.at[:4].set(jnp.asarray(rng.normal(size=(4, 3)), jnp.float32))  # differ before t = 4 only
    carry_a = nn.lstm_initial_state(5)
    carry_b = tuple(jnp.ones(5) for _ in range(2))
    resets = jnp.zeros(8, bool).at[4].set(True)
    _, ha = nn.lstm_unroll(params, carry_a, xs_a, resets)
    _, hb = nn.lstm_unroll(params, carry_b, xs_b, resets)
    np.testing.assert_array_equal(ha[4:], hb[4:])
    assert not np.allclose(ha[:4], hb[:4], atol=1e-3)
    _, fresh = nn.lstm_unroll(params, nn.lstm_initial_state(5), xs_a[4:])
    np.testing.assert_allclose(ha[4:], fresh, rtol=1e-6, atol=1e-7)
    _, na = nn.lstm_unroll(params, carry_a, xs_a)  # without the reset the history leaks through
    _, nb = nn.lstm_unroll(params, carry_b, xs_b)
    assert not np.allclose(na[4:], nb[4:], atol=1e-4)


# ------------------------------------------------------------------------------------ gradient checks
def _fd_check(loss, params, seed, n_dirs=3, h=1e-6, rtol=1e-6):
    """Central differences along random directions vs. <grad, d>, in float64."""
    grad = jax.grad(loss)(params)
    flat_p, unravel = jax.flatten_util.ravel_pytree(params)
    flat_g, _ = jax.flatten_util.ravel_pytree(grad)
    assert flat_p.dtype == jnp.float64 and np.all(np.isfinite(np.asarray(flat_g)))
    rng = np.random.default_rng(seed)
    f = jax.jit(lambda v: loss(unravel(v)))
    for _ in range(n_dirs):
        d = jnp.asarray(rng.normal(size=flat_p.shape))
        fd = (f(flat_p + h * d) - f(flat_p - h * d)) / (2 * h)
        np.testing.assert_allclose(float(fd), float(flat_g @ d), rtol=rtol, atol=1e-9)
    for k in rng.choice(flat_p.shape[0], 3, replace=False):  # single coordinates too
        e = jnp.zeros_like(flat_p).at[k].set(1.0)
        fd = (f(flat_p + h * e) - f(flat_p - h * e)) / (2 * h)
        np.testing.assert_allclose(float(fd), float(flat_g[k]), rtol=1e-5, atol=1e-9)


def _to64(tree):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), tree)


def test_mlp_gradient_finite_difference():
    with jax.enable_x64(True):
        params = _to64(nn.mlp_init(KEY, [4, 8, 8, 2], layer_norm=True))
        params[-1]["w"] = params[-1]["w"] * 100  # away from the near-zero DDPG final layer
        x = jax.random.normal(jax.random.key(5), (6, 4), jnp.float64)
        target = jnp.linspace(-0.5, 0.5, 12, dtype=jnp.float64).reshape(6, 2)

        def loss(p):
            y = nn.mlp_apply(p, x, activation=jnp.tanh, final_activation=jnp.tanh)
            return jnp.mean((y - target) ** 2)

        _fd_check(loss, params, seed=6)
        gx = jax.grad(lambda xx: jnp.sum(nn.mlp_apply(params, xx, activation=jnp.tanh)))(x)
        fd = (jnp.sum(nn.mlp_apply(params, x.at[0, 1].add(1e-6), activation=jnp.tanh))
              - jnp.sum(nn.mlp_apply(params, x.at[0, 1].add(-1e-6), activation=jnp.tanh))) / 2e-6
        np.testing.assert_allclose(float(fd), float(gx[0, 1]), rtol=1e-5)


def test_lstm_gradient_finite_difference():
    with jax.enable_x64(True):
        params = _to64(nn.lstm_init(KEY, 3, 4))
        xs = jax.random.normal(jax.random.key(7), (6, 3), jnp.float64)
        resets = jnp.array([False, False, False, True, False, False])
        carry0 = (jnp.full(4, 0.3), jnp.full(4, -0.2))

        def loss(p):
            (h, c), hs = nn.lstm_unroll(p, carry0, xs, resets)
            return jnp.sum(hs**2 * jnp.arange(1, 7)[:, None]) + jnp.sum(c)

        _fd_check(loss, params, seed=8)


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: nn.mlp_init(KEY, [5]), r"sizes.*\[5\]"),
        (lambda: nn.mlp_init(KEY, [5, 0, 2]), r"sizes.*\[5, 0, 2\]"),
        (lambda: nn.mlp_init(KEY, [5, 2.5]), "sizes.*2.5"),
        (lambda: nn.mlp_apply(nn.mlp_init(KEY, [3, 2]), jnp.ones((4, 5))), r"\(\.\.\., 3\).*\(4, 5\)"),
        (lambda: nn.mlp_apply([], jnp.ones(3)), "non-empty"),
        (lambda: nn.layer_norm(jnp.ones((2, 3)), jnp.ones(3), jnp.zeros(3), eps=0.0), "eps.*0.0"),
        (lambda: nn.layer_norm(jnp.ones((2, 3)), jnp.ones(4), jnp.zeros(4)), r"\(3,\)"),
        (lambda: nn.uniform(0.0), "scale.*0.0"),
        (lambda: nn.orthogonal(-1.0), "gain.*-1.0"),
        (lambda: nn.fan_in_uniform(KEY, (4,)), "fan_in"),
        (lambda: nn.fan_in_uniform(KEY, (4,), fan_in=0), "fan_in.*0"),
        (lambda: nn.fan_in_uniform(KEY, (4, -2)), r"\(4, -2\)"),
        (lambda: nn.glorot_uniform(KEY, (4,)), r"2-D.*\(4,\)"),
        (lambda: nn.orthogonal(1.0)(KEY, (2, 3, 4)), r"2-D.*\(2, 3, 4\)"),
        (lambda: nn.lstm_init(KEY, 3, 0), "hidden_size.*0"),
        (lambda: nn.lstm_init(KEY, -3, 4), "input_size.*-3"),
        (lambda: nn.lstm_initial_state(2.5), "hidden_size.*2.5"),
        (lambda: nn.lstm_cell(nn.lstm_init(KEY, 3, 4), nn.lstm_initial_state(4), jnp.ones((2, 3))), r"vmap.*\(2, 3\)"),
        (lambda: nn.lstm_cell(nn.lstm_init(KEY, 3, 4), nn.lstm_initial_state(5), jnp.ones(3)), r"carry.*\(5,\)"),
        (lambda: nn.lstm_unroll(nn.lstm_init(KEY, 3, 4), nn.lstm_initial_state(4), jnp.ones((6, 3)),
                                jnp.zeros(5, bool)), r"resets.*\(6,\).*\(5,\)"),
        (lambda: nn.lstm_unroll(nn.lstm_init(KEY, 3, 4), nn.lstm_initial_state(4), jnp.ones((6, 3)),
                                jnp.zeros(6)), "bool.*float32"),
        (lambda: nn.lstm_unroll(nn.lstm_init(KEY, 3, 4), nn.lstm_initial_state(4), jnp.ones(3)), r"\(T, in\).*\(3,\)"),
    ],
)
def test_invalid_inputs_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _lapack_operand_ranks(jaxpr, names=("qr", "geqrf", "svd", "gesdd")):
    """Ranks of the operands of LAPACK-backed primitives anywhere in ``jaxpr`` (scan bodies too)."""
    ranks = []
    for eqn in jaxpr.eqns:
        if any(n in eqn.primitive.name for n in names):
            ranks += [v.aval.ndim for v in eqn.invars]
        for sub in jax.extend.core.jaxprs_in_params(eqn.params):
            ranks += _lapack_operand_ranks(sub, names)
    return ranks


def test_lapack_calls_see_one_matrix_under_vmap_with_the_batched_numbers():
    """A batched LAPACK call on XLA:CPU fans out into the thread pool it runs on and can hang the
    process (lepjax.linalg); under vmap lepjax's qr / pinv call LAPACK once per matrix, with the
    numbers of the batched call, and so does every orthogonal initialiser."""
    from lepjax import linalg
    from lepjax.nn import orthogonal

    a = jax.random.normal(jax.random.key(1), (3, 2, 9, 4))
    for f, ref in ((linalg.qr, jnp.linalg.qr), (linalg.pinv, jnp.linalg.pinv)):
        batched = jax.vmap(jax.vmap(f))
        assert _lapack_operand_ranks(jax.make_jaxpr(batched)(a).jaxpr) == [2]  # one 2-D matrix per call
        assert _lapack_operand_ranks(jax.make_jaxpr(ref)(a).jaxpr) == [4]  # what plain jnp would batch
        for x, y in zip(jax.tree.leaves(jax.jit(batched)(a)), jax.tree.leaves(jax.jit(ref)(a))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    init = orthogonal(1.0)
    keys = jax.random.split(jax.random.key(0), 4)
    lanes = jax.vmap(lambda k: init(k, (17, 64)))
    assert _lapack_operand_ranks(jax.make_jaxpr(lanes)(keys).jaxpr) == [2]
    np.testing.assert_array_equal(np.asarray(jax.jit(lanes)(keys)), np.stack([np.asarray(init(k, (17, 64))) for k in keys]))
