"""``lepjax.runtime.sharding``: lanes sharded over devices give the one-device results.

The multi-device test runs in a subprocess with ``--xla_force_host_platform_device_count=2`` (the
device count is fixed when jax creates its CPU backend, so it cannot change inside this process);
it trains tiny DDPG with 3 lanes (padded to 4) over 2 devices and on one device, and reports facts
as JSON that the test checks here. The persistent compilation cache (``LEPJAX_CACHE_DIR``, set by
conftest) is passed on.

Exactness: the sharded run is bitwise equal to the one-device run. (It was not, by 1 ulp, while
``lepjax.normalize`` divided by ``sqrt``: XLA optimises the partitioned program separately and
rewrote ``a / sqrt(b)`` into ``a * rsqrt(b)`` in one program only; ``normalize`` now multiplies by an
explicit ``rsqrt``.) A small program (a layer forward + gradient + an Adam-like step, with a typed
key) is checked bit for bit too.
"""
import inspect
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.runtime import sharding

ROOT = Path(__file__).resolve().parents[1]


def _tree3():
    return {
        "x": jnp.arange(6.0).reshape(3, 2),
        "key": jax.random.split(jax.random.key(0), 3),
        "n": (jnp.array([1, 2, 3], jnp.int32),),
    }


def _leaves_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# --------------------------------------------------------------------------- pad / unpad / errors


def test_pad_lanes_duplicates_lane0_and_unpad_drops_it():
    tree = _tree3()
    padded, n = sharding.pad_lanes(tree, 2)
    assert n == 3 and sharding.lane_count(padded) == 4
    assert jax.dtypes.issubdtype(padded["key"].dtype, jax.dtypes.prng_key)
    _leaves_equal(jax.tree.map(lambda x: x[3], padded), jax.tree.map(lambda x: x[0], tree))
    _leaves_equal(sharding.unpad(padded, n), tree)
    padded8, n8 = sharding.pad_lanes(tree, 8)
    assert n8 == 3 and sharding.lane_count(padded8) == 8
    _leaves_equal(jax.tree.map(lambda x: x[3:], padded8), jax.tree.map(lambda x: jnp.repeat(x[:1], 5, 0), tree))
    same, n1 = sharding.pad_lanes(tree, 3)  # divides already: unchanged
    assert same is tree and n1 == 3
    assert sharding.unpad(tree, 3) is tree
    assert sharding.pad_lanes(tree, 1)[0] is tree


def test_lane_errors_are_clear():
    tree = _tree3()
    with pytest.raises(ValueError, match="3 lanes do not divide evenly over 2 devices.*pad_lanes"):
        sharding.check_divisible(tree, 2)
    assert sharding.check_divisible(tree, 3) == 3
    with pytest.raises(ValueError, match="disagree on the lane count"):
        sharding.lane_count({"a": jnp.zeros(3), "b": jnp.zeros((4, 2))})
    with pytest.raises(ValueError, match="scalar leaf"):
        sharding.lane_count({"a": jnp.zeros(3), "b": jnp.float32(1.0)})
    with pytest.raises(ValueError, match="no array leaves"):
        sharding.lane_count({})
    with pytest.raises(ValueError, match="n_devices"):
        sharding.pad_lanes(tree, 0)
    with pytest.raises(ValueError, match="exceeds"):
        sharding.unpad(tree, 4)
    with pytest.raises(ValueError, match="1-D mesh"):
        sharding.lane_sharding(jax.sharding.Mesh(np.array(jax.devices()[:1]).reshape(1, 1), ("a", "b")))
    with pytest.raises(ValueError, match="static and donated"):
        sharding.lane_parallel(lambda x: x, static_argnums=0, donate_argnums=0)


# --------------------------------------------------------------------------- one device


def _mlp_step(key, x, w, scale):
    """A lane: forward, gradient and an Adam-like update, with a typed key (also used in the subprocess)."""
    noise = jax.random.normal(key, x.shape)

    def loss(w):
        h = jnp.tanh((x + noise) @ w)
        return jnp.mean((h - jnp.mean(h, -1, keepdims=True)) ** 2)

    val, g = jax.value_and_grad(loss)(w)
    w = w - scale * g / (jnp.sqrt(g * g) + 1e-8)
    return {"w": w, "loss": val, "key": jax.random.split(key)[0]}


def _mlp_args(n):
    keys = jax.random.split(jax.random.key(1), n)
    x = jax.random.normal(jax.random.key(2), (n, 5, 4))
    w = jax.random.normal(jax.random.key(3), (n, 4, 4))
    return keys, x, w


