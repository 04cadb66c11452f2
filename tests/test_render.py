"""lepjax render: MuJoCo's offscreen renderer (EGL / OSMesa, headless) draws an MJX rollout; the GIF and
the MP4 decode and their frames are not blank. Without a GL context they fail, unless LEPJAX_TEST_NO_GL=1
(then they skip, with the reason)."""
import os

import numpy as np
import pytest

from lepjax import cli, render
from lepjax.errors import UserError
from lepjax.envs import kuka_constants as C


def _no_gl(message: str):
    """No OpenGL context here: a failure (CI must render), unless LEPJAX_TEST_NO_GL=1 says this machine
    has no EGL / OSMesa on purpose."""
    if os.environ.get("LEPJAX_TEST_NO_GL") == "1":
        pytest.skip(message)
    pytest.fail(f"{message} (set LEPJAX_TEST_NO_GL=1 to skip the render tests on a machine without GL)")


def _frames_or_skip(traj, **kw):
    try:
        return render.render_frames(traj, **kw)
    except UserError as e:
        if "no OpenGL context" in str(e):
            _no_gl(str(e))
        raise


def _not_blank(frames):
    assert frames.dtype == np.uint8 and frames.ndim == 4 and frames.shape[-1] == 3
    for f in frames:
        assert f.std() > 10, "a blank frame"
        assert len(np.unique(f.reshape(-1, 3), axis=0)) > 50


def test_overlay_draws_the_goal_and_the_forces():
    import jax

    from lepjax.envs import make

    env = make("force")
    params = jax.tree.map(np.asarray, env.sample_params(jax.random.PRNGKey(0)))
    qpos = np.tile(C.HOME_QPOS, (2, 1))
    without = _frames_or_skip(render.Trajectory("force", qpos, np.zeros((2, 3)), params, ""), every=1)
    pressed = _frames_or_skip(render.Trajectory("force", qpos, np.array([[0, 0, 0], [0, 0, 12.0]]), params, ""), every=1)
    _not_blank(without)
    # same pose, 12 N measured: only the measured-force arrow differs, and it is red
    changed = np.any(pressed[1] != pressed[0], axis=-1)
    assert changed.sum() > 100
    r, g, b = (pressed[1][changed][:, i].astype(float).mean() for i in range(3))
    assert r > g + 40 and r > b + 40
    green = lambda f: np.sum((f[..., 1] > 120) & (f[..., 1] > f[..., 0] + 40) & (f[..., 1] > f[..., 2] + 40))  # noqa: E731
    assert green(without[0]) > 20  # the goal marker
    assert np.allclose(render.force_arrow_end((0, 0, 0), (0, 0, 1e4)), (0, 0, render.FORCE_ARROW_MAX_M))


def test_render_command_writes_a_gif_and_an_mp4_that_decode(tmp_path, capsys):
    iio = pytest.importorskip("imageio.v3", reason="the render extra (imageio) is not installed")
    gif = tmp_path / "reach.gif"
    try:
        code = cli.main(["render", "--task", "reach", "--scripted", "full", "--steps", "12", "--every", "3",
                         "--width", "160", "--height", "120", "--out", str(gif)])
    except SystemExit:
        raise
    err = capsys.readouterr().err
    if code == 2 and "no OpenGL context" in err:
        _no_gl(err.strip())
    assert code == 0, err
    frames = iio.imread(gif)
    assert frames.shape == (5, 120, 160, 3)  # steps 0, 3, 6, 9, 12
    _not_blank(frames)
    pytest.importorskip("imageio_ffmpeg", reason="the render extra (imageio-ffmpeg) is not installed")
    mp4 = render.write_video(tmp_path / "reach.mp4", frames, fps=10)
    decoded = iio.imread(str(mp4), plugin="FFMPEG", index=None)
    assert decoded.shape == (5, 120, 160, 3) and np.abs(decoded.astype(int) - frames).mean() < 12
    assert cli.main(["render", "--out", str(tmp_path / "x.avi")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err
    assert cli.main(["render", "--scripted", "dance", "--out", str(gif)]) == 2
    assert "--scripted dance: no such mode for task reach" in capsys.readouterr().err


def _decoded(path):
    iio = pytest.importorskip("imageio.v3", reason="the render extra (imageio) is not installed")
    return iio.imread(path)


def test_render_an_lep_sample_and_a_trained_policy(tmp_path, capsys):
    """--lep: an (untrained) LEP for the KUKA observation drives the arm; --run: the final policy of a
    one-lane `lepjax train` run (its task and instance read back from the run directory)."""
    import jax

    from lepjax.lep.io import save_lep
    from lepjax.lep.model import LEPConfig, init_model

    config = LEPConfig(obs_size=17, act_size=7, h=5, hidden=8)
    lep_file = tmp_path / "lep.npz"
    save_lep(lep_file, init_model(jax.random.key(0), config), config)
    args = ["--steps", "6", "--every", "3", "--width", "96", "--height", "72"]
    code = cli.main(["render", "--task", "reach", "--lep", str(lep_file), *args, "--out", str(tmp_path / "lep.gif")])
    err = capsys.readouterr().err
    if code == 2 and "no OpenGL context" in err:
        _no_gl(err.strip())
    assert code == 0, err
    _not_blank(_decoded(tmp_path / "lep.gif"))
    run = tmp_path / "train"
    assert cli.main(["train", "--task", "force", "--lanes", "1", "--steps", "200", "--eval-every", "100",
                     "--eval-episodes", "1", "--out", str(run)]) == 0
    err = capsys.readouterr().err
    assert "compiling ddpg force (1 lanes): init program" in err and "training ddpg force" in err
    assert cli.main(["render", "--run", str(run), *args, "--out", str(tmp_path / "policy.gif")]) == 0, \
        capsys.readouterr().err
    _not_blank(_decoded(tmp_path / "policy.gif"))
    assert cli.main(["render", "--run", str(run), "--lane", "3", "--out", str(tmp_path / "x.gif")]) == 2
    assert "--lane 3: the run in" in capsys.readouterr().err
    assert cli.main(["render", "--run", str(tmp_path), "--out", str(tmp_path / "x.gif")]) == 2
    assert "no curves.json there" in capsys.readouterr().err
