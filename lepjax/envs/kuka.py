"""The torque-controlled KUKA LWR 4+ on the four tasks, as a pure functional environment over MJX.

One implementation and one MJX model (the arm + a table on a mocap body) for all four tasks: the task
is part of the instance (``TaskParams.task_id``), which sets the table height (at TABLE_Z in the
contact tasks, far out of reach in the others), the episode length and the reward weights.
``KukaEnv()`` (``envs.make("kuka")``) takes instances of any task, so lanes of mixed tasks run in one
vmapped program; its static ``episode_length`` is the longest (500) and every instance truncates at
its own (``tasks.episode_length_of``). ``KukaEnv("reach")`` etc. are views of the same code that
sample, and accept, only their task, with that task's static ``episode_length``.

Observation (17,), the same in every task (paper Sec. IV-A): joint positions (7) [rad], joint
velocities (7) [rad/s], contact force on the tip in the world frame (3) [N, +z = table pushes up].
Action (7,) in [-1, 1]; joint torque tau = clip(ACTION_TORQUE_SCALE * a + g(q), +-TORQUE_LIMITS), with
g(q) recomputed every physics step (as the KUKA controller adds it on board). The MJCF does the g(q)
and the clip inside MuJoCo (gravcomp through the actuators, robots/kuka_lwr/README.md "Control").

The physics is traced with MJX's small Cholesky factors written out (``small_cholesky``; the same
physics to float rounding, no cuSOLVER calls on a GPU); ``KukaEnv(cholesky="mjx")`` keeps MJX's own.
"""
import contextlib

import jax
import jax.numpy as jnp
from mujoco import mjx

from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs import small_cholesky
from lepjax.envs import tasks as T
from lepjax.envs.base import check_action
from lepjax.pytree import pytree_dataclass


@pytree_dataclass
class KukaState:
    """data: MJX data of the state (forward pass done); t: control steps done (int32);
    ee_pos (3,) m, ee_vel (3,) m/s (mean over the last control step), tilt () rad, force (3,) N."""

    data: mjx.Data
    t: jax.Array
    ee_pos: jax.Array
    ee_vel: jax.Array
    tilt: jax.Array
    force: jax.Array


CHOLESKY_KINDS = ("unrolled", "mjx")  # written out (small_cholesky) / MJX's jax.scipy.linalg calls


