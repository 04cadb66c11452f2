"""The torque-controlled KUKA LWR 4+ on the four tasks, as a pure functional environment over MJX.

Observation (17,), the same in every task (paper Sec. IV-A): joint positions (7) [rad], joint
velocities (7) [rad/s], contact force on the tip in the world frame (3) [N, +z = table pushes up].
Action (7,) in [-1, 1]; joint torque tau = clip(ACTION_TORQUE_SCALE * a + g(q), +-TORQUE_LIMITS), with
g(q) recomputed every physics step (as the KUKA controller adds it on board). The MJCF does the g(q)
and the clip inside MuJoCo (gravcomp through the actuators, robots/kuka_lwr/README.md "Control"):
one kinematics pass per physics step instead of two.
"""
import jax
import jax.numpy as jnp
from mujoco import mjx

from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs import tasks as T
from lepjax.envs.base import check_action
from lepjax.pytree import pytree_dataclass


@pytree_dataclass
class KukaState:
    """data: MJX data after the last physics step; t: control steps done (int32);
    ee_pos (3,) m, ee_vel (3,) m/s (mean over the last control step), tilt () rad, force (3,) N."""

    data: mjx.Data
    t: jax.Array
    ee_pos: jax.Array
    ee_vel: jax.Array
    tilt: jax.Array
    force: jax.Array


class KukaEnv:
    """One of "reach", "force", "circle", "circle_force". The table exists only in "force"/"circle_force"."""

    observation_size = 17
    action_size = C.N_JOINTS

    def __init__(self, task: str):
        if task not in C.TASKS:
            raise ValueError(f"unknown KUKA task {task!r}; expected one of {C.TASKS}")
        self.task = task
        self.name = task
        self.has_table = task in C.TABLE_TASKS
        self.episode_length = C.EPISODE_STEPS[task]
        self.arm = A.ArmModel(table=self.has_table)
        self.mj_model = self.arm.mj_model
        self.mjx_model = self.arm.mjx_model
        self._scale = jnp.asarray(C.ACTION_TORQUE_SCALE, jnp.float32)
        self._limits = jnp.asarray(C.TORQUE_LIMITS, jnp.float32)
        self._vel_guard = jnp.asarray(C.SAFETY_VELOCITY_FACTOR * C.VELOCITY_LIMITS, jnp.float32)

    def __repr__(self):
        return f"KukaEnv({self.task!r})"

    # -- task instances ------------------------------------------------------------------------------
    def sample_params(self, key: jax.Array) -> T.TaskParams:
        return T.sample_params(self.task, key)

    def validate_params(self, params: T.TaskParams) -> None:
        T.validate_params(self.task, params)

    # -- physics -------------------------------------------------------------------------------------
    def policy_torque(self, action: jax.Array) -> jax.Array:
        """The policy part of the torque, (7,) N m, written to ``ctrl``; MuJoCo adds g(q) and clips."""
        return jnp.clip(self._scale * action, -self._limits, self._limits)

    def physics_step(self, d: mjx.Data, action: jax.Array) -> mjx.Data:
        """One 2 ms physics step with the action held; gravity compensation of the current q."""
        return mjx.step(self.mjx_model, d.replace(ctrl=self.policy_torque(action)))

    def _measure(self, d: mjx.Data, t, prev_pos) -> KukaState:
        pos = A.ee_position(self.arm, d)
        vel = (pos - prev_pos) / C.CONTROL_DT
        tilt = A.tilt_angle(A.tool_axis(self.arm, d))
        return KukaState(d, t, pos, vel, tilt, A.contact_force_world(self.arm, d))

    def observation(self, state: KukaState) -> jax.Array:
        d = state.data
        return jnp.concatenate([d.qpos, d.qvel, state.force]).astype(jnp.float32)

    # -- gymnax-style API ----------------------------------------------------------------------------
    def reset(self, key: jax.Array, params: T.TaskParams):
        """Home pose (tool down) + uniform joint noise of +-START_NOISE rad, zero velocity."""
        self.validate_params(params)
        q = jnp.asarray(C.HOME_QPOS, jnp.float32) + jax.random.uniform(
            key, (C.N_JOINTS,), minval=-C.START_NOISE, maxval=C.START_NOISE
        )
        d = mjx.make_data(self.mjx_model).replace(qpos=q)
        d = mjx.forward(self.mjx_model, d)
        pos = A.ee_position(self.arm, d)
        state = self._measure(d, jnp.zeros((), jnp.int32), pos)
        return self.observation(state), state

    def step(self, key: jax.Array, state: KukaState, action: jax.Array, params: T.TaskParams):
        """Advance one 10 ms control step (5 physics steps). ``key`` is unused (deterministic physics)."""
        del key
        check_action(action, self.action_size, self.name)
        finite = jnp.all(jnp.isfinite(action))
        a = jnp.clip(jnp.where(finite, action, 0.0), -1.0, 1.0)

        def sub(d, _):
            return self.physics_step(d, a), None

        d, _ = jax.lax.scan(sub, state.data, None, length=C.CONTROL_SUBSTEPS)
        # mjx.step leaves kinematics of the pre-integration q; refresh so EE pose matches qpos.
        d = mjx.kinematics(self.mjx_model, d)
        new = self._measure(d, state.t + 1, state.ee_pos)
        obs = self.observation(new)
        terms = T.reward_terms(self.task, params, new.ee_pos, new.ee_vel, new.tilt, new.force)
        unsafe = ~jnp.all(jnp.isfinite(obs)) | jnp.any(jnp.abs(d.qvel) > self._vel_guard) | ~finite
        terminated = unsafe
        truncated = (new.t >= self.episode_length) & ~terminated
        r = jnp.where(terminated, 0.0, T.reward(self.task, terms)).astype(jnp.float32)
        obs = jnp.where(jnp.isfinite(obs), obs, 0.0)
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "nonfinite_action": ~finite,
            "terms": terms,
            "ee_pos": new.ee_pos,
            "ee_vel": new.ee_vel,
            "tilt": new.tilt,
            "force": new.force,
            "torque": d.qfrc_actuator,  # N m on the joints in the last physics step (policy + g(q), clipped)
        }
        return obs, new, r, terminated | truncated, info
