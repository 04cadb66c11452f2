"""The ``lepjax`` command line.

    lepjax demo [--instances N] [--out DIR]   scripted controllers solving every KUKA task (+ partial
                                              versions), scores against the frozen thresholds, a figure
"""
import argparse
import json
import sys
import time
from pathlib import Path


def _demo(args):
    import jax
    import numpy as np

    from lepjax.envs import make, physical_success, threshold
    from lepjax.envs.scripted import modes, scripted_rollouts
    from lepjax.io import atomic_write_text, run_metadata

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, curves = [], {}
    print(f"{'task':13s} {'mode':11s} {'return/len':>10s} {'threshold':>9s} {'physical':>8s}")
    for task in args.tasks:
        t0 = time.time()
        env = make(task)
        params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(args.seed), args.instances))
        names = list(modes(task))
        out = scripted_rollouts(env, params, names, jax.random.PRNGKey(args.seed + 1))
        score = np.asarray(out["reward"].sum(-1)) / env.episode_length
        phys = np.asarray(jax.vmap(jax.vmap(lambda tr, p: physical_success(task, tr, p)[0]), in_axes=(0, None))(out, params))
        for i, name in enumerate(names):
            rows.append({"task": task, "mode": name, "score": score[i].tolist(), "physical_success": phys[i].tolist()})
            print(f"{task:13s} {name:11s} {score[i].mean():10.3f} {threshold(task):9.3f} {phys[i].mean():8.0%}")
        curves[task] = {k: np.asarray(out[k][0, 0]) for k in ("ee_pos", "force", "reward")}
        curves[task]["params"] = jax.tree.map(lambda x: np.asarray(x[0]), params)
        print(f"  ({task}: {time.time() - t0:.0f} s incl. compile)", flush=True)
    atomic_write_text(out_dir / "scores.json", json.dumps({"meta": run_metadata(vars(args)), "rows": rows}, indent=1))
    _plot_demo(curves, out_dir / "scripted.png")
    print(f"wrote {out_dir / 'scores.json'} and {out_dir / 'scripted.png'}")
    return 0


def _plot_demo(curves, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, len(curves), figsize=(4 * len(curves), 7), squeeze=False)
    for j, (task, c) in enumerate(curves.items()):
        ax = axes[0, j]
        ax.plot(c["ee_pos"][:, 0], c["ee_pos"][:, 1], label="tip path (full solution)")
        p = c["params"]
        if task in ("circle", "circle_force"):
            a = np.linspace(0, 2 * np.pi, 100)
            ax.plot(p.center[0] + p.radius * np.cos(a), p.center[1] + p.radius * np.sin(a), "k--", label="circle")
        else:
            ax.plot(*p.goal[:2], "k*", ms=12, label="goal")
        ax.set_title(task)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.axis("equal")
        ax.legend(fontsize=7)
        ax = axes[1, j]
        t = np.arange(len(c["reward"])) * 0.01
        ax.plot(t, c["reward"], label="reward")
        ax.set_xlabel("t [s]")
        if task in ("force", "circle_force"):
            ax2 = ax.twinx()
            ax2.plot(t, c["force"][:, 2], "C1", label="F_z [N]")
            ax2.axhline(float(p.force), color="C1", ls="--")
            ax2.set_ylabel("F_z [N]")
        ax.set_ylabel("reward per step")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="lepjax", description="Learning to Explore (Bogdanovic & Righetti 2019) in JAX")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="scripted controllers on every KUKA task, scores vs thresholds, a figure")
    d.add_argument("--instances", type=int, default=2)
    d.add_argument("--tasks", nargs="*", default=["reach", "force", "circle", "circle_force"])
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", default="runs/demo")
    args = ap.parse_args(argv)
    if args.cmd == "demo":
        return _demo(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
