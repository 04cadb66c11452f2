"""Success on the KUKA tasks: the frozen return thresholds (paper Sec. IV-C) and physical criteria.

Thresholds are on the *normalised* return, return / the instance's episode length, in [0, 1]. They
are calibrated by ``experiments/calibrate_thresholds.py`` with the scripted controllers of
``lepjax.envs.scripted`` (the full solution and every partial version) on CALIBRATION_INSTANCES
instances per task drawn with CALIBRATION_SEED, a key used nowhere else; each lies between the best
partial score and the worst full score with at least MARGIN on both sides (the midpoint, rounded down
to 0.01); the table with both margins is in docs/tasks.md. Do not retune them to a learning result.

History. First frozen on 2026-12-13 (24 instances); recalibrated the same day, before any algorithm
was compared on the KUKA tasks, when the arm got joint viscous friction (robots/kuka_lwr/README.md
"Joint friction"). Recalibrated on 2026-12-15 (issue 14, again before any paper-scale comparison):
on new instances a partial passed (holding still scored 0.752 > 0.73 with a reach goal 4 cm from
the start tip) and full solutions failed (reach goals and circles beyond the arm's dexterous
workspace, where the tool cannot point down: 0.569, 0.705; circle 0.675 < 0.70), with margins as thin
as 0.005. Now reach goals keep REACH_MIN_START_DIST from the start tip, the instance ranges stay in
the dexterous workspace (kuka_constants.py), the contact force observed is that of the returned
state, and the thresholds were recalibrated on 200 instances per task with both margins >= 0.02.
"""
import functools

import jax
import jax.numpy as jnp

from lepjax.envs import kuka_constants as C
from lepjax.envs.tasks import circle_geometry, episode_length_of, has_table, is_circle

# Normalised-return thresholds (docs/tasks.md has the scores they sit between).
THRESHOLDS = {"reach": 0.79, "force": 0.76, "circle": 0.74, "circle_force": 0.77}
# The calibration's PRNG seed, used nowhere else (issue 14): instances are drawn from
# fold_in(PRNGKey(CALIBRATION_SEED), task id) (experiments/calibrate_thresholds.py), so they are new
# to every scripted check, test and experiment (those use small seeds, 0 ... 100).
CALIBRATION_SEED = 14_2026_1215
CALIBRATION_INSTANCES = 200  # per task (spec section 3: at least 200)
MARGIN = 0.02  # required on both sides: best partial < threshold - MARGIN, worst full > threshold + MARGIN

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


def physical_criteria(task, traj: dict, params) -> tuple[dict, dict]:
    """The physical criteria of one rollout (``lepjax.envs.rollout.rollout`` output, time axis first),
    each on its own: (criteria, metrics).

    ``task``: the instance's task name, or None to take it from ``params.task_id`` (multi-task env).
    The evaluation window is the last WINDOW fraction of the instance's *own* episode
    (``tasks.episode_length_of``), so a rollout longer than that (the multi env's 500 steps on a
    300-step instance) is judged on the same steps as in the single-task env. ``metrics``: scalars
    (tilt rad, pos_err m, speed_ratio x v*, contact_fraction, force_fraction); ``criteria``: a bool
    scalar per metric it bounds, plus "alive" (no termination within the episode). With ``task=None``
    every entry, NaN metrics and True criteria where the task has none. vmap over a batch of rollouts
    and params. ``physical_success`` is their conjunction.
    """
    keep = _kept(task)
    crit, m = _criteria(traj, params)
    return {k: crit[k] for k in ["alive", *keep]}, {k: m[k] for k in keep}


def _kept(task) -> list:
    """The metrics ``physical_criteria`` returns for ``task`` (None: all)."""
    if task is not None and task not in C.TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {C.TASKS} or None")
    if task is None:
        return ["tilt", "pos_err", "speed_ratio", "contact_fraction", "force_fraction"]
    return ["tilt", "pos_err"] + (["speed_ratio"] if task in C.CIRCLE_TASKS else []) + (
        ["contact_fraction", "force_fraction"] if task in C.TABLE_TASKS else [])


def _criteria(traj: dict, params) -> tuple[dict, dict]:
    """Every criterion and metric of ``physical_criteria`` for the task of ``params.task_id``."""
    n = traj["ee_pos"].shape[0]
    length = jnp.minimum(episode_length_of(params), n)
    frac = jnp.asarray([WINDOW[t] for t in C.TASKS])[params.task_id]
    t = jnp.arange(n)
    win = (t >= length - jnp.round(frac * length).astype(jnp.int32)) & (t < length)
    mean = lambda x: jnp.sum(jnp.where(win, x, 0.0)) / jnp.sum(win)  # noqa: E731
    pos, vel, tilt, force = (traj[k] for k in ("ee_pos", "ee_vel", "tilt", "force"))
    circle, table = is_circle(params), has_table(params)
    m = {"tilt": mean(tilt)}
    err = pos - params.goal
    err = jnp.where(table, err.at[:, 2].set(0.0), err)  # force: the error in the plane of the table
    dist, tangent = jax.vmap(lambda p: circle_geometry(p, params.center, params.radius))(pos)
    m["pos_err"] = jnp.where(circle, mean(dist), mean(jnp.linalg.norm(err, axis=-1)))
    speed = jnp.where(circle, params.speed, 1.0)
    m["speed_ratio"] = jnp.where(circle, mean(jnp.sum(vel * tangent, -1)) / speed, jnp.nan)
    m["contact_fraction"] = jnp.where(table, mean((force[:, 2] > 1e-3).astype(jnp.float32)), jnp.nan)
    m["force_fraction"] = jnp.where(table, mean((jnp.abs(force[:, 2] - params.force) < FORCE_TOL).astype(jnp.float32)),
                                    jnp.nan)
    crit = {"alive": jnp.all(traj["alive"] | ~win) & ~jnp.any(traj["terminated"] & (t < length)),
            "tilt": m["tilt"] < TILT_TOL, "pos_err": m["pos_err"] < POS_TOL,
            "speed_ratio": ~circle | ((m["speed_ratio"] > SPEED_BAND[0]) & (m["speed_ratio"] < SPEED_BAND[1])),
            "contact_fraction": ~table | (m["contact_fraction"] >= FORCE_FRACTION),
            "force_fraction": ~table | (m["force_fraction"] >= FORCE_FRACTION)}
    return crit, m


def physical_success(task, traj: dict, params) -> tuple[jax.Array, dict]:
    """(success bool: every criterion of ``physical_criteria`` met, its metrics dict). Judged on the
    task of ``params.task_id``; ``task`` (or None) only selects the metrics returned. vmap as there."""
    keep = _kept(task)
    crit, m = _criteria(traj, params)
    return functools.reduce(jnp.logical_and, crit.values()), {k: m[k] for k in keep}
