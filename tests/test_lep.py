"""The learned exploration process (lepjax.lep): trajectory datasets, the LSTM model trained by maximum
likelihood against a synthetic task with a known conditional law, the exploration-process contract
(resets every h steps), model/env compatibility, save/load, and the DDPG + LEP integration.

Synthetic task (exact Gaussian conditionals): states s_t ~ N(0, I_2) i.i.d., action
a_t = (s_t - s_{t-1}) / sqrt(2) + sigma xi_t. Given the history s_{t-1}, s_t the action is
N((s_t - s_{t-1}) / sqrt(2), sigma^2): NLL_true = 0.5 log(2 pi sigma^2) + 0.5 per dim. Given s_t only it
is N(s_t / sqrt(2), 1/2 + sigma^2): NLL_state = 0.5 log(2 pi (1/2 + sigma^2)) + 0.5. Inside an LEP window
(carry reset at its start) step 0 only has s_t, so its best NLL is NLL_state; steps >= 1 can reach NLL_true.
"""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import lep
from lepjax.agents import ddpg
from lepjax.envs import PointMassEnv, pointmass_expert, rollout
from lepjax.exploration import stack_params

SIGMA = 0.1
H = 8
NLL_TRUE = lep.gaussian_nll(SIGMA)  # -0.884
NLL_STATE = 0.5 * math.log(2 * math.pi * (0.5 + SIGMA**2)) + 0.5  # 1.082
ENV = PointMassEnv()


def synthetic(seed, n, t=24, sigma=SIGMA):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, t + 1, 2))
    a = (s[:, 1:] - s[:, :-1]) / np.sqrt(2) + sigma * rng.normal(size=(n, t, 2))
    return lep.TrajectoryDataset(s[:, 1:], a, np.full(n, t), {"sources": [{"source": "synthetic", "seed": seed}]})


def per_step_nll(config, params, states, actions, reset_every_step=False):
    """(h,) mean NLL per window position over a batch of windows (n, h, .)."""
    n, h = states.shape[:2]
    if reset_every_step:  # the state-only model: every step is a fresh window of length 1
        states, actions = states.reshape(n * h, 1, -1), actions.reshape(n * h, 1, -1)
    out = jax.jit(jax.vmap(lambda s, a: lep.step_nll(config, params, s, a)))(states, actions)
    return np.asarray(out.reshape(n, h).mean(0))


@pytest.fixture(scope="module")
def synthetic_fit():
    train, val = synthetic(0, 1024), synthetic(1, 128)
    tcfg = lep.LEPTrainConfig(lr=3e-3, batch_size=64, steps=4000, eval_every=800, val_windows=512)
    hist_cfg = lep.LEPConfig(2, 2, H, hidden=32)
    state_cfg = lep.LEPConfig(2, 2, 1, hidden=32)  # trained on length-1 windows: sees the current state only
    hist_p, hist_h = lep.train_lep(jax.random.key(0), hist_cfg, train, val, tcfg)
    state_p, state_h = lep.train_lep(jax.random.key(0), state_cfg, train, val, tcfg)
    s, a = lep.random_windows(jax.random.key(5), val, H, 2048)
    return dict(hist=(hist_cfg, hist_p, hist_h), state=(state_cfg, state_p, state_h), windows=(s, a))


