"""lepjax.optim: Adam against a numpy reference, clipping, L2, chain, schedules, vmapped learning rates."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import optim

N_STEPS = 6


def _tree(rng):
    return {"a": rng.normal(size=(3,)).astype(np.float32), "b": [rng.normal(size=(2, 2)).astype(np.float32)]}


def _np_adam(grads_seq, lr, b1, b2, eps, eps_hat=False):
    """Kingma & Ba 2015 Algorithm 1 on flat float64 arrays; returns the update of every step."""
    m = np.zeros_like(grads_seq[0], np.float64)
    v = np.zeros_like(m)
    out = []
    for t, g in enumerate(grads_seq, start=1):
        g = g.astype(np.float64)
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g * g
        lr_t = lr(t - 1) if callable(lr) else lr
        if eps_hat:
            out.append(-lr_t * np.sqrt(1 - b2**t) / (1 - b1**t) * m / (np.sqrt(v) + eps))
        else:
            out.append(-lr_t * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + eps))
    return out, m, v


def _flat(tree):
    return np.concatenate([np.ravel(x) for x in jax.tree_util.tree_leaves(tree)])


@pytest.mark.parametrize("eps_hat", [False, True])
def test_adam_matches_numpy_reference(eps_hat):
    rng = np.random.default_rng(0)
    params = _tree(rng)
    grads_seq = [jax.tree_util.tree_map(lambda x: x * 10.0**k, _tree(rng)) for k in range(-2, N_STEPS - 2)]
    lr, b1, b2, eps = 0.05, 0.8, 0.99, 0.1  # eps large so its placement (eps_hat) matters
    opt = optim.adam(lr, b1=b1, b2=b2, eps=eps, eps_hat=eps_hat)
    state = opt.init(params)
    update = jax.jit(opt.update)
    ref, m_ref, v_ref = _np_adam([_flat(g) for g in grads_seq], lr, b1, b2, eps, eps_hat)
    for k, g in enumerate(grads_seq):
        upd, state = update(g, state)
        assert jax.tree_util.tree_structure(upd) == jax.tree_util.tree_structure(params)
        np.testing.assert_allclose(_flat(upd), ref[k], rtol=2e-5, atol=1e-8)
    assert int(state.count) == N_STEPS
    np.testing.assert_allclose(_flat(state.mu), m_ref, rtol=1e-5)
    np.testing.assert_allclose(_flat(state.nu), v_ref, rtol=1e-5)
    # the two eps conventions differ on this data, so each reference really pins one of them
    other, _, _ = _np_adam([_flat(g) for g in grads_seq], lr, b1, b2, eps, not eps_hat)
    assert not np.allclose(other[0], ref[0], rtol=1e-3)


def test_adam_first_step_is_lr_times_sign():
    """With bias correction and eps -> 0 the first update is -lr * sign(g), whatever |g|."""
    g = {"x": jnp.array([1e-3, -5.0, 200.0])}
    opt = optim.adam(1e-2, eps=1e-12)
    upd, _ = opt.update(g, opt.init(g))
    np.testing.assert_allclose(upd["x"], [-1e-2, 1e-2, -1e-2], rtol=1e-5)


def _run_lane(lr, x0):
    """5 Adam steps on f(x) = sum((x - 1)^2 * [1, 10]); returns the final x."""
    opt = optim.adam(lr)

    def body(carry, _):
        x, s = carry
        g = jax.grad(lambda y: jnp.sum((y - 1.0) ** 2 * jnp.array([1.0, 10.0])))(x)
        u, s = opt.update(g, s, x)
        return (optim.apply_updates(x, u), s), None

    (x, s), _ = jax.lax.scan(body, (x0, opt.init(x0)), None, length=5)
    return x, s


def test_adam_learning_rate_array_under_vmap():
    lrs = jnp.array([1e-3, 3e-2, 0.3], jnp.float32)
    x0 = jnp.array([[0.0, 3.0], [2.0, -1.0], [5.0, 0.5]], jnp.float32)
    xs, states = jax.jit(jax.vmap(_run_lane))(lrs, x0)
    assert states.count.shape == (3,)
    for i in range(3):
        alone, _ = _run_lane(float(lrs[i]), x0[i])
        np.testing.assert_allclose(xs[i], alone, rtol=1e-6, atol=1e-7)
    moved = np.abs(np.asarray(xs - x0))
    assert moved[0].max() < moved[1].max() < moved[2].max()  # lanes really used different rates


def test_adam_schedule_evaluated_before_increment():
    sched = optim.linear_schedule(0.1, 0.0, 4)
    opt = optim.adam(sched, eps=1e-6)
    rng = np.random.default_rng(1)
    grads_seq = [rng.normal(size=(3,)).astype(np.float32) for _ in range(N_STEPS)]
    ref, _, _ = _np_adam(grads_seq, lambda c: 0.1 * max(0.0, 1 - c / 4), 0.9, 0.999, 1e-6)
    state = opt.init(jnp.zeros(3))
    for k, g in enumerate(grads_seq):
        u, state = opt.update(jnp.asarray(g), state)
        np.testing.assert_allclose(u, ref[k], rtol=2e-5, atol=1e-9)
    assert np.all(np.asarray(u) == 0.0)  # steps past the end use lr 0


def test_global_norm_and_apply_updates():
    tree = {"a": jnp.array([3.0]), "b": (jnp.array([[4.0, 12.0]]),)}
    assert float(optim.global_norm(tree)) == pytest.approx(13.0)
    assert float(optim.global_norm({})) == 0.0
    p = {"w": jnp.ones((2,), jnp.float32)}
    out = optim.apply_updates(p, {"w": jnp.array([0.5, -1.0], jnp.float32)})
    np.testing.assert_array_equal(out["w"], [1.5, 0.0])
    assert out["w"].dtype == jnp.float32


def test_clip_by_global_norm():
    g = {"a": jnp.array([3.0]), "b": jnp.array([0.0, 4.0])}  # norm 5
    clip = optim.clip_by_global_norm(1.0)
    out, state = clip.update(g, clip.init(g))
    np.testing.assert_allclose(out["a"], [0.6], rtol=1e-6)
    np.testing.assert_allclose(out["b"], [0.0, 0.8], rtol=1e-6)
    assert float(optim.global_norm(out)) == pytest.approx(1.0, rel=1e-6)
    big, _ = optim.clip_by_global_norm(10.0).update(g, ())
    np.testing.assert_array_equal(big["a"], g["a"])  # below the threshold: untouched
    zero, _ = jax.jit(clip.update)(jax.tree_util.tree_map(jnp.zeros_like, g), ())
    assert np.all(np.isfinite(_flat(zero))) and np.all(_flat(zero) == 0.0)


def _net():
    return [
        {"w": jnp.full((2, 3), 2.0), "b": jnp.full((3,), 5.0), "ln_scale": jnp.ones((3,)), "ln_bias": jnp.ones((3,))},
        {"w": jnp.full((3, 1), -4.0), "b": jnp.full((1,), 7.0)},
    ]


def test_add_l2_weights_only():
    params = _net()
    grads = jax.tree_util.tree_map(lambda x: jnp.full_like(x, 0.5), params)
    l2 = optim.add_l2(1e-2)
    out, _ = jax.jit(l2.update)(grads, l2.init(params), params)
    np.testing.assert_allclose(out[0]["w"], 0.5 + 1e-2 * 2.0, rtol=1e-6)
    np.testing.assert_allclose(out[1]["w"], 0.5 - 1e-2 * 4.0, rtol=1e-6)
    for name in ("b", "ln_scale", "ln_bias"):
        np.testing.assert_array_equal(out[0][name], grads[0][name])
    np.testing.assert_array_equal(out[1]["b"], grads[1]["b"])
    # custom predicate on the path: regularise the first layer's weight only
    first_only = optim.add_l2(1.0, predicate=lambda path, leaf: path == (0, "w"))
    out, _ = first_only.update(grads, (), params)
    np.testing.assert_allclose(out[0]["w"], 2.5)
    np.testing.assert_array_equal(out[1]["w"], grads[1]["w"])
    # equals the gradient of loss + coef/2 * sum(w^2) over the weights
    def loss(p):
        return jnp.sum(p[0]["b"]) + 0.5 * 1e-2 * (jnp.sum(p[0]["w"] ** 2) + jnp.sum(p[1]["w"] ** 2))

    direct = jax.grad(loss)(params)
    via, _ = l2.update(jax.grad(lambda p: jnp.sum(p[0]["b"]))(params), (), params)
    np.testing.assert_allclose(_flat(via), _flat(direct), rtol=1e-6)


def test_chain_equals_sequential():
    params = _net()
    rng = np.random.default_rng(2)
    grads = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.normal(size=x.shape), jnp.float32), params)
    parts = (optim.add_l2(0.1), optim.clip_by_global_norm(0.5), optim.adam(1e-3))
    opt = optim.chain(*parts)
    state = opt.init(params)
    assert isinstance(state, tuple) and len(state) == 3
    manual_states = [t.init(params) for t in parts]
    for _ in range(3):
        out, state = opt.update(grads, state, params)
        u = grads
        for i, t in enumerate(parts):
            u, manual_states[i] = t.update(u, manual_states[i], params)
        np.testing.assert_allclose(_flat(out), _flat(u), rtol=1e-6)
    mid, _ = parts[1].update(parts[0].update(grads, (), params)[0], ())
    assert float(optim.global_norm(mid)) == pytest.approx(0.5, rel=1e-5)  # the clip really fired
    assert int(state[2].count) == 3


def test_linear_schedule():
    s = optim.linear_schedule(3e-4, 0.0, 10)
    for c, want in [(0, 3e-4), (5, 1.5e-4), (9, 3e-5), (10, 0.0), (25, 0.0)]:
        assert float(s(c)) == pytest.approx(want, abs=1e-10)
    vals = jax.jit(jax.vmap(s))(jnp.arange(12, dtype=jnp.int32))
    np.testing.assert_allclose(vals, 3e-4 * np.clip(1 - np.arange(12) / 10, 0, 1), rtol=1e-5, atol=1e-10)
    up = optim.linear_schedule(1.0, 3.0, 4)
    assert float(up(2)) == pytest.approx(2.0)


def test_traced_hyperparameters_are_accepted():
    g = jnp.array([1.0, -2.0])

    @jax.jit
    def f(lr, coef, max_norm):
        opt = optim.chain(optim.add_l2(coef), optim.clip_by_global_norm(max_norm), optim.adam(lr))
        return opt.update(g, opt.init(g), g)[0]

    out = f(0.1, 0.0, 100.0)
    np.testing.assert_allclose(out, [-0.1, 0.1], rtol=1e-5)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: optim.adam(-1e-3), "learning_rate.*-0.001"),
        (lambda: optim.adam(jnp.array(-0.5)), "learning_rate.*-0.5"),
        (lambda: optim.adam(float("nan")), "learning_rate.*nan"),
        (lambda: optim.adam(jnp.array([1e-3, 1e-2])), r"learning_rate.*shape \(2,\)"),
        (lambda: optim.adam(1e-3, eps=0.0), "eps.*0.0"),
        (lambda: optim.adam(1e-3, eps=-1e-8), "eps.*-1e-08"),
        (lambda: optim.adam(1e-3, b1=1.0), "b1.*1.0"),
        (lambda: optim.adam(1e-3, b2=-0.1), "b2.*-0.1"),
        (lambda: optim.clip_by_global_norm(0.0), "max_norm.*0.0"),
        (lambda: optim.clip_by_global_norm(-2.0), "max_norm.*-2.0"),
        (lambda: optim.add_l2(-1e-2), "coef.*-0.01"),
        (lambda: optim.add_l2(1e-2, predicate="w"), "predicate"),
        (lambda: optim.linear_schedule(3e-4, 0.0, 0), "transition_steps.*0"),
        (lambda: optim.linear_schedule(3e-4, 0.0, 2.5), "transition_steps.*2.5"),
        (lambda: optim.chain(optim.adam(1e-3), "sgd"), "argument 1.*sgd"),
        (lambda: optim.add_l2(1e-2).update({"w": jnp.ones((2, 2))}, ()), "needs params"),
    ],
)
def test_invalid_inputs_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("eps_hat", [False, True])
def test_flatten_adam_is_adam(eps_hat):
    """flatten(adam) computes the same updates as adam leaf by leaf (jitted, over several steps) up to
    XLA's rounding (one vectorised division may differ by an ulp: seen on this CPU, eps_hat=False), with
    its moments held as one vector, and gives updates back in the leaves' shapes and dtypes."""
    rng = np.random.default_rng(3)
    params = {"w": rng.normal(size=(4, 3)).astype(np.float32), "b": rng.normal(size=(3,)).astype(np.float32),
              "deep": [rng.normal(size=(2, 2, 2)).astype(np.float32)]}
    n = sum(np.size(x) for x in jax.tree_util.tree_leaves(params))
    tree_opt, flat_opt = optim.adam(1e-2, eps_hat=eps_hat), optim.flatten(optim.adam(1e-2, eps_hat=eps_hat))
    s_tree, s_flat = tree_opt.init(params), flat_opt.init(params)
    assert s_flat.mu.shape == (n,)
    step_tree, step_flat = jax.jit(tree_opt.update), jax.jit(flat_opt.update)
    for _ in range(N_STEPS):
        grads = jax.tree_util.tree_map(lambda x: rng.normal(size=np.shape(x)).astype(np.float32), params)
        u_tree, s_tree = step_tree(grads, s_tree, params)
        u_flat, s_flat = step_flat(grads, s_flat, params)
        assert jax.tree_util.tree_structure(u_flat) == jax.tree_util.tree_structure(u_tree)
        for a, b in zip(jax.tree_util.tree_leaves(u_tree), jax.tree_util.tree_leaves(u_flat)):
            assert a.shape == b.shape and a.dtype == b.dtype
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-6, atol=0)
        np.testing.assert_allclose(np.asarray(s_flat.nu), _flat(s_tree.nu), rtol=1e-6, atol=0)


def test_flatten_casts_back_and_rejects_non_transforms():
    params = {"a": jnp.ones((2,), jnp.bfloat16), "b": jnp.ones((3,), jnp.float32)}
    opt = optim.flatten(optim.adam(0.1))
    upd, _ = opt.update(jax.tree_util.tree_map(jnp.ones_like, params), opt.init(params), params)
    assert upd["a"].dtype == jnp.bfloat16 and upd["b"].dtype == jnp.float32
    with pytest.raises(ValueError, match="flatten: argument is not a GradientTransformation"):
        optim.flatten(lambda g: g)
