"""The MJX environments of the four tasks and the point-mass world (CPU, tiny batches)."""
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lepjax.envs import AutoReset, episode_length_of, make, physical_criteria, physical_success, rollout, threshold
from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs.pointmass import pointmass_expert
from lepjax.envs.scripted import modes, scripted_rollouts
from lepjax.envs.success import POS_TOL, TILT_TOL

KUKA = ("reach", "force", "circle", "circle_force")


@functools.lru_cache(maxsize=None)
def jitted(name):
    """Compiled single-env reset / step / n-step zero-action rollout, shared by the tests."""
    env = make(name)
    reset = jax.jit(env.reset)
    step = jax.jit(env.step)
    batch_step = jax.jit(jax.vmap(env.step))
    return env, reset, step, batch_step


def params_of(name, seed=0):
    return make(name).sample_params(jax.random.PRNGKey(seed))


# --- tasks, thresholds, physical criteria ------------------------------------------------------------
@pytest.mark.parametrize("name", KUKA)
def test_scripted_full_solution_beats_threshold_and_partials_do_not(name):
    env = make(name)
    params, out = scripted_all_modes(name)
    names = list(modes(name))
    score = np.asarray(out["reward"].sum(-1)) / env.episode_length
    phys = np.asarray(jax.vmap(jax.vmap(lambda tr, pp: physical_success(name, tr, pp)[0]), in_axes=(0, None))(out, params))
    thr = threshold(name)
    assert np.all(score[0] > thr), (name, score[0])
    assert phys[0].all()
    for i, mode in enumerate(names[1:], start=1):
        assert np.all(score[i] < thr), (name, mode, score[i])
        assert not phys[i].any(), (name, mode)
    assert np.all((score >= 0) & (score <= 1))
    crit, met = jax.vmap(jax.vmap(lambda tr, pp: physical_criteria(name, tr, pp)), in_axes=(0, None))(out, params)
    assert set(crit) == {"alive", *met}
    np.testing.assert_array_equal(np.logical_and.reduce([np.asarray(v) for v in crit.values()]), phys)
    np.testing.assert_array_equal(crit["tilt"], np.asarray(met["tilt"]) < TILT_TOL)
    np.testing.assert_array_equal(crit["pos_err"], np.asarray(met["pos_err"]) < POS_TOL)


def _calibration_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "calibrate_thresholds.py"
    spec = importlib.util.spec_from_file_location("calibrate_thresholds", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_calibration_reports_both_margins_and_fails_below_the_rule(capsys, monkeypatch):
    """experiments/calibrate_thresholds.py on 3 instances: the README table with both margins, exit
    status 0 iff both margins >= MARGIN (checked against the printed numbers, and with a threshold
    moved next to the best partial)."""
    from lepjax.envs import success

    cal = _calibration_module()
    score = np.array([[0.80, 0.85], [0.70, 0.72]])
    assert cal.margins(score, 0.76) == pytest.approx((0.72, 0.80, 0.04, 0.04))
    rows, ok = cal.table_rows("reach", ["full", "tilted"], score, np.ones((2, 2), bool), 0.76)
    assert ok and rows[-1].endswith("0.040 / 0.040 ok |")
    rows, ok = cal.table_rows("reach", ["full", "tilted"], score, np.ones((2, 2), bool), 0.79)
    assert not ok and "MARGIN < 0.02" in rows[-1]
    # the calibration key is its own: not the instance keys of tests or experiments
    k_inst, _ = cal.calibration_keys("reach")
    assert not any(np.array_equal(np.asarray(k_inst), np.asarray(jax.random.PRNGKey(i))) for i in range(1000))
    assert cal.main(["--instances", "3", "--tasks", "reach"]) == 0
    text = capsys.readouterr().out
    assert text.count("| reach |") == len(modes("reach")) + 1 and "PRNGKey(CALIBRATION_SEED" in text
    names, score, phys, _, _ = cal.calibrate("reach", 3)
    bp, wf, lo, hi = cal.margins(score, success.THRESHOLDS["reach"])
    assert lo >= success.MARGIN and hi >= success.MARGIN and phys[0].all() and not phys[1:].any()
    monkeypatch.setitem(cal.THRESHOLDS, "reach", bp + 0.01)
    assert cal.main(["--instances", "3", "--tasks", "reach"]) == 1
    # --scale: a sensitivity probe under another reward scale, judged at the midpoint rule's threshold
    frozen = C.POS_SCALE
    capsys.readouterr()
    cal.main(["--instances", "3", "--tasks", "reach", "--scale", "POS_SCALE=1.0"])
    text = capsys.readouterr().out
    assert "POS_SCALE = 1 (frozen 0.1)" in text and C.POS_SCALE == frozen
    stay = [line for line in text.splitlines() if line.startswith("| reach | stay |")][0]
    stay_frozen = score[names.index("stay")].max()
    assert float(stay.split("|")[6]) > stay_frozen + 0.05  # holding still scores more under a wider kernel
    for bad in ("POS_SCALE=0", "POS_SCALE=wide", "TORQUE=2"):
        with pytest.raises(SystemExit, match="--scale " + bad):
            cal.main(["--instances", "3", "--scale", bad])


@pytest.mark.parametrize("name", KUKA + ("kuka", "pointmass"))
def test_batch_of_instances_steps_under_jit_vmap(name):
    env, _, _, batch_step = jitted(name)
    n = 3
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(2), n))
    obs, s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), n), params)
    assert obs.shape == (n, env.observation_size)
    acts = jax.random.uniform(jax.random.PRNGKey(4), (n, env.action_size), minval=-1, maxval=1)
    obs2, s2, r, done, info = batch_step(jax.random.split(jax.random.PRNGKey(5), n), s, acts, params)
    assert obs2.shape == (n, env.observation_size) and obs2.dtype == jnp.float32
    assert r.shape == (n,) and done.shape == (n,) and info["truncated"].shape == (n,)
    assert np.all(np.isfinite(np.asarray(obs2)))
    # instances really differ
    assert any(not np.allclose(leaf[0], leaf[1]) for leaf in jax.tree.leaves(params))
    if name != "pointmass":
        assert env.observation_size == 17 and env.action_size == 7
        if env.has_table is False:
            assert np.all(np.asarray(obs2[:, 14:]) == 0.0)


