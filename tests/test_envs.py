"""The KUKA LWR 4+ MJCF, the MJX environments of the four tasks and the point-mass world (CPU, tiny batches)."""
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lepjax.envs import AutoReset, make, physical_success, rollout, threshold
from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs.pointmass import pointmass_expert
from lepjax.envs.reference import PlainArm
from lepjax.envs.scripted import DAMPING_COMPENSATION, modes, scripted_rollouts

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


# --- the MJCF --------------------------------------------------------------------------------------
@pytest.mark.parametrize("xml", [A.FREE_XML, A.TABLE_XML])
def test_mjcf_loads_with_documented_limits_and_masses(xml):
    m = mujoco.MjModel.from_xml_path(str(xml))
    assert (m.nq, m.nv, m.nu) == (7, 7, 7)
    np.testing.assert_allclose(m.jnt_range[:, 1], C.JOINT_LIMITS, rtol=1e-4)
    np.testing.assert_allclose(m.jnt_range[:, 0], -C.JOINT_LIMITS, rtol=1e-4)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], C.TORQUE_LIMITS)
    links = [m.body(f"link{i}").mass[0] for i in range(1, 8)]
    np.testing.assert_allclose(links, [2.35, 2.35, 2.35, 2.35, 1.6, 1.5, 0.1])
    assert m.body("tool").mass[0] == pytest.approx(0.2)
    moving = [m.body(f"link{i}").id for i in range(1, 8)] + [m.body("tool").id]
    inertia = m.body_inertia[moving]  # principal moments of every moving body
    assert np.all(inertia > 0)
    a, b, c = inertia.T
    assert np.all(a + b >= c - 1e-12) and np.all(a + c >= b - 1e-12) and np.all(b + c >= a - 1e-12)
    # only the tip can collide; the table exists only in the table scene
    colliders = [m.geom(i).name for i in range(m.ngeom) if m.geom_contype[i] or m.geom_conaffinity[i]]
    assert colliders == (["table_top", "tip"] if xml == A.TABLE_XML else ["tip"])


@pytest.mark.parametrize("xml", [A.FREE_XML, A.TABLE_XML])
def test_mjcf_gravity_compensation_and_solver_settings(xml):
    """g(q) comes from MuJoCo's gravcomp on every body a joint moves, through the actuators, and the
    sum is clamped at the torque limits; one Newton iteration (no MJX while_loop: README "Solver")."""
    m = mujoco.MjModel.from_xml_path(str(xml))
    moving = np.asarray(A.ArmModel(table=xml == A.TABLE_XML).subtree_mass).sum(0) > 0
    np.testing.assert_array_equal(m.body_gravcomp, moving.astype(float))
    assert m.jnt_actgravcomp.all() and m.jnt_actfrclimited.all()
    np.testing.assert_allclose(m.jnt_actfrcrange, np.stack([-C.TORQUE_LIMITS, C.TORQUE_LIMITS], -1))
    assert (m.opt.solver, m.opt.iterations) == (mujoco.mjtSolver.mjSOL_NEWTON, 1)


def test_joint_torque_is_policy_plus_gravity():
    """Saturated actions: the joint torque MJX applies is clip(scale a + g(q), +-limits) (plain MuJoCo's g)."""
    env, reset, step, _ = jitted("reach")
    p = params_of("reach")
    _, s = reset(jax.random.PRNGKey(4), p)
    ref = PlainArm(env)
    for a in (np.ones(7), -np.ones(7)):
        ref.set_state(np.asarray(s.data.qpos, np.float64), np.zeros(7))
        expected = ref.torque(a)
        assert np.abs(ref.gravity(ref.data.qpos)).max() > 1.0  # gravity matters at this pose
        first = np.asarray(jax.jit(lambda d, a: env.physics_step(d, a).qfrc_actuator)(s.data, jnp.asarray(a, jnp.float32)))
        np.testing.assert_allclose(first, expected, atol=1e-3, rtol=1e-5)


def test_table_only_in_contact_tasks():
    for name in KUKA:
        env = make(name)
        names = [env.mj_model.geom(i).name for i in range(env.mj_model.ngeom)]
        assert ("table_top" in names) == (name in ("force", "circle_force")) == env.has_table


def test_gravity_torque_equals_mujoco_gravcomp():
    env = make("force")
    ref = PlainArm(env)
    rng = np.random.default_rng(0)
    from mujoco import mjx

    f = jax.jit(lambda q: A.gravity_torque(env.arm, mjx.kinematics(env.mjx_model, mjx.make_data(env.mjx_model).replace(qpos=q))))
    for _ in range(5):
        q = C.HOME_QPOS + rng.uniform(-1, 1, 7)
        np.testing.assert_allclose(np.asarray(f(jnp.asarray(q, jnp.float32))), ref.gravity(q), atol=2e-3, rtol=1e-3)


# --- physics -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["reach", "force"])
def test_zero_action_holds_pose_for_two_seconds(name):
    env, reset, _, _ = jitted(name)
    p = params_of(name)
    obs0, s = reset(jax.random.PRNGKey(3), p)

    @jax.jit
    def hold(s):
        return jax.lax.scan(lambda s, _: (env.step(None, s, jnp.zeros(7), p)[1], s.ee_pos), s, None, length=200)

    s_end, ee = hold(s)
    # tolerance: 1 mrad on every joint, 1 mm of tip motion, over 2 s (200 control steps)
    assert np.abs(np.asarray(s_end.data.qpos) - np.asarray(obs0[:7])).max() < 1e-3
    assert np.linalg.norm(np.asarray(ee) - np.asarray(s.ee_pos), axis=-1).max() < 1e-3