def test_history_model_reaches_true_nll_state_only_model_cannot(synthetic_fit):
    hist_cfg, hist_p, hist_h = synthetic_fit["hist"]
    state_cfg, state_p, state_h = synthetic_fit["state"]
    s, a = synthetic_fit["windows"]
    hist = per_step_nll(hist_cfg, hist_p, s, a)
    state = per_step_nll(state_cfg, state_p, s, a, reset_every_step=True)
    window_true = (NLL_STATE + (H - 1) * NLL_TRUE) / H
    print(f"true NLL {NLL_TRUE:.3f} (steps >= 1), state-only optimum {NLL_STATE:.3f}, window optimum {window_true:.3f}")
    print(f"history LSTM per step {np.round(hist, 3)}; steps>=1 {hist[1:].mean():.3f}, window {hist.mean():.3f}")
    print(f"state-only per step {np.round(state, 3)}; mean {state.mean():.3f}")
    print(f"val curves: history {np.round(hist_h['val_nll'], 3)}, state-only {np.round(state_h['val_nll'], 3)}")
    # the history model gets within 0.06 nats/dim of the true conditional where history is available ...
    assert abs(hist[1:].mean() - NLL_TRUE) < 0.06
    assert abs(hist.mean() - window_true) < 0.06
    # ... and at the window start (one state seen) it is as good as, and no better than, a state-only model
    assert abs(hist[0] - NLL_STATE) < 0.1
    # the state-only model stays at its (much worse) optimum
    assert abs(state.mean() - NLL_STATE) < 0.1
    assert state.mean() > NLL_TRUE + 1.5
    # the validation curves: held-out NLL improved and was recorded at every eval
    assert hist_h["val_nll"].shape == (5,) and list(hist_h["step"]) == [800, 1600, 2400, 3200, 4000]
    assert hist_h["val_nll"][-1] < hist_h["val_nll_init"] - 1.0
    assert np.all(np.isfinite(hist_h["train_nll"])) and np.all(np.isfinite(state_h["val_nll"]))


def test_leps_of_several_h_train_together_as_each_alone():
    """``train_leps``: LEPs of h = 3, 6, 10 as lanes of one program (shorter windows cut 10 long and
    masked, the trajectories padded past their ends) train what ``train_lep`` trains for each alone:
    the same initial params, windows and held-out windows; the same curves up to float rounding."""
    base = synthetic(2, 96, t=16)
    lengths = np.random.default_rng(3).integers(10, 17, size=base.count)  # windows near the ends: padding read
    train = lep.TrajectoryDataset(base.states, base.actions, lengths, base.provenance)
    val = synthetic(4, 24, t=16)
    tcfg = lep.LEPTrainConfig(lr=3e-3, batch_size=16, steps=200, eval_every=100, val_windows=64)
    hs = (3, 6, 10)
    cfgs = [lep.LEPConfig(2, 2, h, hidden=8) for h in hs]
    keys = [jax.random.fold_in(jax.random.key(7), h) for h in hs]
    together = lep.train_leps(keys, cfgs, train, val, tcfg)
    for k, c, (p, hist) in zip(keys, cfgs, together):
        p1, hist1 = lep.train_lep(k, c, train, val, tcfg)
        assert hist["val_nll_init"] == pytest.approx(hist1["val_nll_init"], abs=1e-6)  # same held-out windows
        for name in ("train_nll", "val_nll", "grad_norm"):
            np.testing.assert_allclose(hist[name], hist1[name], rtol=1e-4, atol=1e-5, err_msg=f"h {c.h} {name}")
        for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(p1)):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
        assert hist["val_nll"][-1] < hist["val_nll_init"] - 0.3
    assert len({round(float(h["val_nll"][-1]), 3) for _, h in together}) == 3  # three different LEPs
    with pytest.raises(ValueError, match="differ in h only"):
        lep.train_leps(keys[:2], [cfgs[0], lep.LEPConfig(2, 2, 6, hidden=16)], train, val, tcfg)
    with pytest.raises(ValueError, match="2 keys for 3 configs"):
        lep.train_leps(keys[:2], cfgs, train, val, tcfg)


