"""Replay ring (one observation per transition, several streams, float16 storage, validation) and the
running normaliser (numpy's moments, merged batches, validation)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import normalize, replay

# --------------------------------------------------------------------------- replay


def _all_pairs(buf, n=4000, seed=0):
    """Many sampled transitions, as numpy."""
    per = buf.capacity
    keys = jax.random.split(jax.random.key(seed), -(-n // per))
    b = jax.jit(jax.vmap(lambda k: replay.sample(k, buf, per)))(keys)
    return {f: np.asarray(getattr(b, f)).reshape((-1,) + getattr(b, f).shape[2:])
            for f in ("obs", "action", "reward", "next_obs", "terminated", "truncated")}


def test_replay_ring_overwrites_oldest_and_rebuilds_next_obs():
    """One stream: obs i, continuous next obs i + 1, except a time-limit cut after i = 4 (true final obs
    99, then a reset to 0) and a termination after i = 7; the ring of 5 keeps the newest 5."""
    buf = replay.init(5, 2, 1, episode_length=2)
    seq = [0, 1, 2, 3, 4, 0, 1, 2, 3]  # obs of the 9 steps: reset after step 4
    for i, o in enumerate(seq):
        trunc, term = i == 4, i == 7
        nxt = 99.0 if trunc else (seq[i + 1] if i + 1 < len(seq) else o + 1)
        buf = replay.add(buf, jnp.full(2, o, jnp.float32), jnp.full(1, -i, jnp.float32), float(i),
                         jnp.full(2, nxt, jnp.float32), term, trunc)
    assert buf.capacity == 5 and int(buf.pos) == 4 and int(buf.size) == 5
    np.testing.assert_array_equal(np.asarray(buf.obs[:, 0]), [0, 1, 2, 3, 4])  # slots 0-3: steps 5-8, slot 4: step 4
    b = _all_pairs(buf)
    steps = -b["action"][:, 0]
    assert set(np.unique(steps)) == {4, 5, 6, 7}  # the newest (step 8) has no next obs yet: never drawn
    want_next = {4: 99.0, 5: 1.0, 6: 2.0, 7: 3.0}
    np.testing.assert_array_equal(b["next_obs"][:, 0], [want_next[int(t)] for t in steps])
    np.testing.assert_array_equal(b["truncated"], steps == 4)
    np.testing.assert_array_equal(b["terminated"], steps == 7)
    np.testing.assert_array_equal(b["reward"], steps)


def test_replay_streams_keep_their_own_next_obs_and_sample_uniformly():
    """S = 3 streams written together over a wrapping ring: every sampled transition's next obs is its
    own stream's next one (or its own stored final obs after a cut), and every slot is equally likely."""
    S, C, L = 3, 12, 2
    buf = replay.init(C, 2, 1, streams=S, episode_length=L)
    add = jax.jit(replay.add_batch)
    t = np.zeros(S)
    for step in range(9):
        obs = np.stack([np.arange(S) * 100 + t, np.full(S, step)], -1).astype(np.float32)
        trunc = (t == L - 1) & (np.arange(S) != 1)  # streams 0 and 2 cut every L steps, stream 1 never
        nxt_t = np.where(trunc, 0, t + 1)
        final = np.stack([np.arange(S) * 100 + 50 + step, np.full(S, -1)], -1).astype(np.float32)
        cont = np.stack([np.arange(S) * 100 + nxt_t, np.full(S, step + 1)], -1).astype(np.float32)
        nxt = np.where(trunc[:, None], final, cont)
        buf = add(buf, obs, np.full((S, 1), step, np.float32), np.zeros(S, np.float32), nxt, np.zeros(S, bool), trunc)
        t = nxt_t
    assert int(buf.size) == C and int(buf.pos) == (9 * S) % C
    b = _all_pairs(buf, 20000)
    stream, step = (b["obs"][:, 0] // 100).astype(int), b["obs"][:, 1]
    assert set(np.unique(step)) == {5, 6, 7}  # 4 steps kept per stream, the newest never drawn
    cut = b["truncated"]
    np.testing.assert_array_equal(b["next_obs"][cut, 0], stream[cut] * 100 + 50 + step[cut])
    np.testing.assert_array_equal(b["next_obs"][~cut, 1], step[~cut] + 1)
    np.testing.assert_array_equal(b["next_obs"][~cut, 0] // 100, stream[~cut])
    _, counts = np.unique(b["obs"], axis=0, return_counts=True)
    assert len(counts) == 9 and np.all(np.abs(counts / len(step) - 1 / 9) < 0.015)


def test_replay_float16_storage():
    buf = replay.init(8, 2, 1, dtype="float16")
    assert buf.obs.dtype == jnp.float16 and buf.action.dtype == jnp.float16 and buf.reward.dtype == jnp.float32
    x = np.float32(2.0 + 3e-4)
    for i in range(3):
        buf = replay.add(buf, jnp.full(2, x), jnp.full(1, 0.3), 1.0 + 1e-6, jnp.full(2, x), False, False)
    b = _all_pairs(buf, 16)
    assert b["obs"].dtype == np.float32 and b["reward"][0] == np.float32(1.0 + 1e-6)
    np.testing.assert_allclose(b["obs"], np.float16(x), rtol=0)  # rounded to 11 significant bits
    assert abs(b["obs"][0, 0] - x) < 2e-3 and abs(b["action"][0, 0] - 0.3) < 3e-4
    assert replay.bytes_per_transition(17, 7, "float16") == 55 and replay.bytes_per_transition(17, 7) == 103


def test_replay_validation():
    with pytest.raises(ValueError, match="smaller than the batch"):
        replay.sample(jax.random.key(0), replay.init(8, 2, 1), 16)
    with pytest.raises(ValueError, match="capacity"):
        replay.init(0, 2, 1)
    with pytest.raises(ValueError, match="multiple of streams"):
        replay.init(10, 2, 1, streams=3)
    with pytest.raises(ValueError, match="dtype"):
        replay.init(10, 2, 1, dtype="bfloat16")
    with pytest.raises(ValueError, match="expected obs"):
        replay.add(replay.init(4, 2, 1), jnp.zeros(3), jnp.zeros(1), 0.0, jnp.zeros(3), False)
    with pytest.raises(ValueError, match=r"expected obs/next_obs \(2, 2\)"):
        replay.add_batch(replay.init(4, 2, 1, streams=2), np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3),
                         np.zeros((3, 2)), np.zeros(3, bool), np.zeros(3, bool))


# --------------------------------------------------------------------------- normaliser


def test_running_mean_std_matches_numpy_and_merges():
    rng = np.random.default_rng(0)
    data = rng.normal([1.0, -2.0, 5.0], [0.5, 2.0, 3.0], size=(600, 3)).astype(np.float32)
    rms = normalize.init((3,), epsilon=1e-4)
    for chunk in np.split(data, [50, 51, 400]):
        rms = normalize.update(rms, chunk)
    np.testing.assert_allclose(rms.mean, data.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(rms.var, data.var(0), rtol=1e-3)
    np.testing.assert_allclose(rms.count, 600 + 1e-4, rtol=1e-6)
    merged = normalize.merge(normalize.from_batch(data[:100]), normalize.from_batch(data[100:]))
    np.testing.assert_allclose(merged.mean, data.mean(0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(merged.var, data.var(0), rtol=1e-4)
    x = normalize.normalize(rms, data, clip=5.0)
    np.testing.assert_allclose(x, np.clip((data - data.mean(0)) / data.std(0), -5, 5), rtol=1e-3, atol=1e-3)
    far = normalize.normalize(rms, jnp.array([1e3, 1e3, -1e3]), clip=5.0)
    np.testing.assert_array_equal(far, [5.0, 5.0, -5.0])
    # DDPG form: the variance floor 1e-2 (std >= 0.1) of Baselines' mpi_running_mean_std.
    const = normalize.update(normalize.init((1,), normalize.DDPG_RMS_EPSILON), np.ones((1000, 1), np.float32))
    np.testing.assert_allclose(normalize.normalize(const, jnp.array([2.0]), eps=0.0, min_var=1e-2), [10.0], rtol=1e-2)


def test_normalizer_validation():
    with pytest.raises(ValueError, match="epsilon"):
        normalize.init((2,), epsilon=0.0)
    with pytest.raises(ValueError, match="shape"):
        normalize.update(normalize.init((2,)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="clip"):
        normalize.normalize(normalize.init((2,)), jnp.zeros(2), clip=-1.0)
