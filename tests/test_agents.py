"""Evaluation, and the DDPG / PPO agents on the point-mass world:
they learn (against the expert), vmap over lanes equals each lane alone, chunked training equals one
call, checkpoints round-trip, bad configs raise ValueError.

Compilation dominates on CPU, so each agent compiles three programs, shared by module fixtures:
the vmapped learning run, the same run for one lane, and half of it as a chunk.
"""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import replay
from lepjax.agents import common, ddpg, ppo
from lepjax.envs import PointMassEnv, PointMassParams, pointmass_expert
from lepjax.evaluation import episode_returns, evaluate
from lepjax.exploration import NOISE_NAMES, param_noise, stack_params
from test_replay import _all_pairs  # the sampled-transitions helper (tests/ is on sys.path)

ENV = PointMassEnv()
# Two easy task instances, the second one the first shifted by (0.1, 0.3) (start-goal distance
# 0.58 m, 40-step episodes): both agents solve them reliably within the CPU budget (the policy must
# learn to turn around at the goal, a sharp function of the position).
INSTANCES = [
    PointMassParams(jnp.array([-0.3, -0.2]), jnp.array([0.2, 0.1])),
    PointMassParams(jnp.array([-0.2, 0.1]), jnp.array([0.3, 0.4])),
]
LANE_PARAMS = stack_params(INSTANCES)
LANE_KEYS = jax.random.split(jax.random.key(1), 2)
LEARN_FRACTION = 0.8  # of the expert's return


def _lane(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _expert_return(p):
    return float(evaluate(ENV, lambda o: pointmass_expert(o, p), jax.random.key(0), p, 1))


def _zero_return(p):
    return float(evaluate(ENV, lambda o: jnp.zeros(1), jax.random.key(0), p, 1))


def _assert_trees_close(a, b, rtol=1e-4, atol=1e-5):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)


def test_evaluation_is_noise_free_mean_of_episodes():
    p = INSTANCES[0]
    rets = episode_returns(ENV, lambda o: pointmass_expert(o, p), jax.random.key(0), p, 3)
    assert rets.shape == (3,)
    np.testing.assert_allclose(rets, rets[0])  # deterministic env and policy
    assert _expert_return(p) > 20 * _zero_return(p)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(ENV, lambda o: jnp.zeros(1), jax.random.key(0), p, 0)


# --------------------------------------------------------------------------- DDPG

DDPG_STEPS = 8000
# A tiny config for the exactness tests (few steps: float differences between programs must not
# have time to grow chaotically); param_noise covers the perturbation + adaptation path under vmap.
TINY_DDPG = dict(hidden=(16, 16), batch_size=16, replay_capacity=64, rollout_steps=20, train_steps=10,
                 total_steps=80, eval_every=40, eval_episodes=2, param_noise_interval=5)
TINY_KEYS = jax.random.split(jax.random.key(0), 3)
TINY_PARAMS = jax.vmap(ENV.sample_params)(jax.random.split(jax.random.key(3), 3))  # 3 task instances