def test_model_shapes_nll_units_and_log_std_clip():
    cfg = lep.LEPConfig(3, 2, 5, hidden=16)
    p = lep.init_model(jax.random.key(0), cfg, {"mean": np.ones(3), "std": np.array([2.0, 0.0, 1.0])})
    assert p["lstm"]["w_x"].shape == (3, 64) and p["head"]["w"].shape == (16, 4)
    assert float(p["norm"]["std"][1]) == pytest.approx(lep.model.NORM_STD_FLOOR)  # floored
    s = jax.random.normal(jax.random.key(1), (5, 3))
    mean, log_std = lep.distribution(cfg, p, s)
    assert mean.shape == log_std.shape == (5, 2)
    # with a head that outputs mean 0 and log-std 0 the NLL is that of a unit Gaussian, per dim
    zero = {**p, "head": {"w": jnp.zeros((16, 4)), "b": jnp.zeros(4)}}
    a = jax.random.normal(jax.random.key(2), (5, 2))
    np.testing.assert_allclose(lep.nll(cfg, zero, s, a), jnp.mean(0.5 * a**2) + 0.5 * math.log(2 * math.pi), rtol=1e-5)
    big = {**p, "head": {"w": jnp.zeros((16, 4)), "b": jnp.array([0.0, 0.0, 50.0, -50.0])}}
    _, ls = lep.distribution(cfg, big, s)
    np.testing.assert_allclose(ls[:, 0], lep.LOG_STD_MAX)
    np.testing.assert_allclose(ls[:, 1], lep.LOG_STD_MIN)
    # the step-by-step cell equals the unrolled window
    carry, means = lep.zero_carry(cfg), []
    for t in range(5):
        carry, m, _ = lep.step(cfg, p, carry, s[t])
        means.append(m)
    np.testing.assert_allclose(np.stack(means), mean, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="LEPConfig"):
        lep.LEPConfig(3, 0, 5)
    with pytest.raises(ValueError, match="states must have shape"):
        lep.distribution(cfg, p, jnp.zeros((5, 4)))


# --------------------------------------------------------------------------- dataset


def test_dataset_roundtrip_windows_and_split(tmp_path):
    rng = np.random.default_rng(0)
    n, t = 6, 10
    lengths = np.array([10, 3, 7, 5, 10, 4])
    states = rng.normal(size=(n, t, 3)).astype(np.float32)
    actions = rng.normal(size=(n, t, 2)).astype(np.float32)
    d = lep.TrajectoryDataset(states, actions, lengths, {"sources": [{"source": "ppo:reach", "env": "reach",
                                                                       "seeds": [1, 2]}]})
    path = tmp_path / "data" / "d.npz"
    d.save(path)
    d2 = lep.load(path)
    np.testing.assert_array_equal(d2.states, states)
    np.testing.assert_array_equal(d2.actions, actions)
    np.testing.assert_array_equal(d2.lengths, lengths)
    assert d2.provenance == d.provenance and d2.provenance["count"] == 6
    assert d2.provenance["sources"][0]["seeds"] == [1, 2]
    assert sorted(p.name for p in path.parent.iterdir()) == ["d.npz"]  # atomic: no temp files left
    # windows: shape (n, h, .), only valid positions, contents cut from the right trajectory
    h = 4
    ws, wa, i, k = lep.random_windows(jax.random.key(1), d, h, 20000, return_index=True)
    assert ws.shape == (20000, h, 3) and wa.shape == (20000, h, 2)
    i, k = np.asarray(i), np.asarray(k)
    assert np.all(k >= 0) and np.all(k + h <= lengths[i])
    for j in range(0, 20000, 997):
        np.testing.assert_array_equal(np.asarray(ws[j]), states[i[j], k[j]:k[j] + h])
        np.testing.assert_array_equal(np.asarray(wa[j]), actions[i[j], k[j]:k[j] + h])
    # uniform over the valid (trajectory, start) pairs
    valid = np.maximum(lengths - h + 1, 0)
    assert d.num_windows(h) == valid.sum() == 21
    np.testing.assert_allclose(np.bincount(i, minlength=n) / 20000, valid / valid.sum(), atol=0.015)
    assert np.bincount(i, minlength=n)[1] == 0  # length 3 < h: never drawn
    with pytest.raises(ValueError, match="no trajectory"):
        lep.random_windows(jax.random.key(1), d, 11, 5)
    # split by trajectory: disjoint, complete, data rows preserved
    train, held = d.split(jax.random.key(2), 0.34)
    ti, hi = train.provenance["subset"]["indices"], held.provenance["subset"]["indices"]
    assert len(hi) == 2 and not set(ti) & set(hi) and sorted(ti + hi) == list(range(n))
    np.testing.assert_array_equal(held.states, states[hi])
    np.testing.assert_array_equal(train.lengths, lengths[ti])
    # concat: provenance sources merged, trajectories padded to the longest
    short = lep.TrajectoryDataset(states[:2, :6], actions[:2, :6], np.array([6, 2]), {"sources": [{"source": "x"}]})
    c = lep.concat([d, short])
    assert c.states.shape == (8, 10, 3) and list(c.lengths[-2:]) == [6, 2]
    assert [r["source"] for r in c.provenance["sources"]] == ["ppo:reach", "x"] and c.provenance["count"] == 8
    with pytest.raises(ValueError, match="same"):
        lep.concat([d, lep.TrajectoryDataset(states[:, :, :2], actions, lengths)])
    with pytest.raises(ValueError, match="lengths"):
        lep.TrajectoryDataset(states, actions, np.full(n, 11))
    assert list(lep.TrajectoryDataset(states, actions).lengths) == [t] * n


