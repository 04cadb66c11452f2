"""Videos of one KUKA episode (``lepjax render``): a trained policy, a scripted controller or an LEP
sample, with the task drawn in (goal, circle, target and measured contact force).

    traj = scripted_trajectory("force", "full", seed=0)          # or policy_trajectory / lep_trajectory
    frames = render_frames(traj, width=480, height=360, every=4)  # (F, H, W, 3) uint8
    write_video("force.gif", frames, fps=25)                      # .gif (Pillow) or .mp4 (imageio-ffmpeg)

The episode is computed by the lepjax env (MJX, jitted ``lepjax.envs.rollout``); its joint positions
(observation[:7]) are replayed in a plain ``mujoco.MjData`` and drawn by MuJoCo's own offscreen
renderer (``mujoco.Renderer``). Headless: on Linux without a display and with ``MUJOCO_GL`` unset,
``use_headless_gl`` switches mujoco's GL backend to EGL (``MUJOCO_GL=egl``, mujoco's own switch);
``MUJOCO_GL=osmesa`` works too where Mesa's OSMesa is installed. Overlays are
geoms added to ``renderer.scene`` after ``update_scene``: a green sphere at the goal, a ring of small
spheres on the circle, and beside the tip a red arrow of the measured contact force on the tip
(FORCE_ARROW_M_PER_N; up when pressing) next to a translucent blue one of the target F*. Needs the ``render`` extra (imageio, imageio-ffmpeg).
"""
import dataclasses
import importlib
import os
import sys
from pathlib import Path

import numpy as np

from lepjax.errors import UserError

VIDEO_SUFFIXES = (".gif", ".mp4")
FORCE_ARROW_M_PER_N = 0.02  # ours: 2 cm of arrow per newton (F* in [5, 15] N -> 10-30 cm); longer arrows are capped
FORCE_ARROW_MAX_M = 0.40  # ours: impact spikes (~300 N) would cross the whole picture
CIRCLE_MARKERS = 48  # spheres drawn on the circle
# Free camera looking at a point LOOKAT_ABOVE_M above the goal / circle centre, the robot base behind it.
CAMERA = dict(distance=1.15, azimuth=150.0, elevation=-20.0)
LOOKAT_ABOVE_M = 0.2
# The force arrows stand beside the tip (along +y), not through the tool: measured, then target.
ARROW_OFFSETS_M = ((0.0, 0.05, 0.0), (0.0, 0.09, 0.0))
GREEN, BLUE, RED, GREY = (0.1, 0.8, 0.2, 0.9), (0.2, 0.4, 1.0, 0.6), (0.9, 0.1, 0.1, 1.0), (0.2, 0.2, 0.2, 0.8)


@dataclasses.dataclass
class Trajectory:
    """One episode to draw: ``qpos`` (T+1, 7) rad, ``force`` (T+1, 3) N (measured contact force on the
    tip, world frame), ``params`` (TaskParams of the instance, numpy), ``task``, ``title``."""

    task: str
    qpos: np.ndarray
    force: np.ndarray
    params: object
    title: str


def check_video_path(path) -> Path:
    """``path`` if it ends in .gif or .mp4; UserError naming --out otherwise."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"--out {path}: the video format comes from the suffix; end it in .gif or .mp4")
    return path


def _rollout(env, policy, init_state, params, seed: int, steps):
    import jax

    from lepjax.envs.rollout import rollout

    run = jax.jit(lambda key, p: rollout(env, policy, key, p, init_state, steps))
    out = jax.device_get(run(jax.random.PRNGKey(seed), params))
    obs = np.asarray(out["obs"])
    return obs[:, :7], obs[:, 14:17]  # observation: qpos (7), qvel (7), contact force (3)


def _one_instance(env, seed: int):
    import jax

    return env.sample_params(jax.random.PRNGKey(seed))


def _numpy(tree):
    import jax

    return jax.tree.map(np.asarray, tree)


def scripted_trajectory(task: str, mode: str = "full", seed: int = 0, steps: int = None) -> Trajectory:
    """An episode of the scripted controller ``mode`` (``lepjax.envs.scripted.MODES``) on instance ``seed``."""
    from lepjax.envs import make
    from lepjax.envs.scripted import get_script, make_scripted_policy, modes

    if mode not in modes(task):
        raise UserError(f"--scripted {mode}: no such mode for task {task}; valid: {', '.join(modes(task))}")
    env = make(task)
    script = get_script(task, mode)
    init, policy = make_scripted_policy(env)
    params = _one_instance(env, seed)
    qpos, force = _rollout(env, lambda ps, o, s, p, t: policy(ps, o, s, (p, script), t), init, params, seed + 1, steps)
    return Trajectory(task, qpos, force, _numpy(params), f"{task}: scripted '{mode}'")


def policy_trajectory(run_dir, lane: int = 0, steps: int = None) -> Trajectory:
    """An episode of lane ``lane``'s final policy of a ``lepjax train`` run directory, on its own instance."""
    import jax

    from lepjax.experiments.train_run import load_run

    from lepjax.envs.kuka_constants import TASKS

    env, act, params, instances, meta = load_run(run_dir)
    if getattr(env, "task", None) not in TASKS:
        raise UserError(f"--run {run_dir}: render draws the KUKA tasks {', '.join(TASKS)}; this run trained on "
                        f"{meta['config'].get('task', '?')}")
    lanes = jax.tree.leaves(instances)[0].shape[0]
    if not 0 <= lane < lanes:
        raise UserError(f"--lane {lane}: the run in {run_dir} has lanes 0 to {lanes - 1}")
    mine = jax.tree.map(lambda x: x[lane], params)
    inst = jax.tree.map(lambda x: x[lane], instances)
    seed = int(meta["config"].get("seed", 0))
    qpos, force = _rollout(env, lambda ps, o, s, p, t: (act(mine, o), ps), None, inst, seed + 1000, steps)
    cfg = meta["config"]
    return Trajectory(env.task, qpos, force, _numpy(inst),
                      f"{env.task}: {cfg.get('agent', '?')} lane {lane} after {cfg.get('steps', '?')} steps")


