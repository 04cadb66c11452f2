"""The four KUKA tasks of the paper (Sec. IV-B): instance parameters, sampling, validation, rewards.

A task instance is a ``TaskParams`` pytree; the same structure serves all four tasks (fields a task
does not use are zero), so code that handles several tasks handles one pytree type. Rewards are
weighted sums of bounded terms k(x) = 1 - tanh(x) (spec section 2), so return / length lies in [0, 1].
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.envs import kuka_constants as C
from lepjax.envs.base import concrete
from lepjax.pytree import pytree_dataclass


@pytree_dataclass
class TaskParams:
    """One task instance. Shapes are for one instance; a batch has a leading axis on every field.

    goal:   (3,) m   reach / force: target tip-centre position (force: on the table surface).
    center: (3,) m   circle / circle_force: circle centre (circle_force: on the table surface).
    radius: ()   m   circle radius.
    speed:  ()   m/s desired tangential speed (counter-clockwise seen from above).
    force:  ()   N   desired normal force (force / circle_force).
    """

    goal: jax.Array
    center: jax.Array
    radius: jax.Array
    speed: jax.Array
    force: jax.Array


def _u(key, lo, hi, shape=()):
    return jax.random.uniform(key, shape, minval=jnp.asarray(lo, jnp.float32), maxval=jnp.asarray(hi, jnp.float32))


def sample_params(task: str, key: jax.Array) -> TaskParams:
    """One random instance of ``task`` from the ranges in ``kuka_constants``."""
    k = jax.random.split(key, 5)
    zero3, zero = jnp.zeros(3), jnp.zeros(())
    if task == "reach":
        return TaskParams(_u(k[0], *C.REACH_BOX, (3,)), zero3, zero, zero, zero)
    if task == "force":
        xy = _u(k[0], *C.TABLE_GOAL_BOX, (2,))
        goal = jnp.concatenate([xy, jnp.array([C.SURFACE_Z])])
        return TaskParams(goal, zero3, zero, zero, _u(k[1], *C.FORCE_RANGE))
    radius, speed = _u(k[2], *C.RADIUS_RANGE), _u(k[3], *C.SPEED_RANGE)
    if task == "circle":
        return TaskParams(zero3, _u(k[0], *C.CIRCLE_CENTER_BOX, (3,)), radius, speed, zero)
    if task == "circle_force":
        xy = _u(k[0], *C.TABLE_CIRCLE_CENTER_BOX, (2,))
        center = jnp.concatenate([xy, jnp.array([C.SURFACE_Z])])
        return TaskParams(zero3, center, radius, speed, _u(k[1], *C.FORCE_RANGE))
    raise ValueError(f"unknown task {task!r}; expected one of {C.TASKS}")


def _reachable(p: np.ndarray) -> np.ndarray:
    dist = np.linalg.norm(p - C.SHOULDER, axis=-1)
    return (dist <= C.MAX_REACH) & (p[..., 0] >= 0.2) & (p[..., 2] >= C.SURFACE_Z - 1e-6)


def validate_params(task: str, params: TaskParams) -> None:
    """Raise ValueError naming the bad value if a (batch of) concrete instance(s) is out of the workspace.

    Traced values are skipped (checks run host-side, before a jitted program).
    """
    vals = {f: concrete(getattr(params, f)) for f in ("goal", "center", "radius", "speed", "force")}
    if any(v is None for v in vals.values()):
        return
    for name, v in vals.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{task}: TaskParams.{name} has non-finite values: {v}")
        want = (3,) if name in ("goal", "center") else ()
        if v.shape[v.ndim - len(want):] != want:
            raise ValueError(f"{task}: TaskParams.{name} must have trailing shape {want}, got {v.shape}")

    def bad(mask, name, what):
        if not np.all(mask):
            idx = np.argwhere(~np.asarray(mask)).ravel()[:5]
            raise ValueError(f"{task}: TaskParams.{name} {what} (at batch index {idx.tolist()}): {vals[name][np.asarray(~mask)][:3]}")

    if task in ("reach", "force"):
        bad(_reachable(vals["goal"]), "goal", "is outside the reachable workspace")
        if task == "force":
            bad(np.abs(vals["goal"][..., 2] - C.SURFACE_Z) < 1e-3, "goal", f"must lie on the table surface z={C.SURFACE_Z}")
            bad((vals["force"] > 0) & (vals["force"] <= 40.0), "force", "must be in (0, 40] N")
    elif task in ("circle", "circle_force"):
        c, r = vals["center"], vals["radius"]
        ok = (r > 0.01) & (r <= 0.2)
        bad(ok, "radius", "must be in (0.01, 0.2] m")
        for ang in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            pt = c + np.stack([r * np.cos(ang), r * np.sin(ang), 0 * r], -1)
            bad(_reachable(pt), "center", "puts part of the circle outside the reachable workspace")
        bad((vals["speed"] > 0) & (vals["speed"] <= 0.5), "speed", "must be in (0, 0.5] m/s")
        if task == "circle_force":
            bad(np.abs(c[..., 2] - C.SURFACE_Z) < 1e-3, "center", f"must lie on the table surface z={C.SURFACE_Z}")
            bad((vals["force"] > 0) & (vals["force"] <= 40.0), "force", "must be in (0, 40] N")
    else:
        raise ValueError(f"unknown task {task!r}; expected one of {C.TASKS}")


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


def reward_terms(task: str, params: TaskParams, ee_pos, ee_vel, tilt, force) -> dict:
    """Per-step reward terms (each in [0, 1]) of ``task``; ``force``: (3,) world, +z = pressing."""
    terms = {"ori": k(tilt / C.ORI_SCALE)}
    if task in ("reach", "force"):
        terms["pos"] = k(jnp.linalg.norm(ee_pos - params.goal) / C.POS_SCALE)
    else:
        dist, tangent = circle_geometry(ee_pos, params.center, params.radius)
        terms["pos"] = k(dist / C.POS_SCALE)
        vel_err = jnp.linalg.norm(ee_vel - params.speed * tangent)
        terms["vel"] = terms["pos"] * k(vel_err / (C.VEL_SCALE * params.speed))  # no velocity reward far from the path
    if task in C.TABLE_TASKS:
        contact = (force[2] > 1e-3).astype(jnp.float32)
        terms["force"] = k(jnp.abs(force[2] - params.force) / C.FORCE_SCALE)
        terms["contact"] = contact
    return terms


def reward(task: str, terms: dict):
    """Weighted sum of ``terms`` with the frozen weights of ``kuka_constants.REWARD_WEIGHTS``."""
    return sum(w * terms[name] for name, w in C.REWARD_WEIGHTS[task].items())