def expert_rollouts(n, seed=0):
    params = jax.vmap(ENV.sample_params)(jax.random.split(jax.random.key(seed), n))
    pol = lambda ps, obs, s, p, t: (pointmass_expert(obs, p), ps)  # noqa: E731
    out = jax.jit(jax.vmap(lambda k, p: rollout(ENV, pol, k, p)))(jax.random.split(jax.random.key(seed + 1), n), params)
    return out


def test_dataset_from_rollouts_aligns_states_with_actions():
    out = expert_rollouts(4)
    d = lep.from_rollouts(out, {"source": "expert:pointmass", "env": "pointmass", "seeds": [0]})
    assert d.states.shape == (4, 40, 2) and d.actions.shape == (4, 40, 1) and list(d.lengths) == [40] * 4
    np.testing.assert_array_equal(d.states, np.asarray(out["obs"][:, :-1]))
    # a_t was chosen at s_t: the expert's heading from states[t]
    np.testing.assert_allclose(d.actions[:, 7], np.asarray(jax.vmap(pointmass_expert)(
        jnp.asarray(d.states[:, 7]), jax.vmap(ENV.sample_params)(jax.random.split(jax.random.key(0), 4)))),
        rtol=1e-5, atol=1e-6)
    src = d.provenance["sources"][0]
    assert src["source"] == "expert:pointmass" and src["count"] == 4 and "git_commit" in src


# --------------------------------------------------------------------------- the exploration process


def _drive(noise, params, obs_seq, keys):
    """Noise of the process over obs_seq (T, obs) with t = 0, 1, ... and per-step keys."""
    state = noise.init(jax.random.key(0), params)

    def step(st, inp):
        t, o, k = inp
        eps, st = noise.sample(k, st, o, t, params)
        return st, eps

    return jax.lax.scan(step, state, (jnp.arange(obs_seq.shape[0]), obs_seq, keys))[1]


def test_process_resets_every_h_steps():
    h = 5
    cfg = lep.LEPConfig(2, 1, h, hidden=16)
    model = lep.init_model(jax.random.key(3), cfg)
    noise = lep.make_lep_noise(cfg)
    assert noise.name == "lep" and noise.action_size == 1 and noise.obs_input == "raw"
    params = noise.make_params(model=model)
    drive = jax.jit(lambda o, k: _drive(noise, params, o, k))
    keys = jax.random.split(jax.random.key(7), 3 * h)
    obs = jax.random.normal(jax.random.key(1), (3 * h, 2))
    base = drive(obs, keys)
    # states that differ only before the reset at t = h: identical noise from t = h on
    before = drive(obs.at[: h].add(1.0), keys)
    np.testing.assert_array_equal(before[h:], base[h:])
    assert np.all(np.abs(np.asarray(before[:h] - base[:h])) > 0)
    # a difference inside a window (t = h + 1) changes that step and the rest of the window only
    inside = drive(obs.at[h + 1].add(1.0), keys)
    np.testing.assert_array_equal(inside[: h + 1], base[: h + 1])
    assert np.all(np.abs(np.asarray(inside[h + 1: 2 * h] - base[h + 1: 2 * h])) > 1e-6)
    np.testing.assert_array_equal(inside[2 * h:], base[2 * h:])
    # each sample is mean + std * N(0, 1)(key) of p_LEP(a | s_{t_r:t}), t_r = t - t mod h
    for t in (0, 3, h, 2 * h + 4):
        tr = t - t % h
        mean, log_std = lep.distribution(cfg, model, obs[tr: t + 1])
        want = mean[-1] + jnp.exp(log_std[-1]) * jax.random.normal(keys[t], (1,))
        np.testing.assert_allclose(base[t], want, rtol=1e-5, atol=1e-6)
    # scale multiplies the samples; h overrides the reset period
    half = jax.jit(lambda o, k: _drive(noise, noise.make_params(model=model, scale=0.5), o, k))
    np.testing.assert_allclose(half(obs, keys), 0.5 * base, rtol=1e-5, atol=1e-7)
    long = lep.make_lep_noise(cfg, h=100)
    lb = jax.jit(lambda o, k: _drive(long, long.make_params(model=model), o, k))(obs.at[: h].add(1.0), keys)
    assert np.all(np.abs(np.asarray(lb[h:2 * h] - base[h:2 * h])) > 0)  # no reset at t = h any more
    # reset zeroes the carry
    st = noise.reset(jax.random.key(0), jax.tree.map(jnp.ones_like, noise.init(jax.random.key(0), params)), params)
    assert float(jnp.abs(st.h).sum() + jnp.abs(st.c).sum()) == 0.0


