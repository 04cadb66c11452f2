"""The four KUKA tasks of the paper (Sec. IV-B): instance parameters, sampling, validation, rewards.

A task instance is a ``TaskParams`` pytree; the same structure serves all four tasks (fields a task
does not use are zero) and names its task (``task_id``, an index into ``kuka_constants.TASKS``), so
lanes of different tasks batch into one pytree and one program. Everything that differs by task
(table height, episode length, reward weights) is looked up from ``task_id``. Rewards are weighted
sums of bounded terms k(x) = 1 - tanh(x) (spec section 2), so return / length lies in [0, 1].
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.envs import kuka_constants as C
from lepjax.envs.base import concrete
from lepjax.pytree import pytree_dataclass

FIELDS = ("goal", "center", "radius", "speed", "force", "task_id")
TERMS = ("pos", "vel", "ori", "force", "contact")  # reward terms, the columns of WEIGHTS
WEIGHTS = np.array([[C.REWARD_WEIGHTS[t].get(n, 0.0) for n in TERMS] for t in C.TASKS], np.float32)  # (4, 5)
_LENGTHS = np.array([C.EPISODE_STEPS[t] for t in C.TASKS], np.int32)
_IS_TABLE = np.array([t in C.TABLE_TASKS for t in C.TASKS])
_IS_CIRCLE = np.array([t in C.CIRCLE_TASKS for t in C.TASKS])


@pytree_dataclass
class TaskParams:
    """One task instance. Shapes are for one instance; a batch has a leading axis on every field.

    goal:    (3,) m   reach / force: target tip-centre position (force: on the table surface).
    center:  (3,) m   circle / circle_force: circle centre (circle_force: on the table surface).
    radius:  ()   m   circle radius.
    speed:   ()   m/s desired tangential speed (counter-clockwise seen from above).
    force:   ()   N   desired normal force (force / circle_force).
    task_id: ()   int32 index into ``kuka_constants.TASKS`` (reach 0, force 1, circle 2, circle_force 3).
    """

    goal: jax.Array
    center: jax.Array
    radius: jax.Array
    speed: jax.Array
    force: jax.Array
    task_id: jax.Array


def task_name(task) -> str:
    """``task`` (a name or an int id) as a name of ``kuka_constants.TASKS``; ValueError otherwise."""
    if isinstance(task, str) and task in C.TASKS:
        return task
    if isinstance(task, (int, np.integer)) and not isinstance(task, bool) and 0 <= task < len(C.TASKS):
        return C.TASKS[task]
    raise ValueError(f"unknown KUKA task {task!r}; expected one of {C.TASKS} or an id 0..{len(C.TASKS) - 1}")


# --- per-task lookups (traceable) ---------------------------------------------------------------------
def episode_length_of(params: TaskParams) -> jax.Array:
    """The instance's own episode length [control steps], int32 with the shape of ``params.task_id``.
    Normalised return = return / episode_length_of(params) (per lane in a mixed-task batch)."""
    return jnp.asarray(_LENGTHS)[params.task_id]


def has_table(params: TaskParams) -> jax.Array:
    """bool: the task presses on the table (force, circle_force)."""
    return jnp.asarray(_IS_TABLE)[params.task_id]


def is_circle(params: TaskParams) -> jax.Array:
    """bool: the task follows a circle (circle, circle_force)."""
    return jnp.asarray(_IS_CIRCLE)[params.task_id]


def table_height(params: TaskParams) -> jax.Array:
    """Height [m] of the table plane in this instance: TABLE_Z, or TABLE_AWAY_Z (out of reach)."""
    return jnp.where(has_table(params), C.TABLE_Z, C.TABLE_AWAY_Z).astype(jnp.float32)


# --- sampling -----------------------------------------------------------------------------------------
def _u(key, lo, hi, shape=()):
    return jax.random.uniform(key, shape, minval=jnp.asarray(lo, jnp.float32), maxval=jnp.asarray(hi, jnp.float32))


def _instance(task, goal=None, center=None, radius=0.0, speed=0.0, force=0.0):
    f = lambda x, n=(): jnp.zeros(n, jnp.float32) if x is None else jnp.asarray(x, jnp.float32)
    return TaskParams(f(goal, 3), f(center, 3), f(radius), f(speed), f(force),
                      jnp.asarray(C.TASK_IDS[task], jnp.int32))


def _reach_goal(key):
    """Uniform in REACH_BOX minus the ball of radius REACH_MIN_START_DIST around the home tip: the
    first of REACH_CANDIDATES uniform draws outside the ball, else REACH_FALLBACK_GOAL (never closer)."""
    cand = _u(key, *C.REACH_BOX, (C.REACH_CANDIDATES, 3))
    cand = jnp.concatenate([cand, jnp.asarray(C.REACH_FALLBACK_GOAL, jnp.float32)[None]])
    far = jnp.linalg.norm(cand - jnp.asarray(C.HOME_TIP, jnp.float32), axis=-1) >= C.REACH_MIN_START_DIST
    return cand[jnp.argmax(far)]


def _on_table(xy):
    return jnp.concatenate([xy, jnp.array([C.SURFACE_Z], jnp.float32)])


def _sample(task: str, key) -> TaskParams:
    k = jax.random.split(key, 5)
    radius, speed, force = _u(k[2], *C.RADIUS_RANGE), _u(k[3], *C.SPEED_RANGE), _u(k[1], *C.FORCE_RANGE)
    if task == "reach":
        return _instance(task, goal=_reach_goal(k[0]))
    if task == "force":
        return _instance(task, goal=_on_table(_u(k[0], *C.TABLE_GOAL_BOX, (2,))), force=force)
    if task == "circle":
        return _instance(task, center=_u(k[0], *C.CIRCLE_CENTER_BOX, (3,)), radius=radius, speed=speed)
    return _instance(task, center=_on_table(_u(k[0], *C.TABLE_CIRCLE_CENTER_BOX, (2,))), radius=radius,
                     speed=speed, force=force)


def sample_params(task, key: jax.Array) -> TaskParams:
    """One random instance from the ranges in ``kuka_constants``.

    ``task``: a name (or Python int id), or an int32 array id (traceable: ``vmap`` over ids and keys
    for lanes of mixed tasks). The same key gives the same instance either way.
    """
    if isinstance(task, (str, int, np.integer)):
        return _sample(task_name(task), key)
    per_task = [_sample(t, key) for t in C.TASKS]
    task_id = jnp.asarray(task, jnp.int32)
    return jax.tree.map(lambda *xs: jnp.stack(xs)[task_id], *per_task)


# --- validation (host side, concrete values) -----------------------------------------------------------
def _reachable(p: np.ndarray) -> np.ndarray:
    dist = np.linalg.norm(p - C.SHOULDER, axis=-1)
    return (dist <= C.MAX_REACH) & (p[..., 0] >= 0.2) & (p[..., 2] >= C.SURFACE_Z - 1e-6)


def validate_params(task, params: TaskParams) -> None:
    """Raise ValueError naming the bad value if a (batch of) concrete instance(s) is invalid.

    ``task``: a task name (every instance must be of that task), or None (each instance is checked
    against its own ``task_id``). Traced values are skipped (checks run host-side, before a program).
    """
    vals = {f: concrete(getattr(params, f)) for f in FIELDS}
    if any(v is None for v in vals.values()):
        return
    who = task or "kuka"
    tid = vals["task_id"]
    if not np.issubdtype(tid.dtype, np.integer):
        raise ValueError(f"{who}: TaskParams.task_id must be an integer array, got dtype {tid.dtype}")
    if not np.all((tid >= 0) & (tid < len(C.TASKS))):
        raise ValueError(f"{who}: TaskParams.task_id must be in 0..{len(C.TASKS) - 1} ({C.TASKS}), got {tid}")
    if task is not None and not np.all(tid == C.TASK_IDS[task]):
        raise ValueError(f"{task}: TaskParams.task_id must be {C.TASK_IDS[task]} ({task}) in this env, got {tid}; "
                         f"use envs.make('kuka') for instances of several tasks")
    for name, v in vals.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{who}: TaskParams.{name} has non-finite values: {v}")
        want = (3,) if name in ("goal", "center") else ()
        if v.ndim - len(want) != tid.ndim or v.shape[tid.ndim:] != want:
            raise ValueError(f"{who}: TaskParams.{name} must have shape batch + {want} with batch {tid.shape} "
                             f"(that of task_id), got {v.shape}")
    for i, name in enumerate(C.TASKS):
        sel = tid == i
        if np.any(sel):
            _validate_task(name, {f: v[sel] for f, v in vals.items()})


def _validate_task(task: str, vals: dict) -> None:
    def bad(mask, name, what):
        if not np.all(mask):
            idx = np.argwhere(~np.asarray(mask)).ravel()[:5]
            raise ValueError(f"{task}: TaskParams.{name} {what} (at index {idx.tolist()} of the {task} "
                             f"instances): {vals[name][np.asarray(~mask)][:3]}")

    if task in ("reach", "force"):
        bad(_reachable(vals["goal"]), "goal", "is outside the reachable workspace")
        if task == "force":
            bad(np.abs(vals["goal"][..., 2] - C.SURFACE_Z) < 1e-3, "goal", f"must lie on the table surface z={C.SURFACE_Z}")
            bad((vals["force"] > 0) & (vals["force"] <= 40.0), "force", "must be in (0, 40] N")
    else:
        c, r = vals["center"], vals["radius"]
        bad((r > 0.01) & (r <= 0.2), "radius", "must be in (0.01, 0.2] m")
        for ang in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            pt = c + np.stack([r * np.cos(ang), r * np.sin(ang), 0 * r], -1)
            bad(_reachable(pt), "center", "puts part of the circle outside the reachable workspace")
        bad((vals["speed"] > 0) & (vals["speed"] <= 0.5), "speed", "must be in (0, 0.5] m/s")
        if task == "circle_force":
            bad(np.abs(c[..., 2] - C.SURFACE_Z) < 1e-3, "center", f"must lie on the table surface z={C.SURFACE_Z}")
            bad((vals["force"] > 0) & (vals["force"] <= 40.0), "force", "must be in (0, 40] N")


# --- rewards ------------------------------------------------------------------------------------------
def k(x):
    """Bounded reward kernel 1 - tanh(x) for x >= 0: 1 at 0, -> 0 far away."""
    return 1.0 - jnp.tanh(x)


def circle_geometry(p, center, radius):
    """Closest circle point and travel tangent for EE position ``p`` (3,): returns (dist, tangent (3,))."""
    rel = p[:2] - center[:2]
    norm = jnp.sqrt(jnp.sum(rel**2) + 1e-12)
    u = rel / norm
    closest = jnp.concatenate([center[:2] + radius * u, center[2:3]])
    tangent = jnp.array([-u[1], u[0], 0.0])  # n x u with n = +z: counter-clockwise from above
    return jnp.linalg.norm(p - closest), tangent


def reward_terms(params: TaskParams, ee_pos, ee_vel, tilt, force) -> dict:
    """Per-step reward terms, each in [0, 1], keys ``TERMS``; a term the instance's task does not
    weigh is 0. ``force``: (3,) N world, +z = pressing. Single instance."""
    circle = is_circle(params)
    dist, tangent = circle_geometry(ee_pos, params.center, params.radius)
    pos_err = jnp.where(circle, dist, jnp.linalg.norm(ee_pos - params.goal))
    speed = jnp.where(circle, params.speed, 1.0)  # no 0/0 for the tasks without a speed
    vel_err = jnp.linalg.norm(ee_vel - params.speed * tangent)
    pos = k(pos_err / C.POS_SCALE)
    terms = {
        "pos": pos,
        "vel": pos * k(vel_err / (C.VEL_SCALE * speed)),  # no velocity reward far from the path
        "ori": k(tilt / C.ORI_SCALE),
        "force": k(jnp.abs(force[2] - params.force) / C.FORCE_SCALE),
        "contact": (force[2] > 1e-3).astype(jnp.float32),
    }
    w = jnp.asarray(WEIGHTS)[params.task_id]
    return {n: jnp.where(w[i] > 0, terms[n], 0.0) for i, n in enumerate(TERMS)}


def reward(params: TaskParams, terms: dict):
    """Weighted sum of ``terms`` with the frozen weights of the instance's task (``REWARD_WEIGHTS``)."""
    w = jnp.asarray(WEIGHTS)[params.task_id]
    return sum(w[i] * terms[n] for i, n in enumerate(TERMS))