# --- bad input ---------------------------------------------------------------------------------------
def test_bad_input_gets_clear_errors():
    with pytest.raises(ValueError, match="unknown environment 'nope'"):
        make("nope")
    env, reset, _, _ = jitted("reach")
    p = params_of("reach")
    obs, s = reset(jax.random.PRNGKey(0), p)
    with pytest.raises(ValueError, match=r"shape \(7,\).*got shape \(6,\)"):
        env.step(None, s, jnp.zeros(6), p)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(None, s, jnp.array([0, 0, np.nan, 0, 0, 0, 0.0]), p)
    far = p.replace(goal=jnp.array([2.0, 0.0, 0.3]))
    with pytest.raises(ValueError, match=r"TaskParams.goal is outside the reachable workspace"):
        env.reset(jax.random.PRNGKey(0), far)
    fenv = make("force")
    fp = params_of("force")
    with pytest.raises(ValueError, match="table surface"):
        fenv.validate_params(fp.replace(goal=fp.goal.at[2].set(0.4)))
    with pytest.raises(ValueError, match="force must be in"):
        fenv.validate_params(fp.replace(force=jnp.array(-3.0)))
    cenv = make("circle")
    cp = params_of("circle")
    with pytest.raises(ValueError, match="radius"):
        cenv.validate_params(cp.replace(radius=jnp.array(0.5)))
    with pytest.raises(ValueError, match="unknown KUKA task"):
        from lepjax.envs.kuka import KukaEnv

        KukaEnv("push")


def test_nonfinite_action_under_jit_terminates_instead_of_propagating():
    env, reset, step, _ = jitted("reach")
    p = params_of("reach")
    _, s = reset(jax.random.PRNGKey(0), p)
    obs, s2, r, done, info = step(None, s, jnp.full(7, jnp.nan), p)
    assert bool(info["terminated"]) and bool(info["nonfinite_action"]) and float(r) == 0.0
    assert np.all(np.isfinite(np.asarray(obs)))


# --- auto-reset ----------------------------------------------------------------------------------------
def test_autoreset_draws_a_fresh_start_and_keeps_the_terminal_observation():
    env = AutoReset(make("pointmass"))
    p = make("pointmass").sample_params(jax.random.PRNGKey(0))
    obs, s = env.reset(jax.random.PRNGKey(1), p)

    def body(carry, k):
        obs, s = carry
        obs2, s2, r, done, info = env.step(k, s, pointmass_expert(obs, p), p)
        return (obs2, s2), (obs2, done, info["terminal_obs"], s2.t)

    _, (obs_seq, done, term, t) = jax.lax.scan(body, (obs, s), jax.random.split(jax.random.PRNGKey(2), 2 * env.episode_length))
    idx = np.nonzero(np.asarray(done))[0]
    assert list(idx) == [env.episode_length - 1, 2 * env.episode_length - 1]
    i = idx[0]
    np.testing.assert_allclose(obs_seq[i], p.start)  # new episode starts at the instance's start
    assert np.linalg.norm(np.asarray(term[i]) - np.asarray(p.goal)) < 0.06  # terminal obs survived
    assert int(t[i]) == 0


