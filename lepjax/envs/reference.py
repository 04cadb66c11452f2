"""The same control law on plain MuJoCo (C, float64), to check the MJX environment against it.

``PlainArm(env)`` steps ``env.mj_model`` with ctrl = clip(ACTION_TORQUE_SCALE * a) (the model adds
MuJoCo's gravity compensation through the actuators and clips the sum), five physics steps per
action, and reads the tip force with ``mj_contactForce`` in the world frame, of the state after the
step (``mj_forward`` on it first: ``mj_step`` leaves the contacts of the state before its integration).
The table (a mocap body) is at the height of the env's task, or of ``table_z``.
"""
import mujoco
import numpy as np

from lepjax.envs import kuka_constants as C


class PlainArm:
    def __init__(self, env, table_z=None):
        self.model = env.mj_model
        self.data = mujoco.MjData(self.model)
        self._grav_data = mujoco.MjData(self.model)
        self.tip = self.model.geom("tip").id
        self.ee = self.model.site("ee").id
        if table_z is None:
            if env.task is None:
                raise ValueError("PlainArm of the multi-task env: give table_z (tasks.table_height(params))")
            table_z = C.TABLE_Z if env.task in C.TABLE_TASKS else C.TABLE_AWAY_Z
        mocap = self.model.body_mocapid[self.model.body("table").id]
        for d in (self.data, self._grav_data):
            d.mocap_pos[mocap, 2] = table_z

    def set_state(self, qpos, qvel):
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    def gravity(self, qpos):
        """g(q), (7,) N m: MuJoCo's gravity compensation (``qfrc_gravcomp``) at ``qpos``."""
        self._grav_data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self._grav_data)
        return self._grav_data.qfrc_gravcomp.copy()

    def torque(self, action):
        """The joint torque clip(scale a + g(q), +-limits) at the current state, (7,) N m, computed here."""
        tau = C.ACTION_TORQUE_SCALE * np.clip(action, -1, 1) + self.gravity(self.data.qpos)
        return np.clip(tau, -C.TORQUE_LIMITS, C.TORQUE_LIMITS)

    def step(self, action):
        """One control step (CONTROL_SUBSTEPS physics steps); returns the joint torque of the last one,
        checked against ``torque()`` (the model's gravcomp/clamp must give the stated control law)."""
        for _ in range(C.CONTROL_SUBSTEPS):
            expected = self.torque(action)
            self.data.ctrl[:] = np.clip(C.ACTION_TORQUE_SCALE * np.clip(action, -1, 1), -C.TORQUE_LIMITS, C.TORQUE_LIMITS)
            mujoco.mj_step(self.model, self.data)
            if not np.allclose(self.data.qfrc_actuator, expected, atol=1e-6 * C.TORQUE_LIMITS.max()):
                raise AssertionError(f"model torque {self.data.qfrc_actuator} != clip(scale a + g(q)) {expected}")
        return self.data.qfrc_actuator.copy()

    def tip_force_world(self, refresh=True):
        """Sum over tip contacts of the force the other geom exerts on the tip, world frame (3,) N, of
        the current state (``refresh``: ``mj_forward`` first; it changes nothing the next ``mj_step``
        uses). ``refresh=False``: what ``mj_contactForce`` reads straight after ``mj_step``, the
        contacts and forces of the state *before* that step's integration."""
        if refresh:
            mujoco.mj_forward(self.model, self.data)
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            if self.tip not in (con.geom1, con.geom2):
                continue
            mujoco.mj_contactForce(self.model, self.data, i, f6)
            world = con.frame.reshape(3, 3).T @ f6[:3]  # force of geom1 on geom2
            total += world if con.geom2 == self.tip else -world
        return total

    def ee_position(self):
        return self.data.site_xpos[self.ee].copy()