class KukaEnv:
    """``KukaEnv()``: every task, from the instance; ``KukaEnv(task)``: one of ``kuka_constants.TASKS``.
    ``cholesky``: one of ``CHOLESKY_KINDS``, how MJX's small dense factorisations are traced."""

    observation_size = 17
    action_size = C.N_JOINTS

    def __init__(self, task: str | None = None, cholesky: str = "unrolled"):
        if task is not None and task not in C.TASKS:
            raise ValueError(f"unknown KUKA task {task!r}; expected one of {C.TASKS} (or None: all tasks)")
        if cholesky not in CHOLESKY_KINDS:
            raise ValueError(f"unknown cholesky={cholesky!r}; expected one of {CHOLESKY_KINDS}")
        self.task = task
        self.cholesky = cholesky
        self.name = task or "kuka"
        self.has_table = None if task is None else task in C.TABLE_TASKS  # per instance in the multi env
        self.episode_length = C.MAX_EPISODE_STEPS if task is None else C.EPISODE_STEPS[task]
        # the fewest steps between two time-limit cuts of one env (the replay sizes its ring of final
        # observations by it): the shortest task's episode for the multi-task env
        self.min_episode_length = min(C.EPISODE_STEPS.values()) if task is None else self.episode_length
        self.arm = A.ArmModel(table=True)
        self.mj_model = self.arm.mj_model
        self.mjx_model = self.arm.mjx_model
        self._scale = jnp.asarray(C.ACTION_TORQUE_SCALE, jnp.float32)
        self._limits = jnp.asarray(C.TORQUE_LIMITS, jnp.float32)
        self._vel_guard = jnp.asarray(C.SAFETY_VELOCITY_FACTOR * C.VELOCITY_LIMITS, jnp.float32)

    def __repr__(self):
        args = [repr(self.task)] if self.task else []
        args += [] if self.cholesky == "unrolled" else [f"cholesky={self.cholesky!r}"]
        return f"KukaEnv({', '.join(args)})"

    # -- task instances ------------------------------------------------------------------------------
    def sample_params(self, key: jax.Array, task=None) -> T.TaskParams:
        """One random instance of this env's task; the multi env draws the task uniformly unless
        ``task`` (a name or an int32 id, traceable) is given."""
        if self.task is not None:
            if task is not None and task not in (self.task, C.TASK_IDS[self.task]):
                raise ValueError(f"{self.name}: this env only samples {self.task!r}, got task={task!r}")
            return T.sample_params(self.task, key)
        if task is None:
            key, k_task = jax.random.split(key)
            task = jax.random.randint(k_task, (), 0, len(C.TASKS))
        return T.sample_params(task, key)

    def validate_params(self, params: T.TaskParams) -> None:
        T.validate_params(self.task, params)

    def episode_length_of(self, params: T.TaskParams) -> jax.Array:
        """The instance's own episode length (int32; shape of ``params.task_id``)."""
        return T.episode_length_of(params)

    # -- physics -------------------------------------------------------------------------------------
    def policy_torque(self, action: jax.Array) -> jax.Array:
        """The policy part of the torque, (7,) N m, written to ``ctrl``; MuJoCo adds g(q) and clips."""
        return jnp.clip(self._scale * action, -self._limits, self._limits)

    def physics_step(self, d: mjx.Data, action: jax.Array) -> mjx.Data:
        """One 2 ms physics step with the action held; gravity compensation of the current q."""
        return mjx.step(self.mjx_model, d.replace(ctrl=self.policy_torque(action)))

    def refresh(self, d: mjx.Data) -> mjx.Data:
        """Everything derived from the state (qpos, qvel, ctrl held) recomputed for the state itself.

        ``mjx.step`` integrates after its forward pass, so it leaves the pose *and* the contact force
        of the previous physics substep (one substep old: at an impact 219 N where the returned state's
        own is 186 N). A full forward pass gives both of the returned state; it does not change the
        physics (the next ``mjx.step`` starts with the same forward pass, from the same warm start).
        """
        return mjx.forward(self.mjx_model, d)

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
        """Home pose (tool down) + uniform joint noise of +-START_NOISE rad, zero velocity, the
        instance's table height.

        Kinematics only: no contact is possible there (the tip is >= START_TIP_MIN_CLEARANCE above
        the table), so the force is 0, and the first ``step`` begins with a full forward pass anyway.
        """
        self.validate_params(params)
        q = jnp.asarray(C.HOME_QPOS, jnp.float32) + jax.random.uniform(
            key, (C.N_JOINTS,), minval=-C.START_NOISE, maxval=C.START_NOISE
        )
        d = mjx.make_data(self.mjx_model).replace(qpos=q)
        if self.arm.table_mocap is not None:  # (always, but for the table-less model of comparisons)
            d = d.replace(mocap_pos=d.mocap_pos.at[self.arm.table_mocap, 2].set(T.table_height(params)))
        d = mjx.kinematics(self.mjx_model, d)
        pos = A.ee_position(self.arm, d)
        state = KukaState(d, jnp.zeros((), jnp.int32), pos, jnp.zeros(3), A.tilt_angle(A.tool_axis(self.arm, d)),
                          jnp.zeros(3))
        return self.observation(state), state

    def step(self, key: jax.Array, state: KukaState, action: jax.Array, params: T.TaskParams):
        """Advance one 10 ms control step (5 physics steps). ``key`` is unused (deterministic physics).

        Truncation at the instance's own episode length (``tasks.episode_length_of``)."""
        del key
        check_action(action, self.action_size, self.name)
        finite = jnp.all(jnp.isfinite(action))
        a = jnp.clip(jnp.where(finite, action, 0.0), -1.0, 1.0)

        def sub(d, _):
            return self.physics_step(d, a), None

        with small_cholesky.unrolled_cholesky() if self.cholesky == "unrolled" else contextlib.nullcontext():
            d, _ = jax.lax.scan(sub, state.data, None, length=C.CONTROL_SUBSTEPS)
            d = self.refresh(d)
        new = self._measure(d, state.t + 1, state.ee_pos)
        obs = self.observation(new)
        terms = T.reward_terms(params, new.ee_pos, new.ee_vel, new.tilt, new.force)
        unsafe = ~jnp.all(jnp.isfinite(obs)) | jnp.any(jnp.abs(d.qvel) > self._vel_guard) | ~finite
        terminated = unsafe
        truncated = (new.t >= T.episode_length_of(params)) & ~terminated
        r = jnp.where(terminated, 0.0, T.reward(params, terms)).astype(jnp.float32)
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