def test_autoreset_kuka_start_state_is_a_new_draw():
    base = make("reach")
    env = AutoReset(base)
    p = params_of("reach")
    _, s = env.reset(jax.random.PRNGKey(1), p)
    s = s.replace(t=jnp.asarray(base.episode_length - 1, jnp.int32))
    step = jax.jit(env.step)
    obs_a, s_a, _, done_a, info_a = step(jax.random.PRNGKey(7), s, jnp.zeros(7), p)
    obs_b, _, _, _, _ = step(jax.random.PRNGKey(8), s, jnp.zeros(7), p)
    assert bool(done_a) and int(s_a.t) == 0
    assert not np.allclose(obs_a[:7], obs_b[:7])  # different keys -> different fresh starts
    assert np.abs(np.asarray(obs_a[:7]) - C.HOME_QPOS).max() <= C.START_NOISE + 1e-5
    assert not np.allclose(info_a["terminal_obs"], obs_a)


# --- start state, reach goals, the multi-task env ---------------------------------------------------
def test_home_tip_and_start_noise_bounds():
    """HOME_TIP is the tip at HOME_QPOS; over the start-noise box the tip moves at most
    START_TIP_MAX_DISPLACEMENT and stays START_TIP_MIN_CLEARANCE above the table (no contact at reset)."""
    import itertools

    m = make("force").mj_model
    d = mujoco.MjData(m)

    def tip(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[m.site("ee").id].copy()

    np.testing.assert_allclose(tip(C.HOME_QPOS), C.HOME_TIP, atol=1e-4)
    corners = [C.HOME_QPOS + C.START_NOISE * np.array(c) for c in itertools.product([-1, 1], repeat=7)]
    draws = C.HOME_QPOS + np.random.default_rng(0).uniform(-C.START_NOISE, C.START_NOISE, (2000, 7))
    tips = np.array([tip(q) for q in list(corners) + list(draws)])
    assert np.linalg.norm(tips - C.HOME_TIP, axis=1).max() <= C.START_TIP_MAX_DISPLACEMENT
    assert (tips[:, 2] - C.TIP_RADIUS - C.TABLE_Z).min() >= C.START_TIP_MIN_CLEARANCE


def test_reach_goals_are_never_drawn_near_the_start_tip():
    env = make("reach")
    goals = np.asarray(jax.jit(jax.vmap(lambda k: env.sample_params(k).goal))(jax.random.split(jax.random.PRNGKey(0), 20000)))
    dist = np.linalg.norm(goals - C.HOME_TIP, axis=1)
    assert dist.min() >= C.REACH_MIN_START_DIST
    lo, hi = C.REACH_BOX
    assert np.all((goals >= lo) & (goals <= hi))
    assert dist.min() < C.REACH_MIN_START_DIST + 0.01  # the ball's edge is drawn: nothing else cut away
    assert len(np.unique(goals, axis=0)) == len(goals)  # no fallback in 20 000 draws
    fb = np.asarray(C.REACH_FALLBACK_GOAL)
    assert np.linalg.norm(fb - C.HOME_TIP) >= C.REACH_MIN_START_DIST and np.all((fb >= lo) & (fb <= hi))
    # "stay" cannot score above this bound (ori term 1 at best), below every threshold's margin
    stay_bound = 1.0 - C.REWARD_WEIGHTS["reach"]["pos"] * np.tanh(
        (C.REACH_MIN_START_DIST - C.START_TIP_MAX_DISPLACEMENT) / C.POS_SCALE)
    assert stay_bound < threshold("reach") - 0.02


def test_task_ids_lengths_and_mixed_sampling():
    multi = make("kuka")
    assert multi.episode_length == 500 and multi.task is None and multi.name == "kuka"
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    ids = jnp.array([3, 0, 2, 1], jnp.int32)
    mixed = jax.jit(jax.vmap(lambda i, k: multi.sample_params(k, i)))(ids, keys)
    np.testing.assert_array_equal(mixed.task_id, ids)
    np.testing.assert_array_equal(episode_length_of(multi, mixed), [500, 300, 500, 300])
    for j, i in enumerate(np.asarray(ids)):  # the same key gives the same instance in the single env
        single = make(C.TASKS[i]).sample_params(keys[j])
        for a, b in zip(jax.tree.leaves(single), jax.tree.leaves(jax.tree.map(lambda x: x[j], mixed))):
            np.testing.assert_array_equal(a, b)
        assert int(episode_length_of(make(C.TASKS[i]), single)) == make(C.TASKS[i]).episode_length
    drawn = jax.vmap(multi.sample_params)(jax.random.split(jax.random.PRNGKey(4), 64)).task_id
    assert set(np.asarray(drawn).tolist()) == {0, 1, 2, 3}
    multi.validate_params(mixed)
    with pytest.raises(ValueError, match=r"task_id must be 0 \(reach\) in this env"):
        make("reach").validate_params(jax.tree.map(lambda x: x[0], mixed))
    with pytest.raises(ValueError, match=r"task_id must be in 0..3"):
        multi.validate_params(mixed.replace(task_id=jnp.array([0, 1, 2, 7], jnp.int32)))
    with pytest.raises(ValueError, match="task_id must be an integer"):
        multi.validate_params(mixed.replace(task_id=mixed.task_id.astype(jnp.float32)))
    with pytest.raises(ValueError, match="table surface"):  # validated per task id
        multi.validate_params(mixed.replace(center=mixed.center.at[0, 2].set(0.4)))
    with pytest.raises(ValueError, match="only samples 'reach'"):
        make("reach").sample_params(keys[0], "force")


N_SCRIPTED = 4  # instances per task; the multi-env test runs one lane per task, the same batch size


@functools.lru_cache(maxsize=None)
def scripted_all_modes(name):
    """Every scripted mode of ``name`` on N_SCRIPTED instances (threshold and multi-env tests)."""
    env = make(name)
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(11), N_SCRIPTED))
    return params, scripted_rollouts(env, params, list(modes(name)), jax.random.PRNGKey(12))