@pytest.fixture(scope="module")
def ddpg_run():
    cfg = ddpg.make_config("baselines", exploration="gaussian", replay_capacity=DDPG_STEPS,
                           total_steps=DDPG_STEPS, eval_every=DDPG_STEPS // 2, eval_episodes=1)
    hps = stack_params([ddpg.make_hparams(cfg, noise={"sigma": s}) for s in (0.3, 0.25)])
    trainer = ddpg.make_train(cfg, ENV)
    out = jax.jit(jax.vmap(trainer.train))(LANE_KEYS, LANE_PARAMS, hps)
    return cfg, trainer, out


@pytest.fixture(scope="module")
def ddpg_tiny():
    cfg = ddpg.make_config("baselines", exploration="param_noise", **TINY_DDPG)
    hps = stack_params([ddpg.make_hparams(cfg, noise={"sigma": s}) for s in (0.1, 0.2, 0.3)])
    trainer = ddpg.make_train(cfg, ENV)
    batched = jax.jit(jax.vmap(trainer.train))(TINY_KEYS, TINY_PARAMS, hps)
    single = jax.jit(trainer.train)
    lanes = [single(TINY_KEYS[i], _lane(TINY_PARAMS, i), _lane(hps, i)) for i in range(3)]
    chunk = jax.jit(trainer.train_chunk, static_argnums=1)
    return cfg, trainer, hps, batched, lanes, chunk


def test_ddpg_learns_pointmass(ddpg_run):
    cfg, trainer, out = ddpg_run
    assert out.curve.shape == (2, cfg.n_evals) and list(trainer.eval_steps) == [4000, 8000]
    for i, p in enumerate(INSTANCES):
        expert, zero, final = _expert_return(p), _zero_return(p), float(out.curve[i, -1])
        print(f"ddpg lane {i}: eval {np.asarray(out.curve[i])} expert {expert:.2f} zero policy {zero:.3f}")
        assert final >= LEARN_FRACTION * expert
        assert final > 10 * zero
    # the learned policy acts deterministically and in range
    a = trainer.act(_lane(out.params, 0), INSTANCES[0].start)
    assert a.shape == (1,) and bool(jnp.all(jnp.abs(a) <= 1))
    assert out.metrics["critic_loss"].shape == (2, cfg.n_cycles)


def test_ddpg_vmap_equals_each_lane_alone(ddpg_tiny):
    cfg, _, _, batched, lanes, _ = ddpg_tiny
    assert batched.curve.shape == (3, cfg.n_evals)
    for i, alone in enumerate(lanes):
        _assert_trees_close(_lane(batched, i), alone)
    assert len({float(b.curve[-1]) for b in lanes}) == 3  # the lanes really differ


def test_ddpg_two_chunks_equal_one_call(ddpg_tiny):
    cfg, trainer, hps, _, lanes, chunk = ddpg_tiny
    state = trainer.init(TINY_KEYS[2], _lane(TINY_PARAMS, 2), _lane(hps, 2))
    half, m1 = chunk(state, cfg.n_cycles // 2)
    assert int(half.env_steps) == cfg.total_steps // 2 and np.isnan(np.asarray(half.curve[1]))
    full, m2 = chunk(half, cfg.n_cycles // 2)
    np.testing.assert_allclose(full.curve, lanes[2].curve, rtol=1e-4, atol=1e-5)
    _assert_trees_close(ddpg.params_of(full), lanes[2].params)
    np.testing.assert_allclose(np.concatenate([m1["eval_return"], m2["eval_return"]]), lanes[2].curve,
                               rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="n_cycles"):
        chunk(half, 3)


def test_ddpg_save_load_roundtrip(ddpg_tiny, tmp_path):
    cfg, trainer, hps, _, _, chunk = ddpg_tiny
    state, _ = chunk(trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), _lane(hps, 0)), cfg.n_cycles // 2)
    path = tmp_path / "ckpt" / "ddpg.npz"
    common.save_state(path, state)
    template = trainer.init(jax.random.key(9), _lane(TINY_PARAMS, 1), _lane(hps, 1))
    loaded = common.load_state(path, like=template)
    assert jax.tree.structure(loaded) == jax.tree.structure(state)
    _assert_trees_close(loaded, state, rtol=0, atol=0)
    assert list(tmp_path.joinpath("ckpt").iterdir()) == [path]  # no temp files left
    # resuming from the loaded state continues exactly
    _assert_trees_close(chunk(loaded, cfg.n_cycles // 2), chunk(state, cfg.n_cycles // 2), rtol=0, atol=0)
    bad = dataclasses.replace(cfg, hidden=(8, 8))
    with pytest.raises(ValueError, match="load_state"):
        common.load_state(path, like=ddpg.make_train(bad, ENV).init(jax.random.key(0), INSTANCES[0], _lane(hps, 0)))


class CountingNoise:
    """A stand-in for LEP: stateful and observation-conditioned, behind the NoiseProcess interface.
    Its state counts the samples since the last reset and sums the observations it was shown."""

    @staticmethod
    def process(action_size):
        from lepjax.exploration import NoiseProcess

        def make_params(scale=0.1):
            return {"scale": jnp.asarray(scale, jnp.float32)}

        def init(key, params):
            return {"n": jnp.zeros((), jnp.int32), "last_t": jnp.zeros((), jnp.int32)}

        def reset(key, state, params):
            return {"n": jnp.zeros((), jnp.int32), "last_t": state["last_t"]}

        def sample(key, state, obs, t, params):
            eps = params["scale"] * jnp.tanh(jnp.sum(obs)) * jnp.ones((action_size,))
            return eps, {"n": state["n"] + 1, "last_t": t}

        return NoiseProcess("counting", action_size, make_params, init, reset, sample)


class LineEnv:
    """Not one of ours: a 1-D point on a line, the protocol only (obs (3,), action (2,), 5 steps)."""

    observation_size, action_size, episode_length = 3, 2, 5

    def reset(self, key, params):
        x = jnp.zeros(()) + params
        return jnp.stack([x, x**2, jnp.ones(())]), (x, jnp.zeros((), jnp.int32))

    def step(self, key, state, action, params):
        x, t = state
        x = x + 0.1 * (action[0] - 0.5 * action[1])
        t = t + 1
        obs = jnp.stack([x, x**2, jnp.ones(())])
        trunc = t >= self.episode_length
        return obs, (x, t), -jnp.abs(x - 1.0), trunc, {"terminated": jnp.array(False), "truncated": trunc}


def test_ddpg_accepts_foreign_env_and_custom_noise_process():
    """A protocol-following env that is not ours, and a LEP-like NoiseProcess object: no agent change."""
    env = LineEnv()
    cfg = ddpg.make_config("baselines", exploration=CountingNoise.process(2), hidden=(8, 8), batch_size=8,
                           replay_capacity=64, rollout_steps=12, train_steps=3, total_steps=24, eval_every=24,
                           eval_episodes=1)
    trainer = ddpg.make_train(cfg, env)
    hp = ddpg.make_hparams(cfg, noise={"scale": 0.2})
    out_state, metrics = jax.jit(lambda k, p, h: trainer.train_chunk(trainer.init(k, p, h), 2))(
        jax.random.key(0), jnp.asarray(0.3), hp)
    assert int(out_state.env_steps) == 24 and np.isfinite(float(out_state.curve[0]))
    # 24 steps = 4 episodes of 5 steps + 4: the state was reset at every episode start, sampled every step
    assert int(out_state.noise_state["n"]) == 24 % 5 == int(out_state.t)
    assert int(out_state.noise_state["last_t"]) == 3
    assert int(metrics["episodes"].sum()) == 4 and int(out_state.buffer.size) == 24
    flags = np.asarray(out_state.buffer.flags)
    assert int(((flags & replay.TRUNCATED) != 0).sum()) == 4 and not ((flags & replay.TERMINATED) != 0).any()
    # the next_obs of a truncated step is the true final obs, not the reset obs
    i = int(np.argmax((flags & replay.TRUNCATED) != 0))
    assert i == 4 and float(out_state.buffer.obs[i + 1, 0]) == pytest.approx(0.3)  # next episode starts at 0.3
    final = out_state.buffer.final_obs[0, int(out_state.buffer.final_slot[i])]
    assert float(final[0]) != pytest.approx(0.3)


def test_ddpg_noise_static_settings_come_from_the_env():
    for name in NOISE_NAMES:
        trainer = ddpg.make_train(ddpg.make_config("baselines", exploration=name), ENV)
        assert trainer.noise.name in (name, "colored")
        params = ddpg.make_hparams(trainer.config).noise
        state = trainer.noise.init(jax.random.key(0), params)
        eps, _ = trainer.noise.sample(jax.random.key(1), state, jnp.zeros(2), jnp.asarray(3), params)
        assert eps.shape == (1,)
        if name in ("pink", "colored"):
            assert state.sequence.shape == (ENV.episode_length, 1)
    assert float(ddpg.make_hparams(ddpg.make_config("baselines")).noise.sigma) == pytest.approx(0.2)


def test_ddpg_num_envs_steps_envs_together_in_order():
    """E envs per lane: per-env state, E transitions per step written env by env into the ring, and
    each env's stream continuous across steps (its next_obs is its next obs unless the episode ended)."""
    E = 3
    cfg = ddpg.make_config("baselines", exploration="ou", **{**TINY_DDPG, "replay_capacity": 300,
                                                              "total_steps": 240, "eval_every": 120}, num_envs=E)
    assert (cfg.cycle_steps, cfg.cycles_per_eval, cfg.n_cycles) == (60, 2, 4)
    trainer = ddpg.make_train(cfg, ENV)
    state = trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), ddpg.make_hparams(cfg, noise={"sigma": 0.3}))
    assert state.obs.shape == (E, 2) and state.t.shape == (E,)
    assert all(x.shape[0] == E for x in jax.tree.leaves(state.noise_state))
    state, m = jax.jit(trainer.train_chunk, static_argnums=1)(state, cfg.n_cycles)
    n = cfg.total_steps
    assert int(state.env_steps) == n == int(state.buffer.size) and int(state.grad_steps) == 4 * cfg.train_steps
    assert np.all(np.isfinite(np.asarray(state.curve))) and m["episodes"].sum() == n // ENV.episode_length
    buf = state.buffer
    obs = np.asarray(buf.obs)[:n].reshape(n // E, E, -1)
    flags = np.asarray(buf.flags)[:n].reshape(n // E, E)
    ended = flags != 0
    assert ended[ENV.episode_length - 1].all() and ended.sum() == n // ENV.episode_length
    np.testing.assert_array_equal(obs[ENV.episode_length], obs[0])  # the reset start
    pairs = _all_pairs(buf, 2000)
    cont = ~(pairs["terminated"] | pairs["truncated"])
    flat = obs.reshape(n, -1)
    pairs_in_ring = {(tuple(flat[j]), tuple(flat[j + E])) for j in range(n - E)}  # an env's next obs: E slots on
    assert cont.sum() > 1000
    assert all((tuple(o), tuple(o2)) in pairs_in_ring for o, o2 in zip(pairs["obs"][cont], pairs["next_obs"][cont]))
    b = replay.Transitions(obs=obs, action=np.asarray(buf.action)[:n].reshape(n // E, E, -1), reward=None, next_obs=None,
                           terminated=None, truncated=None)
    assert np.abs(b.action[:, 0] - b.action[:, 1]).max() > 1e-3  # each env has its own noise
    np.testing.assert_allclose(np.asarray(state.obs_rms.mean), b.obs.reshape(n, 2).mean(0), rtol=1e-3, atol=1e-4)
    with pytest.raises(ValueError, match="rollout_steps \\* num_envs"):
        ddpg.make_config("baselines", exploration="ou", num_envs=3, eval_every=1000, total_steps=2000)
    with pytest.raises(ValueError, match="num_envs"):
        ddpg.make_config("baselines", exploration="ou", num_envs=0)


def test_ddpg_param_noise_with_several_envs_perturbs_each_env():
    E = 2
    cfg = ddpg.make_config("baselines", exploration="param_noise", **{**TINY_DDPG, "replay_capacity": 200,
                                                                      "total_steps": 160, "eval_every": 80}, num_envs=E)
    trainer = ddpg.make_train(cfg, ENV)
    state = trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), ddpg.make_hparams(cfg))
    w0 = jax.tree.leaves(state.behaviour_actor)[0]
    assert w0.shape[0] == E and float(jnp.abs(w0[0] - w0[1]).max()) > 0  # one perturbed actor per env
    state, m = jax.jit(trainer.train_chunk, static_argnums=1)(state, cfg.n_cycles)
    std = np.asarray(state.noise_state.stddev)
    assert std.shape == (E,) and std[0] == std[1] and std[0] != pytest.approx(0.2)  # adapted together
    assert np.all(np.isfinite(np.asarray(state.curve)))
    summary = ddpg.exploration_summary(np.asarray(state.explore).sum(0), int(state.env_steps))
    assert summary["noise_to_action"] > 0 and np.all(summary["abs_noise"] > 0)


def test_ddpg_param_noise_with_several_envs_redraws_each_copy_at_cycle_start():
    """E > 1 (Baselines nenvs > 1): every cycle starts with fresh copies of the current actor, one per
    env, from the state's key; mid-episode (the cycle's 20 steps end no 40-step episode)."""
    E = 2
    cfg = ddpg.make_config("baselines", exploration="param_noise", **{**TINY_DDPG, "replay_capacity": 200,
                                                                      "total_steps": 160, "eval_every": 40}, num_envs=E)
    assert cfg.rollout_steps < ENV.episode_length
    trainer = ddpg.make_train(cfg, ENV)
    chunk = jax.jit(trainer.train_chunk, static_argnums=1)
    s0 = trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), ddpg.make_hparams(cfg))
    s1, _ = chunk(s0, 1)
    s2, _ = chunk(s1, 1)
    for before, after in ((s0, s1), (s1, s2)):
        _, k_perturb = jax.random.split(before.key)
        expected = [param_noise.perturb_params(k, before.actor, before.noise_state.stddev[e])
                    for e, k in enumerate(jax.random.split(k_perturb, E))]
        for e in range(E):
            for got, want in zip(jax.tree.leaves(after.behaviour_actor), jax.tree.leaves(expected[e])):
                np.testing.assert_allclose(np.asarray(got[e]), np.asarray(want), rtol=1e-6, atol=1e-7)
    assert not np.allclose(jax.tree.leaves(s1.behaviour_actor)[0], jax.tree.leaves(s2.behaviour_actor)[0])


@pytest.mark.parametrize("interval", [4, 5, 12])
def test_ddpg_param_noise_adapts_at_the_cycles_due_steps(interval):
    """The stddev adapts before gradient steps t = 0, interval, 2 interval, ... < train_steps (10) of
    every cycle (Baselines ``t_train % interval == 0``): ceil(10 / interval) times per cycle. With sigma
    far above any distance every adaptation multiplies the stddev by the coefficient, so it counts them."""
    cfg = ddpg.make_config("baselines", exploration="param_noise", **{**TINY_DDPG, "param_noise_interval": interval})
    trainer = ddpg.make_train(cfg, ENV)
    hp = ddpg.make_hparams(cfg, noise={"sigma": 100.0, "initial_stddev": 0.01, "adoption_coefficient": 1.5})
    _, m = jax.jit(trainer.train_chunk, static_argnums=1)(trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), hp), 4)
    counts = np.log(np.asarray(m["param_noise_stddev"]) / 0.01) / np.log(1.5)
    per_cycle = -(-cfg.train_steps // interval)
    np.testing.assert_allclose(counts, per_cycle * np.arange(1, 5), atol=1e-3)
    assert np.all(np.isfinite(np.asarray(m["critic_loss"])))


def test_ddpg_exploration_statistics_per_period():
    """Gaussian sigma: the recorded noise has std sigma and mean |eps| sigma sqrt(2 / pi), per curve
    period; a zero-noise lane records zero exploration."""
    cfg = ddpg.make_config("baselines", exploration="gaussian", **{**TINY_DDPG, "replay_capacity": 400,
                                                                   "total_steps": 400, "eval_every": 200})
    trainer = ddpg.make_train(cfg, ENV)
    hps = stack_params([ddpg.make_hparams(cfg, noise={"sigma": s}) for s in (0.3, 0.0)])
    out = jax.jit(jax.vmap(lambda k, p, h: trainer.train_chunk(trainer.init(k, p, h), cfg.n_cycles)[0]))(
        TINY_KEYS[:2], _lane(TINY_PARAMS, slice(0, 2)), hps)
    assert out.explore.shape == (2, cfg.n_evals, len(ddpg.EXPLORE_STATS), 1)
    per_period = ddpg.exploration_summary(np.asarray(out.explore), cfg.eval_every)
    np.testing.assert_allclose(per_period["noise_std"][0], 0.3, rtol=0.12)
    np.testing.assert_allclose(per_period["abs_noise"][0], 0.3 * np.sqrt(2 / np.pi), rtol=0.12)
    assert np.all(per_period["abs_noise"][1] == 0) and np.all(per_period["noise_to_action"][1] == 0)


def test_ddpg_presets_and_validation():
    lil = ddpg.make_config("lillicrap")
    assert lil.hidden == (400, 300) and lil.init == "fan_in"
    assert float(ddpg.make_hparams(lil).tau) == pytest.approx(0.001)
    base = ddpg.make_config("baselines")
    hp = ddpg.make_hparams(base)
    assert base.hidden == (64, 64) and base.batch_size == 64 and base.replay_capacity == 1_000_000
    assert (base.rollout_steps, base.train_steps, base.obs_clip) == (100, 50, 5.0)
    assert [float(getattr(hp, k)) for k in ("actor_lr", "critic_lr", "critic_l2", "gamma", "tau")] == \
        pytest.approx([1e-4, 1e-3, 1e-2, 0.99, 0.01])
    with pytest.raises(ValueError, match="'fancy'"):
        ddpg.make_config("fancy")
    with pytest.raises(ValueError, match="'brown'"):
        ddpg.make_config("baselines", exploration="brown")
    with pytest.raises(ValueError, match="sigma"):
        ddpg.make_hparams(ddpg.make_config("baselines", exploration="gaussian"), noise={"sigma": -0.1})
    with pytest.raises(ValueError, match="replay_capacity 32 is smaller than batch_size 64"):
        ddpg.make_config("baselines", replay_capacity=32)
    with pytest.raises(ValueError, match="eval_every"):
        ddpg.make_config("baselines", eval_every=150)
    with pytest.raises(ValueError, match="total_steps"):
        ddpg.make_config("baselines", total_steps=1000, eval_every=300)
    with pytest.raises(ValueError, match="gamma"):
        ddpg.make_hparams(base, gamma=1.5)
    with pytest.raises(ValueError, match="tau"):
        ddpg.make_hparams(base, tau=0.0)
    with pytest.raises(ValueError, match="unknown config"):
        ddpg.make_config("baselines", learning_rate=1.0)
    with pytest.raises(ValueError, match="critic_action_layer"):
        ddpg.make_config("baselines", critic_action_layer=3)

    class NotAnEnv:
        observation_size = 2

    with pytest.raises(ValueError, match="action_size"):
        ddpg.make_train(base, NotAnEnv())


def test_ddpg_critic_takes_action_after_first_hidden_layer():
    cfg = ddpg.make_config("baselines", hidden=(16, 16))
    critic = ddpg.critic_init(jax.random.key(0), cfg, 2, 3)
    assert critic[0]["w"].shape == (2, 16) and critic[1]["w"].shape == (16 + 3, 16) and critic[2]["w"].shape == (16, 1)
    q = ddpg.critic_apply(cfg, critic, jnp.zeros((5, 2)), jnp.zeros((5, 3)))
    assert q.shape == (5,)
    flat = ddpg.critic_init(jax.random.key(0), ddpg.make_config("baselines", critic_action_layer=0), 2, 3)
    assert flat[0]["w"].shape == (5, 64)
    # L2 on the hidden kernels only (not biases, LayerNorm or the output layer)
    pred = ddpg.critic_l2_predicate(3)
    got = [pred((i, k), critic[i][k]) for i in range(3) for k in ("w", "b")]
    assert got == [True, False, True, False, False, False]
    assert not pred((0, "ln_scale"), critic[0]["ln_scale"])


# --------------------------------------------------------------------------- PPO

# 160 k steps: at 80 k a lane sat at 0.75 of the expert in one run (rounding alone had changed, with
# XLA opt level 0 and a new QR batching rule), while at 160 k both lanes were above 0.94 of it.
PPO_KW = dict(n_steps=1024, n_minibatches=16, total_steps=163840, eval_every=40960, eval_episodes=1)


# two envs per lane: the tiny runs also cover num_envs > 1
TINY_PPO = dict(hidden=(16, 16), n_steps=16, num_envs=2, n_minibatches=4, n_epochs=2, total_steps=128,
                eval_every=64, eval_episodes=2)


@pytest.fixture(scope="module")
def ppo_run():
    cfg = ppo.make_config("baselines", **PPO_KW)
    hps = stack_params([ppo.make_hparams(cfg, lr=lr) for lr in (1e-3, 1.1e-3)])
    trainer = ppo.make_train(cfg, ENV)
    out = jax.jit(jax.vmap(trainer.train))(LANE_KEYS, LANE_PARAMS, hps)
    return cfg, trainer, out


@pytest.fixture(scope="module")
def ppo_tiny():
    cfg = ppo.make_config("baselines", **TINY_PPO)
    hps = stack_params([ppo.make_hparams(cfg, lr=lr, clip=c) for lr, c in ((3e-4, 0.2), (1e-3, 0.1), (3e-3, 0.3))])
    trainer = ppo.make_train(cfg, ENV)
    batched = jax.jit(jax.vmap(trainer.train))(TINY_KEYS, TINY_PARAMS, hps)
    single = jax.jit(trainer.train)
    lanes = [single(TINY_KEYS[i], _lane(TINY_PARAMS, i), _lane(hps, i)) for i in range(3)]
    chunk = jax.jit(trainer.train_chunk, static_argnums=1)
    return cfg, trainer, hps, batched, lanes, chunk


def test_ppo_learns_pointmass(ppo_run):
    cfg, trainer, out = ppo_run
    assert out.curve.shape == (2, cfg.n_evals) and list(trainer.eval_steps) == [40960, 81920, 122880, 163840]
    for i, p in enumerate(INSTANCES):
        expert, zero, final = _expert_return(p), _zero_return(p), float(out.curve[i, -1])
        print(f"ppo lane {i}: eval {np.asarray(out.curve[i])} expert {expert:.2f} zero policy {zero:.3f}")
        assert final >= LEARN_FRACTION * expert
        assert final > 10 * zero
    assert np.all(np.asarray(out.params.policy["log_std"]) < 0)  # the policy got more certain


def test_ppo_vmap_equals_each_lane_alone(ppo_tiny):
    cfg, _, _, batched, lanes, _ = ppo_tiny
    assert batched.curve.shape == (3, cfg.n_evals)
    for i, alone in enumerate(lanes):
        # A batched and a single GEMM round differently on some CPUs (XLA:CPU picks its kernels per shape),
        # and 32 PPO gradient steps carry that drift to ~1e-5 in params of ~0.03 (seen: 1.3e-5); a lane mixed up
        # with another, or a wrong hyperparameter, differs by far more than 1e-4.
        _assert_trees_close(_lane(batched, i), alone, rtol=1e-3, atol=1e-4)
    assert len({float(b.curve[-1]) for b in lanes}) == 3


def test_ppo_two_chunks_equal_one_call(ppo_tiny):
    cfg, trainer, hps, _, lanes, chunk = ppo_tiny
    state = trainer.init(TINY_KEYS[1], _lane(TINY_PARAMS, 1), _lane(hps, 1))
    half, m1 = chunk(state, cfg.n_cycles // 2)
    assert int(half.updates) == cfg.n_cycles // 2 and half.obs_n.shape == (2, 2)
    full, m2 = chunk(half, cfg.n_cycles // 2)
    np.testing.assert_allclose(full.curve, lanes[1].curve, rtol=1e-4, atol=1e-5)
    _assert_trees_close(ppo.params_of(full), lanes[1].params)
    with pytest.raises(ValueError, match="n_cycles"):
        chunk(half, 3)


def test_ppo_save_load_roundtrip(ppo_tiny, tmp_path):
    cfg, trainer, hps, _, _, chunk = ppo_tiny
    state, _ = chunk(trainer.init(TINY_KEYS[0], _lane(TINY_PARAMS, 0), _lane(hps, 0)), cfg.n_cycles // 2)
    path = tmp_path / "ppo.npz"
    common.save_state(path, state)
    loaded = common.load_state(path, like=trainer.init(jax.random.key(3), INSTANCES[0], _lane(hps, 2)))
    _assert_trees_close(loaded, state, rtol=0, atol=0)
    _assert_trees_close(chunk(loaded, cfg.n_cycles // 2), chunk(state, cfg.n_cycles // 2), rtol=0, atol=0)


def test_ppo_presets_and_validation():
    cfg = ppo.make_config("baselines")
    hp = ppo.make_hparams(cfg)
    assert (cfg.n_steps, cfg.n_minibatches, cfg.n_epochs, cfg.hidden, cfg.num_envs) == (2048, 32, 10, (64, 64), 1)
    assert cfg.adam_eps == 1e-5 and cfg.anneal_lr
    assert [float(getattr(hp, k)) for k in ("lr", "clip", "gamma", "lam", "ent_coef", "vf_coef", "max_grad_norm")] \
        == pytest.approx([3e-4, 0.2, 0.99, 0.95, 0.0, 0.5, 0.5])
    with pytest.raises(ValueError, match="'lillicrap'"):
        ppo.make_config("lillicrap")
    with pytest.raises(ValueError, match="n_minibatches 30"):
        ppo.make_config("baselines", n_minibatches=30)
    with pytest.raises(ValueError, match="eval_every 1000"):
        ppo.make_config("baselines", eval_every=1000)
    with pytest.raises(ValueError, match="clip"):
        ppo.make_hparams(cfg, clip=-0.2)
    with pytest.raises(ValueError, match="lam"):
        ppo.make_hparams(cfg, lam=2.0)
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        ppo.make_hparams(cfg, sigma=0.1)