def test_process_vmaps_over_lep_params_lanes():
    cfg = lep.LEPConfig(2, 1, 4, hidden=8)
    noise = lep.make_lep_noise(cfg)
    lanes = [noise.make_params(model=lep.init_model(jax.random.key(i), cfg), scale=s) for i, s in ((0, 1.0), (1, 0.3))]
    obs = jax.random.normal(jax.random.key(1), (10, 2))
    keys = jax.random.split(jax.random.key(2), 10)
    run = lambda p: _drive(noise, p, obs, keys)  # noqa: E731
    batched = jax.jit(jax.vmap(run))(stack_params(lanes))
    for i, p in enumerate(lanes):
        np.testing.assert_allclose(batched[i], jax.jit(run)(p), rtol=1e-5, atol=1e-6)


def test_process_period_is_a_per_lane_value():
    """Lanes of one program with other reset periods h (params.period) behave as processes made with
    that h: LEPs of the h grid share a program."""
    cfg = lep.LEPConfig(2, 1, 4, hidden=8)
    noise = lep.make_lep_noise(cfg)
    model = lep.init_model(jax.random.key(0), cfg)
    obs = jax.random.normal(jax.random.key(1), (12, 2))
    keys = jax.random.split(jax.random.key(2), 12)
    run = lambda p: _drive(noise, p, obs, keys)  # noqa: E731
    batched = jax.jit(jax.vmap(run))(stack_params([noise.make_params(model=model, period=h) for h in (3, 5)]))
    for i, h in enumerate((3, 5)):
        alone = lep.make_lep_noise(cfg, h=h)
        want = jax.jit(lambda p: _drive(alone, p, obs, keys))(alone.make_params(model=model))
        np.testing.assert_allclose(batched[i], want, rtol=1e-5, atol=1e-6)
    assert int(noise.make_params(model=model).period) == 4
    with pytest.raises(ValueError, match="period must be a positive int"):
        noise.make_params(model=model, period=0)