def test_multi_env_is_the_single_task_envs_program():
    """The multi env runs the very program of each single-task env (one implementation): every
    scripted mode of every task, same instances, keys and length, gives bit-identical rollouts."""
    multi = make("kuka")
    for name in KUKA:
        params, ref = scripted_all_modes(name)
        out = scripted_rollouts(multi, params, list(modes(name)), jax.random.PRNGKey(12), task=name,
                                length=make(name).episode_length)
        for k in ("reward", "ee_pos", "force", "tilt", "action", "done"):
            np.testing.assert_array_equal(out[k], ref[k], err_msg=f"{name} {k}")


def test_mixed_task_lanes_in_one_program_match_the_single_task_envs():
    """Scripted full solutions of all four tasks as lanes of ONE multi-env program (500 steps): the
    single-task envs' curves and returns, nothing counted after an instance's own truncation.

    Not bit-identical: XLA:CPU vectorises a batch of lanes differently by its size and content (a
    lane of 1, 2, 3 or 5 differs from a lane of 4 or 8 at the last bit, measured) and the closed loop
    grows that to ~5e-4 in a step's reward; the normalised returns agree to 1e-4."""
    from lepjax.envs.scripted import make_scripted_policy, script

    multi = make("kuka")
    single = {name: scripted_all_modes(name) for name in KUKA}
    params = jax.tree.map(lambda *x: jnp.stack(x), *[jax.tree.map(lambda y: y[0], single[n][0]) for n in KUKA])
    key = jax.random.split(jax.random.PRNGKey(12), N_SCRIPTED)[0]  # instance 0's key in scripted_rollouts
    init, policy = make_scripted_policy(multi)

    def one(k, p):  # every task's "full" script is script() (circle's press=0 only matters on a table)
        return rollout(multi, lambda ps, o, s, pp, t: policy(ps, o, s, (pp, script()), t), k, p, init)

    out = jax.jit(jax.vmap(one))(jnp.stack([key] * 4), params)
    assert out["reward"].shape == (4, 500)
    ok_multi = jax.vmap(lambda tr, p: physical_success(None, tr, p)[0])(out, params)
    lengths = np.asarray(episode_length_of(multi, params))
    for i, name in enumerate(KUKA):
        ref = jax.tree.map(lambda x: x[0, 0], single[name][1])
        n = make(name).episode_length
        assert lengths[i] == n
        np.testing.assert_allclose(out["reward"][i, :n], ref["reward"], atol=2e-3, err_msg=name)
        np.testing.assert_allclose(out["ee_pos"][i, :n], ref["ee_pos"], atol=2e-4, err_msg=name)
        np.testing.assert_allclose(out["reward"][i].sum() / lengths[i], ref["reward"].sum() / n, atol=1e-4, err_msg=name)
        assert bool(out["truncated"][i, n - 1]) and np.all(np.asarray(out["reward"][i, n:]) == 0)
        assert np.all(np.asarray(out["alive"][i, :n])) and not np.any(np.asarray(out["alive"][i, n:]))
        ok_single = physical_success(name, ref, jax.tree.map(lambda x: x[0], single[name][0]))[0]
        assert bool(ok_multi[i]) and bool(ok_single)
        if name not in C.TABLE_TASKS:
            assert np.all(np.asarray(out["force"][i]) == 0.0)  # the far table is never touched