def lep_trajectory(path, task: str, seed: int = 0, steps: int = None) -> Trajectory:
    """An episode whose actions are samples of the LEP at ``path`` (its exploration alone, clipped to
    [-1, 1], the LSTM reset every h steps as in training)."""
    import jax
    import jax.numpy as jnp

    from lepjax.envs import make
    from lepjax.lep.io import load_lep
    from lepjax.lep.process import make_lep_noise

    env = make(task)
    model = load_lep(path, env)
    noise = make_lep_noise(model.config)
    noise_params = noise.make_params(model=model)
    key = jax.random.PRNGKey(seed + 2000)

    def policy(ps, o, s, p, t):
        eps, ps = noise.sample(jax.random.fold_in(key, t), ps, o, t, noise_params)
        return jnp.clip(eps, -1.0, 1.0), ps

    params = _one_instance(env, seed)
    qpos, force = _rollout(env, policy, noise.init(key, noise_params), params, seed + 1, steps)
    return Trajectory(task, qpos, force, _numpy(params), f"{task}: LEP sample (h={model.config.h})")


# --------------------------------------------------------------------------- drawing

def use_headless_gl() -> str:
    """Pick EGL for mujoco's offscreen rendering where nothing else is set and there is no display
    (Linux): sets ``MUJOCO_GL=egl`` and reloads mujoco's GL-context module, which reads it on import.
    Returns the backend in use ("" for mujoco's default)."""
    if (sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL")
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")):
        from mujoco.rendering.classic import gl_context

        os.environ["MUJOCO_GL"] = "egl"
        importlib.reload(gl_context)
    return os.environ.get("MUJOCO_GL", "")


def _add_geom(scene, kind, size, pos, rgba):
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                        np.eye(3).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1


def _add_arrow(scene, start, end, width, rgba):
    import mujoco

    if scene.ngeom >= scene.maxgeom or np.linalg.norm(np.subtract(end, start)) < 1e-4:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, width, np.asarray(start, np.float64), np.asarray(end, np.float64))
    scene.ngeom += 1


def force_arrow_end(tip, force):
    """End of the measured-force arrow drawn from ``tip`` (3,) m for ``force`` (3,) N, capped in length."""
    vec = np.asarray(force, float) * FORCE_ARROW_M_PER_N
    n = np.linalg.norm(vec)
    return np.asarray(tip, float) + (vec if n <= FORCE_ARROW_MAX_M else vec * FORCE_ARROW_MAX_M / n)


def add_overlay(scene, traj: Trajectory, tip, force) -> None:
    """The task's goal / circle and the tip's measured and target force, into ``scene`` (an MjvScene
    after ``update_scene``)."""
    import mujoco

    p, sphere = traj.params, mujoco.mjtGeom.mjGEOM_SPHERE
    if traj.task in ("reach", "force"):
        _add_geom(scene, sphere, (0.02, 0, 0), p.goal, GREEN)
    else:
        for a in np.linspace(0, 2 * np.pi, CIRCLE_MARKERS, endpoint=False):
            pos = np.asarray(p.center) + float(p.radius) * np.array([np.cos(a), np.sin(a), 0.0])
            _add_geom(scene, sphere, (0.006, 0, 0), pos, GREEN)
    if traj.task in ("force", "circle_force"):
        measured, target = (np.asarray(tip) + np.asarray(o) for o in ARROW_OFFSETS_M)
        _add_arrow(scene, measured, force_arrow_end(measured, force), 0.01, RED)
        _add_arrow(scene, target, force_arrow_end(target, (0.0, 0.0, float(p.force))), 0.01, BLUE)  # F* along +z


