"""Scripted controllers that solve each KUKA task, and its partial versions (paper Sec. IV-C).

Operational-space PD on the tip (plus a PD on the tool axis and a null-space posture PD), and a
force PI loop along z when pressing the table. They read the privileged simulator state (EE pose,
Jacobian, measured force) and output the policy action a = tau / ACTION_TORQUE_SCALE, clipped to
[-1, 1]; the env adds gravity compensation itself. Every mode of a task is one ``Script`` pytree of
numbers, so all modes and instances of a task roll out as vmapped lanes of one compiled program.
Used to calibrate and freeze success thresholds (``lepjax.envs.success``) and as LEP data source.
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax import linalg
from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.envs import tasks as T
from lepjax.envs.base import concrete
from lepjax.pytree import pytree_dataclass

# Controller gains (ours; tuned on these tasks; the paper used no scripted controllers).
KP_POS, KD_POS = 600.0, 10.0  # N/m, N s/m (the joints' viscous friction adds most of the damping)
MAX_FORCE_CMD = 60.0  # N, clamp of the Cartesian PD force
# Fraction of the MJCF joint viscous friction fed forward (tau += c b qd, with qd of the control step).
# 1.0 made the reach controller worse (worst of 24 instances 0.615 vs 0.762 at 0.7, CPU 2026-12-13):
# the action is held for 10 ms, so full compensation of a delayed velocity under-damps the wrist.
DAMPING_COMPENSATION = 0.7
KP_ORI, KD_ORI = 25.0, 2.5  # N m/rad, N m s/rad, tool-axis alignment
KP_POST, KD_POST = 4.0, 1.5  # N m/rad, N m s/rad, null-space posture toward HOME_QPOS
KI_FORCE = 15.0  # 1/s, force-loop integral gain (N of command per N s of error)
KD_FORCE = 20.0  # N s/m, damping along z while regulating force
FORCE_ZONE = 0.01  # m, regulate force once the tip is within this height of the surface
APPROACH_TIME = 1.2  # s, circle tasks: time to reach the circle before tracking the moving point
HOVER = 0.03  # m, height of the "in the air" partial solutions above the surface
TILT = 0.6  # rad, tool tilt of the "wrong orientation" partial solutions


@pytree_dataclass
class Script:
    """What a scripted run does, as numbers (all scalars unless noted; vmap over a batch of them).

    tilt: rad tool tilt from down. offset: (3,) m added to the goal / circle centre (y sign flipped
    toward the workspace centre). radius_add: m. speed_factor: x v*. force_gain: x F*.
    press: 1 = regulate force on the table. stay: 1 = hold the start pose.
    """

    tilt: jax.Array
    offset: jax.Array
    radius_add: jax.Array
    speed_factor: jax.Array
    force_gain: jax.Array
    press: jax.Array
    stay: jax.Array


def script(tilt=0.0, offset=(0.0, 0.0, 0.0), radius_add=0.0, speed_factor=1.0, force_gain=1.0, press=1.0, stay=0.0):
    f = lambda x: jnp.asarray(x, jnp.float32)
    return Script(f(tilt), f(offset), f(radius_add), f(speed_factor), f(force_gain), f(press), f(stay))


# mode -> (description, Script); every task has "full" plus partial versions that miss one aspect.
MODES = {
    "reach": {
        "full": ("reach the goal, tool down", script()),
        "tilted": ("reach the goal, tool tilted", script(tilt=TILT)),
        "offset": ("stop 5 cm from the goal", script(offset=(0.0, 0.05, 0.0))),
        "stay": ("hold the start pose", script(stay=1.0)),
    },
    "force": {
        "full": ("press the goal point with F*", script()),
        "hover": ("hover 3 cm above the point", script(offset=(0.0, 0.0, HOVER), press=0.0)),
        "elsewhere": ("press with F* 8 cm away", script(offset=(0.0, 0.08, 0.0))),
        "light": ("touch the point with 0.2 F*", script(force_gain=0.2)),
        "tilted": ("press the point with F*, tool tilted", script(tilt=TILT)),
    },
    "circle": {
        "full": ("track the circle at v*", script(press=0.0)),
        "tilted": ("track the circle, tool tilted", script(tilt=TILT, press=0.0)),
        "stationary": ("hold a point of the circle", script(speed_factor=0.0, press=0.0)),
        "reverse": ("track it clockwise", script(speed_factor=-1.0, press=0.0)),
        "slow": ("track it at 0.3 v*", script(speed_factor=0.3, press=0.0)),
        "offset": ("track a circle 4 cm larger", script(radius_add=0.04, press=0.0)),
    },
    "circle_force": {
        "full": ("track the table circle at v* pressing F*", script()),
        "air": ("track the circle 3 cm above the table", script(offset=(0.0, 0.0, HOVER), press=0.0)),
        "stationary": ("press F* at one circle point", script(speed_factor=0.0)),
        "tilted": ("track and press, tool tilted", script(tilt=TILT)),
        "reverse": ("track clockwise pressing F*", script(speed_factor=-1.0)),
        "light": ("track touching with 0.2 F*", script(force_gain=0.2)),
    },
}


def modes(task: str) -> dict:
    if task not in MODES:
        raise ValueError(f"no scripted controller for task {task!r}; expected one of {list(MODES)}")
    return MODES[task]


def get_script(task: str, mode: str) -> Script:
    table = modes(task)
    if mode not in table:
        raise ValueError(f"unknown mode {mode!r} for task {task!r}; expected one of {list(table)}")
    return table[mode][1]


def make_scripted_policy(env):
    """``(init_state, policy)`` for ``lepjax.envs.rollout.rollout``; ``params`` = (TaskParams, Script).

    The task comes from ``TaskParams.task_id`` (any KukaEnv, the multi-task one included). Policy
    state: the force-loop integral [N s] and the start tip position (for ``stay``).
    """
    arm = env.arm
    scale = jnp.asarray(C.ACTION_TORQUE_SCALE, jnp.float32)
    # viscous joint friction of the MJCF (N m s/rad), compensated like the KUKA controller's friction model
    damping = jnp.asarray(env.mj_model.dof_damping, jnp.float32)
    home = jnp.asarray(C.HOME_QPOS, jnp.float32)

    def targets(p, sc, start, t):
        """Desired tip position (3,) and velocity (3,) at control step t."""
        circle = T.is_circle(p)
        side = jnp.where(jnp.where(circle, p.center[1], p.goal[1]) > 0, -1.0, 1.0)
        off = sc.offset * jnp.array([1.0, side, 1.0])
        # reach / force: a fixed point
        goal = jnp.where(sc.stay > 0, start, p.goal + off)
        # circle tasks: a point moving along the circle once APPROACH_TIME is over
        time = t.astype(jnp.float32) * C.CONTROL_DT
        c, r = p.center + off, p.radius + sc.radius_add
        speed = p.speed * sc.speed_factor
        t_track = jnp.maximum(time - APPROACH_TIME, 0.0)
        phi = speed / jnp.where(circle, r, 1.0) * t_track  # start at the +x point of the circle
        pos = c + jnp.array([r * jnp.cos(phi), r * jnp.sin(phi), 0.0])
        vel = jnp.where(time > APPROACH_TIME, speed, 0.0) * jnp.array([-jnp.sin(phi), jnp.cos(phi), 0.0])
        return jnp.where(circle, pos, goal), jnp.where(circle, vel, 0.0)

    def policy(pstate, obs, s, params, t):
        p, sc = params
        integral, start = pstate
        start = jnp.where(t == 0, s.ee_pos, start)
        d = s.data
        jp, jr = A.ee_jacobian(arm, d)
        qd = d.qvel
        x, v = s.ee_pos, jp @ qd
        x_d, v_d = targets(p, sc, start, t)
        f = KP_POS * (x_d - x) + KD_POS * (v_d - v)
        f = f * jnp.minimum(1.0, MAX_FORCE_CMD / (jnp.linalg.norm(f) + 1e-9))
        # table tasks: approach the surface by PD; within FORCE_ZONE of it, a force PI loop along z.
        f_star = sc.force_gain * p.force
        regulate = T.has_table(p) & (sc.press > 0) & (x[2] - C.SURFACE_Z < FORCE_ZONE)
        err = f_star - s.force[2]
        integral = jnp.where(regulate, jnp.clip(integral + err * C.CONTROL_DT, -2.0, 2.0), 0.0)
        fz = -(f_star + KI_FORCE * integral) - KD_FORCE * v[2]
        f = f.at[2].set(jnp.where(regulate, fz, f[2]))
        axis = A.tool_axis(arm, d)
        down = jnp.array([jnp.sin(sc.tilt), 0.0, -jnp.cos(sc.tilt)])
        m = KP_ORI * jnp.cross(axis, down) - KD_ORI * (jr @ qd)
        j6 = jnp.concatenate([jp, jr], axis=0)
        null = jnp.eye(C.N_JOINTS) - linalg.pinv(j6) @ j6  # one LAPACK call per matrix under vmap
        tau = jp.T @ f + jr.T @ m + null.T @ (KP_POST * (home - d.qpos) - KD_POST * qd) + DAMPING_COMPENSATION * damping * qd
        return jnp.clip(tau / scale, -1.0, 1.0), (integral, start)

    return (jnp.zeros(()), jnp.zeros(3)), policy


def scripted_rollouts(env, task_params, mode_names, key, task=None, length=None):
    """Roll out every mode in ``mode_names`` (modes of ``task``, default ``env.task``) on every instance
    of the batch ``task_params`` (leading axis N), as one jitted vmapped program, for ``length``
    control steps (default ``env.episode_length``). Returns the rollout dict with leading axes (M, N).
    On the multi-task env every instance must be of ``task``."""
    from lepjax.envs.rollout import rollout

    task = task or env.task
    if task is None:
        raise ValueError(f"scripted_rollouts on {env!r}: name the task whose modes to run (task=...)")
    scripts = jax.tree.map(lambda *x: jnp.stack(x), *[get_script(task, m) for m in mode_names])
    ids = concrete(task_params.task_id)
    if ids is not None and not np.all(ids == C.TASK_IDS[task]):
        raise ValueError(f"scripted_rollouts: the modes are {task!r}'s, but task_params.task_id is {ids}")
    init, policy = make_scripted_policy(env)
    n = jax.tree.leaves(task_params)[0].shape[0]
    keys = jax.random.split(key, n)

    def one(sc, k, p):
        return rollout(env, lambda ps, o, s, pp, t: policy(ps, o, s, (pp, sc), t), k, p, init, length)

    run = jax.vmap(jax.vmap(one, in_axes=(None, 0, 0)), in_axes=(0, None, None))
    return jax.jit(run)(scripts, keys, task_params)