def test_model_env_mismatch_is_refused(tmp_path):
    wrong_act = lep.LEPConfig(obs_size=2, act_size=7, h=10, hidden=8)
    msg = "LEP model was trained for action size 7 but env 'pointmass' has action size 1"
    with pytest.raises(ValueError, match=msg):
        lep.check_compatible(wrong_act, ENV)
    wrong_obs = lep.LEPConfig(obs_size=14, act_size=1, h=10, hidden=8)
    with pytest.raises(ValueError, match="observation size 14 .* 'pointmass' has observation size 2"):
        lep.check_compatible(wrong_obs, ENV)
    lep.check_compatible(lep.LEPConfig(2, 1, 10, hidden=8), ENV)  # fits
    # the same through load_lep(env=...), naming the env the data came from
    path = tmp_path / "lep7.npz"
    lep.save_lep(path, lep.init_model(jax.random.key(0), wrong_act), wrong_act, {"sources": [{"env": "reach"}]})
    with pytest.raises(ValueError, match=r"action size 7 \(data from \['reach'\]\) but env 'pointmass'"):
        lep.load_lep(path, env=ENV)
    # DDPG refuses an LEP process of the wrong action size; the process refuses wrong-size observations
    with pytest.raises(ValueError, match="action_size 7"):
        ddpg.make_train(ddpg.make_config("baselines", exploration=lep.make_lep_noise(wrong_act)), ENV)
    noise = lep.make_lep_noise(wrong_obs)
    p = noise.make_params(model=lep.init_model(jax.random.key(0), wrong_obs))
    with pytest.raises(ValueError, match=r"obs must have shape \(14,\)"):
        noise.sample(jax.random.key(0), noise.init(jax.random.key(0), p), jnp.zeros(2), jnp.asarray(0), p)
    # params of another config are refused, and the process needs params at all
    with pytest.raises(ValueError, match="shape"):
        noise.make_params(model=lep.init_model(jax.random.key(0), wrong_act))
    with pytest.raises(ValueError, match="model="):
        noise.make_params()


