"""Success on the KUKA tasks: the frozen return thresholds (paper Sec. IV-C) and physical criteria.

Thresholds are on the *normalised* return, return / episode_length in [0, 1]. They were calibrated by
``experiments/calibrate_thresholds.py`` with the scripted controllers of ``lepjax.envs.scripted``
(full solutions and every partial version on random instances) and lie strictly between the best
partial score and the worst full score; the calibration table is in the README. First frozen on
2026-12-13; recalibrated the same day (before any algorithm was compared on the KUKA tasks) when the
arm got joint viscous friction (robots/kuka_lwr/README.md "Joint friction"): the old arm reached 1.5x
its velocity limits within 0.14 s under a constant action of 0.25, so DDPG's safety stops ended most
episodes. Do not retune them to a learning result.
"""
import jax
import jax.numpy as jnp

from lepjax.envs import kuka_constants as C
from lepjax.envs.tasks import circle_geometry

# Normalised-return thresholds (README "Success thresholds" has the scores they sit between).
THRESHOLDS = {"reach": 0.73, "force": 0.77, "circle": 0.70, "circle_force": 0.76}

# Physical success criteria (ours, following spec section 3): over the evaluation window,
POS_TOL = 0.02  # m, mean EE error to the goal / the circle
TILT_TOL = 0.15  # rad (8.6 deg), mean tool tilt from straight down
FORCE_TOL = 2.0  # N, |F_n - F*| ...
FORCE_FRACTION = 0.9  # ... on at least this fraction of steps, also the fraction in contact
SPEED_BAND = (0.7, 1.3)  # x v*, mean tangential speed along the travel direction
WINDOW = {"reach": 0.25, "force": 0.5, "circle": 0.5, "circle_force": 0.5}  # last fraction of the episode


def threshold(task: str) -> float:
    if task not in THRESHOLDS:
        raise ValueError(f"unknown task {task!r}; expected one of {tuple(THRESHOLDS)}")
    return THRESHOLDS[task]


def physical_success(task: str, traj: dict, params) -> tuple[jax.Array, dict]:
    """Physical criteria of one rollout (``lepjax.envs.rollout.rollout`` output, time axis first).

    Returns (success bool, metrics dict of scalars). vmap over a batch of rollouts and params.
    """
    T = traj["ee_pos"].shape[0]
    start = T - int(round(WINDOW[task] * T))
    pos, vel, tilt, force = (traj[k][start:] for k in ("ee_pos", "ee_vel", "tilt", "force"))
    alive = traj["alive"][start:].all() & ~traj["terminated"].any()
    m = {"tilt": tilt.mean()}
    ok = alive & (m["tilt"] < TILT_TOL)
    if task in ("reach", "force"):
        err = pos - params.goal
        m["pos_err"] = jnp.linalg.norm(err[:, :2] if task == "force" else err, axis=-1).mean()
        ok &= m["pos_err"] < POS_TOL
    else:
        dist, tangent = jax.vmap(lambda p: circle_geometry(p, params.center, params.radius))(pos)
        m["pos_err"] = dist.mean()
        m["speed_ratio"] = jnp.sum(vel * tangent, -1).mean() / params.speed
        ok &= (m["pos_err"] < POS_TOL) & (m["speed_ratio"] > SPEED_BAND[0]) & (m["speed_ratio"] < SPEED_BAND[1])
    if task in C.TABLE_TASKS:
        m["contact_fraction"] = (force[:, 2] > 1e-3).mean()
        m["force_fraction"] = (jnp.abs(force[:, 2] - params.force) < FORCE_TOL).mean()
        ok &= (m["contact_fraction"] >= FORCE_FRACTION) & (m["force_fraction"] >= FORCE_FRACTION)
    return ok, m
