"""``lepjax demo``: the scripted controllers (``lepjax.envs.scripted``) on every KUKA task, full and
partial modes, scored against the frozen thresholds, and a figure of one instance per task.

    rows, curves = run_demo(["reach", "force"], instances=2, seed=0)   # curves: what the figure draws
    plot_demo(curves, "runs/demo/scripted.png")

The figure has three rows per task: (1) the tip path seen from above for every mode (the full
solution bold) with the goal or circle, (2) reward per step of every mode, and (3) for the contact
tasks the contact force F_z against the target F*. The force axis shows the tracking range
(FORCE_AXIS_FACTOR x the largest F*); impact spikes above it are marked at the top edge with their
peak value, so they do not flatten the tracking to the bottom of the axis.
"""
import time

import numpy as np

from lepjax.envs.kuka_constants import CONTROL_DT

FORCE_AXIS_FACTOR = 2.5  # ours: y range of the force panel = 2.5 x F* (F* <= 15 N; spikes reach ~380 N)
CONTACT_TASKS = ("force", "circle_force")


def run_demo(tasks, instances: int, seed: int, verbose: bool = True):
    """Roll out every scripted mode of each task on ``instances`` random instances. Returns (rows, curves):
    rows [{task, mode, score (instances,), physical_success (instances,)}]; curves {task: {"params":
    TaskParams of instance 0, "modes": {mode: {"ee_pos" (T, 3) m, "force" (T, 3) N, "reward" (T,)}}}}."""
    import jax

    from lepjax.envs import make, physical_success, threshold
    from lepjax.envs.scripted import modes, scripted_rollouts

    rows, curves = [], {}
    if verbose:
        print(f"{'task':13s} {'mode':11s} {'return/len':>10s} {'threshold':>9s} {'physical':>8s}", flush=True)
    for task in tasks:
        t0 = time.time()
        env = make(task)
        params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(seed), instances))
        names = list(modes(task))
        out = scripted_rollouts(env, params, names, jax.random.PRNGKey(seed + 1))
        score = np.asarray(out["reward"].sum(-1)) / env.episode_length
        phys = np.asarray(jax.vmap(jax.vmap(lambda tr, p: physical_success(task, tr, p)[0]),
                                   in_axes=(0, None))(out, params))
        for i, name in enumerate(names):
            rows.append({"task": task, "mode": name, "score": score[i].tolist(), "physical_success": phys[i].tolist()})
            if verbose:
                print(f"{task:13s} {name:11s} {score[i].mean():10.3f} {threshold(task):9.3f} {phys[i].mean():8.0%}",
                      flush=True)
        curves[task] = {"params": jax.tree.map(lambda x: np.asarray(x[0]), params),
                        "modes": {name: {k: np.asarray(out[k][i, 0]) for k in ("ee_pos", "force", "reward")}
                                  for i, name in enumerate(names)}}
        if verbose:
            print(f"  ({task}: {time.time() - t0:.0f} s incl. compile)", flush=True)
    return rows, curves


def force_axis_limit(targets) -> float:
    """Top of the force panel [N]: FORCE_AXIS_FACTOR x the largest target force F*."""
    return FORCE_AXIS_FACTOR * float(np.max(targets))


def spikes_above(t, fz, top: float):
    """Peaks of ``fz`` (T,) above ``top``: [(time, peak N)] per run of consecutive samples above."""
    above = np.asarray(fz) > top
    out, i = [], 0
    while i < len(above):
        if above[i]:
            j = i
            while j < len(above) and above[j]:
                j += 1
            k = i + int(np.argmax(fz[i:j]))
            out.append((float(t[k]), float(fz[k])))
            i = j
        else:
            i += 1
    return out


def _style(name):
    return dict(lw=2.0, zorder=3) if name == "full" else dict(lw=0.9, alpha=0.8)


def plot_demo(curves: dict, path):
    """Draw ``curves`` (``run_demo``) into ``path`` (PNG, atomically). Returns the path."""
    from lepjax.analysis.figures import pyplot, save_figure

    fig = demo_figure(curves)
    save_figure(fig, path, dpi=90)
    pyplot().close(fig)
    return path


def demo_figure(curves: dict):
    """The matplotlib figure of ``curves`` (``run_demo``), described in the module docstring."""
    from lepjax.analysis.figures import subplots

    n = len(curves)
    fig, axes = subplots(3, n, figsize=(4.4 * n, 10.5), squeeze=False)
    for j, (task, c) in enumerate(curves.items()):
        p, mode_curves = c["params"], c["modes"]
        ax = axes[0, j]
        for name, m in mode_curves.items():
            ax.plot(m["ee_pos"][:, 0], m["ee_pos"][:, 1], label=name, **_style(name))
        if task in ("circle", "circle_force"):
            a = np.linspace(0, 2 * np.pi, 100)
            ax.plot(p.center[0] + p.radius * np.cos(a), p.center[1] + p.radius * np.sin(a), "k--", lw=1, label="circle")
        else:
            ax.plot(*np.asarray(p.goal)[:2], "k*", ms=12, label="goal")
        ax.set_title(f"{task}: tip path (instance 0)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.axis("equal")
        ax.legend(fontsize=7, title="mode", title_fontsize=7)
        ax = axes[1, j]
        for name, m in mode_curves.items():
            ax.plot(np.arange(len(m["reward"])) * CONTROL_DT, m["reward"], label=name, **_style(name))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("reward per step")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=7, title="mode", title_fontsize=7)
        ax = axes[2, j]
        if task not in CONTACT_TASKS:
            ax.text(0.5, 0.5, "no contact in this task\n(free-space motion)", ha="center", va="center",
                    transform=ax.transAxes, color="0.4")
            ax.set_axis_off()
            continue
        target = float(p.force)
        top = force_axis_limit([target])
        marked = False
        for name, m in mode_curves.items():
            t = np.arange(len(m["force"])) * CONTROL_DT
            fz = m["force"][:, 2]
            (line,) = ax.plot(t, np.minimum(fz, top), label=f"F_z, {name}", **_style(name))
            spikes = spikes_above(t, fz, top)
            for ts, _ in spikes:
                ax.plot(ts, top, "^", color=line.get_color(), ms=6, clip_on=False,
                        label=None if marked else f"spike above {top:.0f} N (largest per mode labelled)")
                marked = True
            if spikes:  # the largest spike of each mode gets its value
                ts, peak = max(spikes, key=lambda sp: sp[1])
                ax.annotate(f"{peak:.0f} N", (ts, top), textcoords="offset points", xytext=(2, 4), fontsize=6,
                            color=line.get_color())
        ax.axhline(target, color="k", ls="--", lw=1.2, label=f"F* = {target:.1f} N (target)")
        ax.set_ylim(-0.5, top * 1.12)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("contact force F_z [N]")
        ax.set_title(f"{task}: force tracking (cut at {top:.0f} N)", fontsize=9)
        ax.legend(fontsize=6, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fig.tight_layout()
    return fig


__all__ = ["run_demo", "plot_demo", "demo_figure", "force_axis_limit", "spikes_above", "FORCE_AXIS_FACTOR"]
