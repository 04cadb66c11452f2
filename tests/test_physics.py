"""The KUKA LWR 4+ model and its physics: the MJCF's limits, masses and solver, gravity compensation,
MJX against plain MuJoCo in free motion and in contact, the reported contact force (CPU, tiny batches;
the tasks, resets and sampling: tests/test_envs.py)."""
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from test_envs import KUKA, jitted, params_of

from lepjax.envs import make
from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs.reference import PlainArm
from lepjax.envs.scripted import DAMPING_COMPENSATION, scripted_rollouts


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


def test_one_model_with_the_table_placed_per_task():
    """Every KUKA env shares one scene: the table is at TABLE_Z in the contact tasks and far below
    the arm's reach in the others (a mocap body, set per instance at reset)."""
    for name in KUKA + ("kuka",):
        env = make(name)
        names = [env.mj_model.geom(i).name for i in range(env.mj_model.ngeom)]
        assert "table_top" in names and env.mj_model.nmocap == 1
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    params = jax.vmap(lambda i, k: make("kuka").sample_params(k, i))(jnp.arange(4), keys)
    _, s = jax.jit(jax.vmap(make("kuka").reset))(keys, params)
    z = np.asarray(s.data.mocap_pos[:, 0, 2])
    np.testing.assert_allclose(z, [C.TABLE_AWAY_Z, C.TABLE_Z, C.TABLE_AWAY_Z, C.TABLE_Z])
    assert [make(t).has_table for t in KUKA] == [False, True, False, True] and make("kuka").has_table is None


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


def test_reported_force_is_that_of_the_returned_state_at_impact():
    """Issue 14: the observed force is the contact force of the state the step returns, as plain
    MuJoCo C gives it for that state (``mj_step``, then ``mj_forward`` on the new state, then
    ``mj_contactForce`` of the tip contacts rotated to the world). What ``mj_contactForce`` reads
    straight after ``mj_step`` is the contact of the state *before* the last integration; at the
    impact the two differ by far more than the tolerance, so the test tells them apart."""
    env, reset, step, _ = jitted("force")
    params, out = pressing_rollout()
    p = jax.tree.map(lambda x: x[0], params)
    _, s = reset(jax.random.split(jax.random.split(jax.random.PRNGKey(6), 2)[0])[0], p)
    actions = np.asarray(out["action"][0, 0])
    first = int(np.argmax(np.asarray(out["force"][0, 0, :, 2]) > 0))
    assert first > 5, "the scripted controller starts in the air"
    ref = PlainArm(env)
    ref.set_state(np.asarray(s.data.qpos, np.float64), np.zeros(7))
    stale_gap = []
    for t, a in enumerate(actions[: first + 4]):
        obs, s, _, _, _ = step(None, s, jnp.asarray(a), p)
        ref.step(np.asarray(a, np.float64))
        if t >= first - 1:
            stale = ref.tip_force_world(refresh=False)  # before refreshing ref.data
            fresh = ref.tip_force_world()
            np.testing.assert_allclose(np.asarray(obs[14:]), fresh, atol=0.05, rtol=0.01)
            np.testing.assert_allclose(np.asarray(s.force), fresh, atol=0.05, rtol=0.01)
            stale_gap.append(abs(stale[2] - fresh[2]) / max(fresh[2], 1.0))
    assert max(stale_gap) > 0.05, stale_gap  # the stale reading is not within the tolerance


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