def _mjx_vs_plain(name, state, actions, p):
    env, _, step, _ = jitted(name)
    ref = PlainArm(env)
    ref.set_state(np.asarray(state.data.qpos, np.float64), np.asarray(state.data.qvel, np.float64))
    for a in actions:
        obs, state, _, _, info = step(None, state, jnp.asarray(a, jnp.float32), p)
        tau = ref.step(np.asarray(a, np.float64))
        np.testing.assert_allclose(np.asarray(info["torque"]), tau, atol=0.05, rtol=1e-3)
        np.testing.assert_allclose(np.asarray(state.data.qpos), ref.data.qpos, atol=2e-4)
        np.testing.assert_allclose(np.asarray(state.data.qvel), ref.data.qvel, atol=5e-3)
        np.testing.assert_allclose(np.asarray(obs[14:]), ref.tip_force_world(), atol=0.05, rtol=0.02)
    return state


def test_mjx_matches_plain_mujoco_in_free_motion():
    env, reset, _, _ = jitted("reach")
    p = params_of("reach")
    _, s = reset(jax.random.PRNGKey(1), p)
    actions = 0.3 * np.random.default_rng(1).uniform(-1, 1, (10, 7))
    _mjx_vs_plain("reach", s, actions, p)


@functools.lru_cache(maxsize=None)
def pressing_rollout():
    """Scripted full solution of the force task on 2 instances (used by several tests)."""
    env = make("force")
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(5), 2))
    return params, scripted_rollouts(env, params, ["full"], jax.random.PRNGKey(6))


def test_mjx_matches_plain_mujoco_pressing_on_table_and_force_is_mj_contactForce():
    env, reset, step, _ = jitted("force")
    params, out = pressing_rollout()
    p = jax.tree.map(lambda x: x[0], params)
    # replay the scripted actions from reset to a pressing state, then compare step by step
    _, s = reset(jax.random.split(jax.random.split(jax.random.PRNGKey(6), 2)[0])[0], p)
    actions = np.asarray(out["action"][0, 0])
    for a in actions[:250]:
        _, s, _, _, _ = step(None, s, jnp.asarray(a), p)
    assert float(s.force[2]) > 3.0, "the scripted controller should be pressing by now"
    _mjx_vs_plain("force", s, actions[250:256], p)


def test_pressing_with_jacobian_transpose_gives_the_commanded_force():
    env, reset, step, _ = jitted("force")
    p = params_of("force")
    f_cmd = 10.0  # N downward, applied as J^T f on top of gravity compensation

    def policy(s):
        jp, jr = A.ee_jacobian(env.arm, s.data)
        xy = 300.0 * (p.goal[:2] - s.ee_pos[:2]) - 35.0 * (jp @ s.data.qvel)[:2]
        f = jnp.concatenate([xy, jnp.array([-f_cmd])])
        m = 25.0 * jnp.cross(A.tool_axis(env.arm, s.data), jnp.array([0.0, 0.0, -1.0])) - 2.5 * (jr @ s.data.qvel)
        # the joints' viscous friction slows the settling: feed part of it forward, as the scripted
        # controllers do (a static J^T f needs no compensation once the arm is at rest)
        tau = jp.T @ f + jr.T @ m + DAMPING_COMPENSATION * damping * s.data.qvel
        return jnp.clip(tau / jnp.asarray(C.ACTION_TORQUE_SCALE), -1, 1)

    damping = jnp.asarray(env.mj_model.dof_damping, jnp.float32)

    @jax.jit
    def run(s):
        return jax.lax.scan(lambda s, _: (env.step(None, s, policy(s), p)[1], s.force), s, None, length=400)

    _, s = reset(jax.random.PRNGKey(0), p)
    _, forces = run(s)
    fz = np.asarray(forces[-50:, 2])
    assert np.all(fz > 0)
    assert abs(fz.mean() - f_cmd) / f_cmd < 0.03, fz.mean()


# --- tasks, thresholds, physical criteria ------------------------------------------------------------
@pytest.mark.parametrize("name", KUKA)
def test_scripted_full_solution_beats_threshold_and_partials_do_not(name):
    env = make(name)
    n = 3
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(11), n))
    names = list(modes(name))
    out = scripted_rollouts(env, params, names, jax.random.PRNGKey(12))
    score = np.asarray(out["reward"].sum(-1)) / env.episode_length
    phys = np.asarray(jax.vmap(jax.vmap(lambda tr, pp: physical_success(name, tr, pp)[0]), in_axes=(0, None))(out, params))
    thr = threshold(name)
    assert np.all(score[0] > thr), (name, score[0])
    assert phys[0].all()
    for i, mode in enumerate(names[1:], start=1):
        assert np.all(score[i] < thr), (name, mode, score[i])
        assert not phys[i].any(), (name, mode)
    assert np.all((score >= 0) & (score <= 1))


@pytest.mark.parametrize("name", KUKA + ("pointmass",))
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
        if not env.has_table:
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