def test_tasks_without_table_never_touch_it():
    """The same downward push from the same start: the force instance meets the table, the reach
    instance (its table moved away) reads exactly zero force all along."""
    multi = make("kuka")
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    params = jax.vmap(lambda i, k: multi.sample_params(k, i))(jnp.array([1, 0], jnp.int32), keys)

    def run(p):
        _, s = multi.reset(jax.random.PRNGKey(5), p)

        def body(s, _):
            jp, _ = A.ee_jacobian(multi.arm, s.data)
            a = jnp.clip(jp.T @ jnp.array([0.0, 0.0, -30.0]) / jnp.asarray(C.ACTION_TORQUE_SCALE), -1, 1)
            obs, s, *_ = multi.step(None, s, a, p)
            return s, (obs[14:], s.ee_pos[2])

        return jax.lax.scan(body, s, None, length=150)[1]

    force, z = jax.jit(jax.vmap(run))(params)
    assert np.asarray(force[0, :, 2]).max() > 5.0  # pressing on the table
    assert np.all(np.asarray(force[1]) == 0.0) and float(z[1].min()) < C.SURFACE_Z - 0.05  # through where it would be


def test_reset_is_kinematics_only_and_steps_exactly_like_a_full_forward_reset():
    """The cheap reset (kinematics, force 0) gives the same observation, and the same next steps,
    as a reset that ran the full forward pass (what it did before issue 14)."""
    from mujoco import mjx

    env, reset, step, _ = jitted("force")
    p = params_of("force")
    obs, s = reset(jax.random.PRNGKey(2), p)
    full = jax.jit(lambda d: mjx.forward(env.mjx_model, d))(s.data)
    assert float(full.sensordata[env.arm.sensor_adr]) == 0.0  # no contact at the start
    s_full = s.replace(data=full)
    np.testing.assert_array_equal(obs, env.observation(s_full))
    for f in ("site_xpos", "site_xmat", "xanchor", "xaxis"):
        np.testing.assert_array_equal(getattr(s.data, f), getattr(full, f))
    acts = 0.5 * np.random.default_rng(0).uniform(-1, 1, (3, 7)).astype(np.float32)
    for a in acts:
        o1, s, r1, _, _ = step(None, s, jnp.asarray(a), p)
        o2, s_full, r2, _, _ = step(None, s_full, jnp.asarray(a), p)
        np.testing.assert_array_equal(o1, o2)
        assert float(r1) == float(r2)


# --- point mass --------------------------------------------------------------------------------------
def test_pointmass_expert_reaches_the_goal_at_fixed_speed():
    env = make("pointmass")
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(0), 16))
    pol = lambda ps, obs, s, p, t: (pointmass_expert(obs, p), ps)
    out = jax.jit(jax.vmap(lambda k, p: rollout(env, pol, k, p)))(jax.random.split(jax.random.PRNGKey(1), 16), params)
    steps = np.linalg.norm(np.diff(np.asarray(out["obs"]), axis=1), axis=-1)
    np.testing.assert_allclose(steps, env.speed, rtol=1e-4)
    final = np.linalg.norm(np.asarray(out["obs"][:, -1]) - np.asarray(params.goal), axis=-1)
    assert final.max() <= env.speed + 1e-5
    with pytest.raises(ValueError, match="outside the arena"):
        env.reset(jax.random.PRNGKey(0), params.__class__(jnp.array([3.0, 0.0]), jnp.zeros(2)))
