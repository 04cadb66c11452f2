"""Arm-level physics helpers on MJX data of the LWR 4+ model: gravity torque, EE pose, Jacobian,
contact force in the world frame. Single-example functions (vmap them); no task logic here."""
from pathlib import Path
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx


ROBOT_DIR = Path(os.environ.get("LEPJAX_ROBOT_DIR", Path(__file__).resolve().parents[2] / "robots" / "kuka_lwr"))
FREE_XML = ROBOT_DIR / "lwr4p.xml"  # the arm alone (no table): only for comparisons (bench_step_cost)
TABLE_XML = ROBOT_DIR / "scene_table.xml"  # the arm + the mocap table: the model of every task


class ArmModel:
    """The compiled MuJoCo model (``mj_model``), its MJX copy (``mjx_model``) and index tables.

    ``table=True`` (every env): the scene with the table on a mocap body (``table_mocap``: its index
    in ``Data.mocap_pos``), whose height each environment sets; ``False``: the arm alone.
    """

    def __init__(self, table: bool = True):
        path = TABLE_XML if table else FREE_XML
        if not path.exists():
            raise FileNotFoundError(f"robot MJCF not found at {path}; set LEPJAX_ROBOT_DIR")
        self.table = table
        self.mj_model = mujoco.MjModel.from_xml_path(str(path))
        self.mjx_model = mjx.put_model(self.mj_model)
        m = self.mj_model
        self.ee_site = m.site("ee").id
        self.tool_body = m.body("tool").id
        # Bodies moved by joint j in this serial chain: every body at or below the joint's body.
        jbody = m.jnt_bodyid.copy()
        desc = np.zeros((m.njnt, m.nbody))
        for b in range(m.nbody):
            a = b
            while a > 0:
                desc[np.nonzero(jbody == a)[0], b] = 1.0
                a = m.body_parentid[a]
        self.subtree_mass = jnp.asarray(desc * m.body_mass[None, :])  # (7, nbody) kg
        self.sensor_adr = int(m.sensor("tip_table").adr[0]) if table else None
        self.table_mocap = int(m.body_mocapid[m.body("table").id]) if table else None
        self.table_geom = m.geom("table_top").id if table else None


def gravity_torque(arm: ArmModel, d: mjx.Data) -> jax.Array:
    """g(q), (7,) N m: the joint torques that hold the arm static against gravity.

    Needs ``d.xipos, d.xanchor, d.xaxis`` of the current ``qpos`` (``mjx.kinematics``).
    tau_j = a_j . sum_b m_b (c_b - p_j) x (-gravity), over the bodies b moved by joint j.
    """
    g = -jnp.asarray(arm.mj_model.opt.gravity)  # (3,) upward
    lever = d.xipos[None, :, :] - d.xanchor[:, None, :]  # (7, nbody, 3)
    moment = jnp.einsum("jb,jbk->jk", arm.subtree_mass, jnp.cross(lever, g))
    return jnp.sum(moment * d.xaxis, axis=-1)


def ee_position(arm: ArmModel, d: mjx.Data) -> jax.Array:
    """Tip-centre (EE) position in the world frame, (3,) m."""
    return d.site_xpos[arm.ee_site]


def tool_axis(arm: ArmModel, d: mjx.Data) -> jax.Array:
    """Unit vector along the tool, flange -> tip, world frame (3,)."""
    return d.site_xmat[arm.ee_site][:, 2]


def tilt_angle(axis: jax.Array) -> jax.Array:
    """Angle [rad] between the tool axis and straight down."""
    return jnp.arccos(jnp.clip(-axis[2], -1.0, 1.0))


def ee_jacobian(arm: ArmModel, d: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """Translational and rotational Jacobians of the EE, each (3, 7), from ``d.xanchor/xaxis``."""
    p = ee_position(arm, d)
    jr = d.xaxis  # (7, 3)
    jp = jnp.cross(jr, p[None, :] - d.xanchor)
    return jp.T, jr.T


def contact_force_world(arm: ArmModel, d: mjx.Data) -> jax.Array:
    """Force the table exerts on the tip, world frame (3,) N; pressing down reads +z. Zero without table.

    From the contact sensor (``found force normal tangent``): f = f_n n + f_t1 t + f_t2 (n x t), the
    force along the sensor frame. MuJoCo C orients that frame tip -> table (the force of geom1, the
    tip, on geom2); MJX orients it by geom id, which is the same only while the table's geom id is
    the lower one (robots/kuka_lwr/scene_table.xml). So the sign comes from the frame itself: the
    normal force on the tip points out of the table (its plane's z axis). Needs ``mjx.forward``.
    """
    if not arm.table:
        return jnp.zeros(3)
    s = d.sensordata[arm.sensor_adr: arm.sensor_adr + 10]
    found, f, n, t = s[0], s[1:4], s[4:7], s[7:10]
    world = f[0] * n + f[1] * t + f[2] * jnp.cross(n, t)
    out_of_table = d.geom_xmat[arm.table_geom][:, 2]
    return jnp.where(found > 0, jnp.sign(jnp.dot(n, out_of_table)) * world, 0.0)