def test_save_load_roundtrip(tmp_path, synthetic_fit):
    cfg, params, hist = synthetic_fit["hist"]
    summary = {**synthetic(0, 2).provenance, "training": lep.summarize(hist)}
    path = tmp_path / "models" / "lep.npz"
    lep.save_lep(path, params, cfg, summary)
    m = lep.load_lep(path)
    assert m.config == cfg
    for x, y in zip(jax.tree.leaves(m.params), jax.tree.leaves(params)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert jax.tree.structure(m.params) == jax.tree.structure(params)
    assert m.metadata["data"]["sources"][0]["source"] == "synthetic"
    assert m.metadata["data"]["training"]["final_val_nll"] == pytest.approx(float(hist["val_nll"][-1]))
    assert "git_commit" in m.metadata["run"] and m.metadata["config"]["h"] == H
    assert sorted(p.name for p in path.parent.iterdir()) == ["lep.npz"]
    synthetic(0, 2).save(tmp_path / "d.npz")
    with pytest.raises(ValueError, match="not an LEP file"):
        lep.load_lep(tmp_path / "d.npz")


# --------------------------------------------------------------------------- DDPG + LEP


class Recorder:
    """Wrap an LEP process: same samples, plus a log of every (obs, t, eps) it was asked for."""

    @staticmethod
    def wrap(noise, steps, obs_size):
        def init(key, params):
            return {"inner": noise.init(key, params), "obs": jnp.zeros((steps, obs_size)),
                    "eps": jnp.zeros((steps, noise.action_size)), "t": jnp.zeros((steps,), jnp.int32),
                    "n": jnp.zeros((), jnp.int32)}

        def reset(key, state, params):
            return {**state, "inner": noise.reset(key, state["inner"], params)}

        def sample(key, state, obs, t, params):
            eps, inner = noise.sample(key, state["inner"], obs, t, params)
            n = state["n"]
            return eps, {"inner": inner, "obs": state["obs"].at[n].set(obs), "eps": state["eps"].at[n].set(eps),
                         "t": state["t"].at[n].set(t), "n": n + 1}

        return lep.LEPNoiseProcess("lep", noise.action_size, noise.make_params, init, reset, sample)


@pytest.fixture(scope="module")
def pointmass_lep():
    """An LEP trained on expert point-mass trajectories (heading to random goals)."""
    data = lep.from_rollouts(expert_rollouts(96), {"source": "expert:pointmass", "env": "pointmass", "seeds": [0]})
    train, held = data.split(jax.random.key(0), 0.25)
    cfg = lep.LEPConfig(ENV.observation_size, ENV.action_size, h=10, hidden=32)
    params, hist = lep.train_lep(jax.random.key(1), cfg, train, held,
                                 lep.LEPTrainConfig(lr=3e-3, steps=600, eval_every=300, val_windows=256))
    print(f"pointmass LEP val NLL {hist['val_nll_init']:.3f} -> {np.round(hist['val_nll'], 3)}")
    assert hist["val_nll"][-1] < hist["val_nll_init"]
    return cfg, params


def _ddpg_first_cycle(cfg, params, normalize_obs):
    steps = 2 * ENV.episode_length
    noise = Recorder.wrap(lep.make_lep_noise(cfg), steps, ENV.observation_size)
    dcfg = ddpg.make_config("baselines", exploration=noise, normalize_obs=normalize_obs, batch_size=8,
                            replay_capacity=steps, rollout_steps=steps, train_steps=1, total_steps=steps,
                            eval_every=steps, eval_episodes=1)
    trainer = ddpg.make_train(dcfg, ENV)
    hp = ddpg.make_hparams(dcfg, noise={"model": params})
    instance = ENV.sample_params(jax.random.key(42))
    s0 = trainer.init(jax.random.key(3), instance, hp)
    s1, _ = jax.jit(trainer.train_chunk, static_argnums=1)(s0, 1)
    return trainer, s0, s1


def test_ddpg_first_cycle_actions_are_lep_samples(pointmass_lep):
    cfg, params = pointmass_lep
    trainer, s0, s1 = _ddpg_first_cycle(cfg, params, normalize_obs=False)
    log = s1.noise_state
    n = 2 * ENV.episode_length
    assert int(log["n"]) == n
    obs, actions = np.asarray(s1.buffer.obs[:n]), np.asarray(s1.buffer.action[:n])
    eps, ts = np.asarray(log["eps"]), np.asarray(log["t"])
    np.testing.assert_array_equal(ts, np.tile(np.arange(ENV.episode_length), 2))
    np.testing.assert_allclose(np.asarray(log["obs"]), obs)  # the process saw the raw observations
    # executed action = clip(actor(s) + eps); the fresh actor outputs ~0 (final layer U(+-3e-3) over 64 units)
    actor_out = np.asarray(jax.vmap(lambda o: ddpg.actor_apply(trainer.config, s0.actor, o))(jnp.asarray(obs)))
    np.testing.assert_allclose(actions, np.clip(actor_out + eps, -1, 1), rtol=1e-5, atol=1e-6)
    spread = eps.std()
    print(f"first cycle: max |actor(s)| {np.abs(actor_out).max():.2e}, LEP sample std {spread:.3f}, "
          f"max |a - clip(eps)| {np.abs(actions - np.clip(eps, -1, 1)).max():.2e}")
    assert np.abs(actor_out).max() < 0.1 * spread  # measured: ~0.017 vs a spread of ~0.5
    assert np.abs(actions - np.clip(eps, -1, 1)).max() < 0.1 * spread
    # eps ~ p_LEP(a | s_{t_r:t}) on the visited states: standardised residuals are N(0, 1)
    zs, fresh = [], []
    keys = jax.random.split(jax.random.key(11), n)
    for ep in range(2):
        for w in range(0, ENV.episode_length, cfg.h):
            i0 = ep * ENV.episode_length + w
            mean, log_std = lep.distribution(cfg, params, jnp.asarray(obs[i0: i0 + cfg.h]))
            zs.append((eps[i0: i0 + cfg.h] - np.asarray(mean)) / np.exp(np.asarray(log_std)))
            fresh.append(np.asarray(mean + jnp.exp(log_std) * jax.random.normal(keys[i0], mean.shape)))
    z = np.concatenate(zs)
    print(f"standardised LEP residuals: mean {z.mean():.3f} std {z.std():.3f}")
    assert abs(z.mean()) < 0.5 and 0.7 < z.std() < 1.3
    # executed actions are distributed like independent LEP samples along the same states
    fresh = np.clip(np.concatenate(fresh), -1, 1)
    assert abs(actions.mean() - fresh.mean()) < 0.1 * spread + 0.02
    assert abs(actions.std() - fresh.std()) < 0.1 * spread + 0.02


def test_ddpg_with_obs_normalisation_feeds_lep_raw_observations(pointmass_lep):
    cfg, params = pointmass_lep
    _, _, s1 = _ddpg_first_cycle(cfg, params, normalize_obs=True)
    n = 2 * ENV.episode_length
    np.testing.assert_allclose(np.asarray(s1.noise_state["obs"]), np.asarray(s1.buffer.obs[:n]), rtol=1e-5)