def render_frames(traj: Trajectory, width: int = 480, height: int = 360, every: int = 4) -> np.ndarray:
    """Frames (F, height, width, 3) uint8 of every ``every``-th control step of ``traj``. UserError if
    no OpenGL context can be made (the message says which MUJOCO_GL to try)."""
    import mujoco

    from lepjax.envs import make

    model = make(traj.task).mj_model
    data = mujoco.MjData(model)
    site = model.site("ee").id
    use_headless_gl()
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as e:  # noqa: BLE001  (each GL backend fails in its own way)
        raise UserError(f"render: no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: "
                        f"{type(e).__name__}: {e}); try MUJOCO_GL=egl or MUJOCO_GL=osmesa") from None
    cam = mujoco.MjvCamera()
    target = np.asarray(traj.params.goal if traj.task in ("reach", "force") else traj.params.center, float)
    cam.lookat[:] = target + np.array([0.0, 0.0, LOOKAT_ABOVE_M])
    cam.distance, cam.azimuth, cam.elevation = CAMERA["distance"], CAMERA["azimuth"], CAMERA["elevation"]
    frames = []
    try:
        for i in range(0, len(traj.qpos), every):
            data.qpos[:7] = traj.qpos[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            add_overlay(renderer.scene, traj, data.site_xpos[site].copy(), traj.force[i])
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.stack(frames)


def write_video(path, frames, fps: int) -> Path:
    """Write ``frames`` (F, H, W, 3) uint8 to ``path`` (.gif: looping, Pillow; .mp4: H.264 via imageio-ffmpeg)
    atomically. UserError naming the extra to install when imageio is missing."""
    from lepjax.io import atomic_write_bytes

    path = check_video_path(path)
    try:
        import imageio.v3 as iio
    except ImportError:
        raise UserError("render: writing videos needs imageio: pip install 'lepjax[render]'") from None
    if path.suffix.lower() == ".gif":
        data = iio.imwrite("<bytes>", frames, extension=".gif", duration=1000.0 / fps, loop=0)
        atomic_write_bytes(path, data)
        return path
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise UserError("render: MP4 needs imageio-ffmpeg: pip install 'lepjax[render]' (or write a .gif)") from None
    import imageio.v2 as iio2

    tmp = path.with_name(f".{path.name}.tmp.mp4")
    try:
        iio2.mimwrite(tmp, list(frames), fps=fps, codec="libx264", macro_block_size=8)
        atomic_write_bytes(path, tmp.read_bytes())
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


# --------------------------------------------------------------------------- command

def add_render_arguments(parser, positive_int) -> None:
    """``lepjax render``'s options (``positive_int``: the CLI's argparse type)."""
    from lepjax.envs.kuka_constants import TASKS

    src = parser.add_mutually_exclusive_group()
    src.add_argument("--scripted", default=None, metavar="MODE",
                     help="a scripted controller mode (full, or a partial one: lepjax demo lists them); "
                          "the default when neither --run nor --lep is given: full")
    src.add_argument("--run", default=None, metavar="DIR", help="the --out folder of a `lepjax train` run: its "
                     "final policy on its own task and instance")
    src.add_argument("--lep", default=None, metavar="FILE", help="an LEP file (.npz, lepjax fit-lep): its samples as actions")
    parser.add_argument("--task", default="reach", choices=list(TASKS), help="the task (--run: taken from the run)")
    parser.add_argument("--lane", type=int, default=0, help="--run: which lane's policy")
    parser.add_argument("--seed", type=int, default=0, help="task instance and rollout seed (--scripted, --lep)")
    parser.add_argument("--steps", type=positive_int, default=None, help="control steps to roll out (default: a "
                        "whole episode, 300 or 500)")
    parser.add_argument("--every", type=positive_int, default=4, help="draw every N-th control step (100 per second)")
    parser.add_argument("--fps", type=positive_int, default=25, help="frames per second of the video")
    parser.add_argument("--width", type=positive_int, default=480, help="pixels (at most 640, the model's offscreen buffer)")
    parser.add_argument("--height", type=positive_int, default=360, help="pixels (at most 480)")
    parser.add_argument("--out", default="runs/render/episode.gif", help="the video file: .gif or .mp4")


def render_command(args) -> Path:
    """What ``lepjax render`` does with its parsed ``args``; returns the video's path."""
    if args.width > 640 or args.height > 480:
        raise UserError(f"--width {args.width} / --height {args.height}: at most 640 x 480 (the model's offscreen buffer)")
    if args.run:
        traj = policy_trajectory(args.run, args.lane, args.steps)
    elif args.lep:
        traj = lep_trajectory(args.lep, args.task, args.seed, args.steps)
    else:
        traj = scripted_trajectory(args.task, args.scripted or "full", args.seed, args.steps)
    frames = render_frames(traj, args.width, args.height, args.every)
    return write_video(args.out, frames, args.fps)


__all__ = ["use_headless_gl", "Trajectory", "scripted_trajectory", "policy_trajectory", "lep_trajectory", "render_frames",
           "add_overlay", "force_arrow_end", "write_video", "check_video_path", "render_command", "VIDEO_SUFFIXES"]
