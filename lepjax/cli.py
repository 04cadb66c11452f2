"""The ``lepjax`` command line.

    lepjax reproduce FIG|all [--preset quick|paper|tiny] [--out runs/<preset>] [--set FIELD=VALUE ...]
                                  run a paper figure (resumes an interrupted run), write figure + table
    lepjax plot FIG|all [--out DIR]   figure + table again from the saved run data alone
    lepjax results [--out DIR] [--path RESULTS.md]   the paper's claims beside ours, from stored data
    lepjax train --agent ddpg|ppo --task T [--noise N --sigma S ...] [--lanes L] [--steps N] [--num-envs E]
                                  train lanes (seeds x instances) of one agent; curves + final params
    lepjax fit-lep [--preset P] [--until lep1|lep2] [--out DIR]
                                  the continuous-learning pipeline (PPO -> LEP1 -> DDPG+LEP1 -> LEP2)
    lepjax bench [env train runs] [--task T] [--lanes L ...] [--agents ddpg ppo lep] [--runs DIR] [--json F]
                                              env steps/s vs bare MJX, training steps/s per algorithm,
                                              compile s, peak memory; wall time of each stored experiment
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


def _figs(name):
    from lepjax import experiments

    return list(experiments.FIGURES) if name == "all" else [name]


def _reproduce(args):
    from lepjax import experiments

    out = args.out or f"runs/{args.preset}"
    for fig in _figs(args.fig):
        t0 = time.time()
        overrides = experiments.parse_overrides(fig, [] if fig == "fig1" else args.set)
        if fig == "fig1" and args.set:
            print(f"[fig1] --set {' '.join(args.set)} does not apply to fig1 (point mass): its preset runs")
        r = experiments.reproduce(fig, args.preset, out, merge=args.merge_noise_groups, **overrides)
        d = Path(r["run_dir"])
        print(f"[{fig}] {'finished' if r['finished'] else 'NOT finished'} in {time.time() - t0:.0f} s -> {d}")
        table = d / f"{fig}_table.md"
        if table.exists():
            print(table.read_text())
    return 0


def _plot(args):
    from lepjax import experiments

    for fig in _figs(args.fig):
        experiments.plot(fig, args.out)
        print(f"[{fig}] figure and table rewritten in {experiments.run_dir(fig, args.out)}")
    return 0


def _results(args):
    from lepjax.experiments.results import write_results

    print(write_results(args.out, args.path))
    return 0


def _train(args):
    import jax
    import numpy as np

    from lepjax import envs, sharding
    from lepjax.agents import common, ddpg, ppo
    from lepjax.io import atomic_write_text, run_metadata

    env = envs.make(args.task)
    kw = dict(total_steps=args.steps, eval_every=args.eval_every, eval_episodes=args.eval_episodes)
    if args.agent == "ppo":
        cfg = ppo.make_config("baselines", **kw)
        hp = ppo.make_hparams(cfg)
    else:
        cfg = ddpg.make_config("baselines", exploration=args.noise, replay_capacity=min(args.steps, 1_000_000),
                               num_envs=args.num_envs, **kw)
        hp = ddpg.make_hparams(cfg, noise={"sigma": args.sigma} if args.noise not in ("param_noise",) else None)
    agent = ppo if args.agent == "ppo" else ddpg
    trainer = agent.make_train(cfg, env)
    lanes = args.lanes
    inst = jax.vmap(env.sample_params)(jax.random.split(jax.random.key(args.instance_seed), lanes))
    keys = jax.random.split(jax.random.key(args.seed), lanes)
    hps = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (lanes,) + np.shape(x)), hp)
    init = sharding.lane_parallel(trainer.init)
    chunk = sharding.lane_parallel(trainer.train_chunk, static_argnums=1)
    state = init(keys, inst, hps)
    per = cfg.cycles_per_eval
    from lepjax.lep.pipeline import _progress

    t0 = time.time()
    for _ in _progress(range(cfg.n_evals), cfg.n_evals, f"{args.agent} {args.task} ({lanes} lanes)", True):
        state, _m = chunk(state, per)
    curve = np.asarray(state.curve) / (env.episode_length if hasattr(env, "episode_length") else 1)
    out = Path(args.out)
    common.save_state(out / "params.npz", agent.params_of(state))
    meta = run_metadata(vars(args))
    meta["seconds"] = time.time() - t0
    atomic_write_text(out / "curves.json", json.dumps({"meta": meta, "eval_steps": trainer.eval_steps.tolist(),
                                                       "curve_normalised": curve.tolist()}, indent=1))
    print("final normalised return per lane:", np.round(curve[:, -1], 3).tolist(), f"-> {out}")
    return 0


def _fit_lep(args):
    from lepjax.lep import pipeline

    result = pipeline.run_pipeline(pipeline.preset(args.preset), args.out, until=args.until)
    print(pipeline.stage_table(result))
    return 0


def _bench(args):
    import jax

    from lepjax import sharding
    from lepjax.experiments import bench
    from lepjax.io import atomic_write_text, run_metadata

    what = args.what or (["runs"] if args.runs else ["env", "train"])
    bad = sorted(set(what) - {"env", "train", "runs"})
    if bad:
        raise ValueError(f"bench: unknown part(s) {bad}; valid: env, train, runs")
    dev = sharding.device_summary()
    device = f"{dev['platform']}: {dev['device_count']} x {dev['device_kinds'][0]}; jax {jax.__version__}"
    print(device, flush=True)
    doc = {"meta": run_metadata(vars(args)), "device": dev}
    if "runs" in what:
        if not args.runs:
            raise ValueError("bench runs: give --runs DIR (a reproduce --out folder or a run directory)")
        doc["runs"] = bench.run_times(args.runs)
        print(bench.runs_table(doc["runs"]), flush=True)
    if "env" in what:
        doc["env"] = bench.env_rates(args.task, args.lanes, steps=args.steps, repeats=args.repeats)
        print(bench.env_table(doc["env"]), flush=True)
    if "train" in what:
        doc["train"] = bench.train_rates(args.task, args.agents, args.lanes, repeats=args.repeats, verbose=True,
                                         num_envs=args.num_envs, train_steps=args.train_steps,
                                         ddpg_cycles=args.ddpg_cycles, replay=args.replay,
                                         eval_episodes=args.eval_episodes, lep_h=args.lep_h)
        print(f"training on {args.task}:", flush=True)
        print(bench.train_table(doc["train"]), flush=True)
    mem = sharding.peak_memory()
    print(f"peak memory: device {bench._gib(mem['device_peak_bytes'])} GiB, host {bench._gib(mem['host_peak_rss_bytes'])} "
          "GiB (resident set)", flush=True)
    doc["peak_memory"] = mem
    if args.json:
        atomic_write_text(args.json, json.dumps(doc, indent=1, default=str))
        print(f"wrote {args.json}", flush=True)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="lepjax", description="Learning to Explore (Bogdanovic & Righetti 2019) in JAX")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="scripted controllers on every KUKA task, scores vs thresholds, a figure")
    d.add_argument("--instances", type=int, default=2)
    d.add_argument("--tasks", nargs="*", default=["reach", "force", "circle", "circle_force"])
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", default="runs/demo")
    r = sub.add_parser("reproduce", help="run a paper figure (resumable), write its figure and table")
    r.add_argument("fig", help="fig1, fig3, fig4, fig5, fig6, fig7 or all")
    r.add_argument("--preset", default="quick", choices=["tiny", "quick", "paper"])
    r.add_argument("--out", default=None, help="default runs/<preset>")
    r.add_argument("--merge-groups", "--merge-noise-groups", dest="merge_noise_groups", action="store_true",
                   help="train the DDPG Gaussian / OU / pink groups as one program, and the DDPG + LEP groups "
                        "as another (faster on a GPU; float rounding then differs from separate programs, "
                        "so long runs give other numbers)")
    r.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="override fields of the figure's config (lepjax.experiments.compare.CompareConfig), "
                        "e.g. --set ddpg_num_envs=8 ddpg_train_steps=100 gaussian=0.1,0.2")
    p = sub.add_parser("plot", help="figure + table again from a run's saved data")
    p.add_argument("fig")
    p.add_argument("--out", default="runs/quick")
    q = sub.add_parser("results", help="RESULTS.md: the paper's claims beside ours, from stored run data")
    q.add_argument("--out", default="runs/paper", help="the reproduce --out folder")
    q.add_argument("--path", default="RESULTS.md")
    t = sub.add_parser("train", help="train lanes of one agent on one task")
    t.add_argument("--agent", default="ddpg", choices=["ddpg", "ppo"])
    t.add_argument("--task", default="reach")
    t.add_argument("--noise", default="gaussian")
    t.add_argument("--sigma", type=float, default=0.2)
    t.add_argument("--lanes", type=int, default=2)
    t.add_argument("--steps", type=int, default=51_200)
    t.add_argument("--eval-every", type=int, default=51_200)
    t.add_argument("--eval-episodes", type=int, default=2)
    t.add_argument("--num-envs", type=int, default=1, help="DDPG: envs per lane stepped together")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--instance-seed", type=int, default=0)
    t.add_argument("--out", default="runs/train")
    f = sub.add_parser("fit-lep", help="the continuous-learning pipeline up to LEP1 or LEP2")
    f.add_argument("--preset", default="quick", choices=["tiny", "quick", "paper"])
    f.add_argument("--until", default="lep2", choices=["lep1", "lep2"])
    f.add_argument("--out", default="runs/continual")
    b = sub.add_parser("bench", help="what BENCHMARKS.md quotes: env steps/s (vs bare MJX), training "
                       "steps/s per algorithm, compile s, peak memory; wall times of stored runs")
    b.add_argument("what", nargs="*", help="env, train, runs (default: env train; runs alone with --runs)")
    b.add_argument("--task", default="force")
    b.add_argument("--lanes", type=int, nargs="+", default=[1, 16], help="batch sizes / lane counts")
    b.add_argument("--steps", type=int, default=100, help="env control steps per timed call")
    b.add_argument("--repeats", type=int, default=2, help="timed calls after a warm-up (median)")
    b.add_argument("--agents", nargs="+", default=["ddpg", "ppo"], choices=["ddpg", "ppo", "lep"],
                   help="lep: DDPG + an LEP (window --lep-h)")
    b.add_argument("--num-envs", type=int, default=1, help="envs per lane (DDPG, PPO)")
    b.add_argument("--train-steps", type=int, default=50, help="DDPG gradient steps per 100-step cycle")
    b.add_argument("--ddpg-cycles", type=int, default=10, help="DDPG cycles per timed chunk")
    b.add_argument("--replay", type=int, default=100_000, help="DDPG replay capacity per lane")
    b.add_argument("--eval-episodes", type=int, default=1, help="evaluation episodes per chunk")
    b.add_argument("--lep-h", type=int, default=10)
    b.add_argument("--runs", default=None, help="a reproduce --out folder: wall time etc. of its stored runs")
    b.add_argument("--json", default=None, help="also write every row here (atomically), with metadata")
    from lepjax.experiments import campaign_cli

    campaign_cli.add_parser(sub)
    args = ap.parse_args(argv)
    import os

    from lepjax import _config

    if not os.environ.get("LEPJAX_CACHE_DIR"):  # compiled programs are kept between invocations
        _config.enable_cache(_config.DEFAULT_CLI_CACHE)
    handlers = {"demo": _demo, "reproduce": _reproduce, "plot": _plot, "train": _train, "fit-lep": _fit_lep,
                "bench": _bench, "results": _results, "campaign": campaign_cli.main}
    try:
        return handlers[args.cmd](args)
    except ValueError as e:  # bad input: a clear message, no traceback
        print(f"lepjax {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