def test_one_device_is_plain_jit_vmap_compiled_once():
    mesh = sharding.lane_mesh(jax.devices()[:1])
    f = sharding.lane_parallel(_mlp_step, mesh, static_argnums=3)
    args = _mlp_args(3)
    out = f(*args, 0.1)
    _leaves_equal(out, jax.jit(jax.vmap(lambda k, x, w: _mlp_step(k, x, w, 0.1)))(*args))
    assert out["w"].shape == (3, 4, 4) and out["w"].sharding.device_set == {jax.devices()[0]}
    f(*args, 0.1)
    assert f.cache_size() == 1  # one program per shape and static value
    f(*_mlp_args(5), 0.1)
    f(*args, 0.2)
    assert f.cache_size() == 3


def test_donation_consumes_the_argument_and_survives_aliased_leaves():
    mesh = sharding.lane_mesh(jax.devices()[:1])
    step = sharding.lane_parallel(lambda s: jax.tree.map(lambda v: v + 1, s), mesh, donate_argnums=0)
    x = jnp.arange(4.0)
    out = step({"a": x, "b": x})  # the same buffer twice: copied first (XLA would abort otherwise)
    np.testing.assert_array_equal(out["a"], np.arange(4.0) + 1)
    np.testing.assert_array_equal(out["b"], np.arange(4.0) + 1)
    again = step(out)
    np.testing.assert_array_equal(again["a"], np.arange(4.0) + 2)
    assert out["a"].is_deleted()  # donated: its buffer now holds ``again``


def test_device_summary():
    info = sharding.device_summary()
    assert info["platform"] == jax.devices()[0].platform and info["device_count"] == len(jax.devices())
    assert len(info["device_kinds"]) == info["device_count"] == len(info["memory"])
    assert info["host_peak_rss_bytes"] > 0


# --------------------------------------------------------------------------- two devices (subprocess)

SCRIPT = textwrap.dedent('''
    import json, sys
    import lepjax  # first: lepjax's XLA flags join the forced device count
    import jax
    import numpy as np
    from lepjax.runtime import sharding
    from lepjax.agents import ddpg
    from lepjax.envs import PointMassEnv
    from lepjax.exploration import stack_params
    import jax.numpy as jnp

    # HELPERS

    assert len(jax.devices()) == 2, jax.devices()
    facts = {"n_devices": len(jax.devices())}

    def diff(a, b):
        la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
        assert len(la) == len(lb)
        worst, bitwise = 0.0, True
        for x, y in zip(la, lb):
            if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
                x, y = jax.random.key_data(x), jax.random.key_data(y)
            x, y = np.asarray(x), np.asarray(y)
            assert x.shape == y.shape, (x.shape, y.shape)
            bitwise &= bool(np.array_equal(x, y, equal_nan=True))
            if x.size and np.issubdtype(x.dtype, np.floating):
                fin = np.isfinite(x) & np.isfinite(y)
                assert np.array_equal(np.isnan(x), np.isnan(y))
                err = np.abs(x[fin] - y[fin]) / np.maximum(np.abs(y[fin]), 1.0)  # absolute below 1, relative above
                worst = max(worst, float(np.max(err, initial=0.0)))
        return {"bitwise": bitwise, "max_diff": worst}

    def placement(tree):
        # per leaf: lane-sharded / replicated, number of devices, lanes per shard
        def kind(x):
            spec = tuple(getattr(x.sharding, "spec", ()))
            if spec[:1] == ("lanes",) and all(a is None for a in spec[1:]):
                return "lanes"
            return "replicated" if x.sharding.is_fully_replicated else str(spec)
        return sorted({(kind(x), len(x.sharding.device_set), tuple(sorted({s.data.shape[0] for s in x.addressable_shards})))
                       for x in jax.tree.leaves(tree)})

    one, two = sharding.lane_mesh(jax.devices()[:1]), sharding.lane_mesh()
    try:
        sharding.shard_lanes({"x": np.zeros((3, 2))}, two)
    except ValueError as e:
        facts["shard_error"] = str(e)

    # small program: bitwise, padded (3 -> 4) and unpadded again
    args = _mlp_args(3)
    a = sharding.lane_parallel(_mlp_step, one, static_argnums=3)(*args, 0.1)
    b = sharding.lane_parallel(_mlp_step, two, static_argnums=3)(*args, 0.1)
    facts["small"] = diff(a, b)
    facts["small_unpadded_placement"] = placement(b)

    # tiny DDPG (test_agents' TINY_DDPG), 3 lanes
    tiny = dict(hidden=(16, 16), batch_size=16, replay_capacity=64, rollout_steps=20, train_steps=10,
                total_steps=80, eval_every=40, eval_episodes=2, param_noise_interval=5)
    cfg = ddpg.make_config("baselines", exploration="param_noise", **tiny)
    env = PointMassEnv()
    trainer = ddpg.make_train(cfg, env)
    keys = jax.random.split(jax.random.key(0), 3)
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.key(3), 3))
    hps = stack_params([ddpg.make_hparams(cfg, noise={"sigma": s}) for s in (0.1, 0.2, 0.3)])

    out1 = sharding.lane_parallel(trainer.train, one)(keys, params, hps)
    out2p = sharding.lane_parallel(trainer.train, two, keep_padded=True)(keys, params, hps)
    out2 = sharding.unpad(out2p, 3)
    facts["one_device_placement"] = placement(out1)
    facts["train_padded_placement"] = placement(out2p)
    facts["train"] = diff(out1, out2)
    facts["train_params"] = diff(out1.params, out2.params)
    facts["train_curve"] = diff(out1.curve, out2.curve)
    facts["curve"] = np.asarray(out2.curve).tolist()
    facts["pad_lane_is_lane0"] = diff(jax.tree.map(lambda x: x[3], out2p), jax.tree.map(lambda x: x[0], out2p))

    # chunked: the state stays padded and sharded across calls, donated
    init = sharding.lane_parallel(trainer.init, two, keep_padded=True)
    chunk = sharding.lane_parallel(trainer.train_chunk, two, static_argnums=1, donate_argnums=0, keep_padded=True)
    state = init(keys, params, hps)
    half, m1 = chunk(state, cfg.n_cycles // 2)
    facts["donated"] = bool(state.buffer.obs.is_deleted())
    final, m2 = chunk(half, cfg.n_cycles // 2)
    facts["chunk_cache_size"] = chunk.cache_size()
    facts["state_placement"] = placement(final)
    facts["metrics_placement"] = placement(m2)
    facts["chunk_vs_train"] = diff(sharding.unpad(ddpg.params_of(final), 3), out2.params)
    facts["chunk_curve_vs_train"] = diff(sharding.unpad(final.curve, 3), out2.curve)
    facts["summary"] = sharding.device_summary()
    print("FACTS " + json.dumps(facts))
''')


def _two_device_env():
    env = dict(os.environ)
    flags = re.sub(r"--xla_force_host_platform_device_count=\S+", "", env.get("XLA_FLAGS", ""))
    env["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count=2").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    assert env.get("LEPJAX_CACHE_DIR")  # conftest: the subprocess shares the persistent cache
    return env


@pytest.fixture(scope="module")
def two_device_facts(tmp_path_factory):
    script = tmp_path_factory.mktemp("sharding") / "two_devices.py"
    helpers = inspect.getsource(_mlp_step) + "\n\n" + inspect.getsource(_mlp_args)
    script.write_text(SCRIPT.replace("# HELPERS", helpers))
    proc = subprocess.run([sys.executable, str(script)], env=_two_device_env(),
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("FACTS ")]
    assert proc.returncode == 0 and lines, f"rc {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return json.loads(lines[-1][len("FACTS "):])


def test_two_devices_are_seen_with_lepjax_flags(two_device_facts):
    f = two_device_facts
    assert f["n_devices"] == 2 and f["summary"]["device_count"] == 2 and f["summary"]["platform"] == "cpu"
    assert "3 lanes do not divide evenly over 2 devices" in f["shard_error"]


def test_sharded_small_program_is_bitwise(two_device_facts):
    f = two_device_facts
    assert f["small"]["bitwise"], f["small"]
    # 3 lanes padded to 4 and cut back: an uneven block cannot stay lane-sharded, so replicated
    assert f["small_unpadded_placement"] == [["replicated", 2, [3]]]


def test_sharded_ddpg_equals_one_device(two_device_facts):
    f = two_device_facts
    print("sharded vs one device:", {k: f[k] for k in ("train", "train_params", "train_curve")})
    # bitwise (see the module docstring)
    assert f["train"]["bitwise"], f["train"]
    curve = np.asarray(f["curve"])
    assert curve.shape == (3, 2) and np.all(np.isfinite(curve)) and len(set(curve[:, -1])) == 3
    assert f["one_device_placement"] == [["replicated", 1, [3]]]  # one device, 3 lanes
    # the padded outputs: every leaf split over both devices, 2 lanes each
    assert f["train_padded_placement"] == [["lanes", 2, [2]]]
    assert f["pad_lane_is_lane0"]["bitwise"]  # the padding lane reran lane 0 on the other device


def test_chunked_state_stays_sharded_and_is_donated(two_device_facts):
    f = two_device_facts
    assert f["state_placement"] == [["lanes", 2, [2]]]
    assert f["metrics_placement"] == [["lanes", 2, [2]]]
    assert f["chunk_cache_size"] == 1  # compiled once for both chunk calls
    assert f["donated"]
    # chunked vs one call: different programs, the tolerance of test_agents' chunk test
    assert f["chunk_vs_train"]["max_diff"] <= 1e-5 and f["chunk_curve_vs_train"]["max_diff"] <= 1e-5
