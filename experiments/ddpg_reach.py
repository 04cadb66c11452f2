"""DDPG (``baselines`` preset) on many KUKA reach instances x noise settings x seeds, as lanes of ONE program.

Lanes = noise settings x task instances x seeds, flattened to one ``vmap`` axis:
  * settings: Gaussian sigma in ``--gauss-sigmas`` and Ornstein-Uhlenbeck sigma in ``--ou-sigmas``
    (theta 0.15, dt 0.01, reset to 0 every episode: Baselines' processes, ``lepjax.exploration``);
  * instances: ``vmap(env.sample_params)`` of ``--instances`` keys split from ``--instance-seed``;
  * seeds: ``--seeds`` network / noise seeds per (setting, instance); the same lane key for every
    setting (common random numbers: the same initial networks for every noise setting).
Gaussian and OU lanes share one program through a small switch process defined here
(``gaussian_or_ou``): per lane it returns either the Gaussian sample (N(0, sigma^2), as
``exploration.gaussian``) or the OU sample (exactly ``exploration.ou``'s update, its state reset at every
episode start), chosen by a per-lane flag. On a GPU the step time is latency-bound, so one program of
2L lanes costs about what one of L lanes does; two programs would cost twice that.

Training runs in chunks of ``--eval-every`` env steps (``jit(vmap(train_chunk))``, state donated), each
ending with ``--eval-episodes`` noise-free evaluation episodes (the curve point), until
``--max-steps`` or the deadline (``--time-budget-s`` from start or ``--deadline`` in epoch seconds: no
chunk is started that would not end in time). Results are written after every chunk, so a run cut
short still leaves its curves. ``--wait-for FILE``: compile first, then wait until FILE exists before
allocating and running (to overlap compilation with another job on the same device).

Output (``--out`` dir): ``ddpg_reach.json`` (config, metadata, instances, per-lane curves, raw and
normalised by the episode length, per-setting mean/std curves, final returns, fraction of instances at
or above the reach threshold, time to threshold, the best noise) and ``ddpg_reach.png`` (mean +- std of
the normalised curves per setting, the threshold dashed).

    python experiments/ddpg_reach.py --tiny --out /tmp/ddpg_reach_tiny              # CPU smoke run
    python experiments/ddpg_reach.py --out $OUT --instances 50 --time-budget-s 420     # GPU
    python experiments/ddpg_reach.py --plot-only experiments/results/ddpg_reach_gpu.json
"""
import argparse
import functools
import json
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("LEPJAX_CACHE_DIR", str(REPO / ".jax_cache"))
if str(REPO) not in sys.path:  # the device copy of the repo has lepjax uninstalled
    sys.path.insert(0, str(REPO))

import lepjax  # noqa: E402,F401  (sets XLA_FLAGS and float32 matmul precision before jax is used)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from lepjax import envs, exploration  # noqa: E402
from lepjax.agents import ddpg  # noqa: E402
from lepjax.exploration import NoiseProcess, gaussian, ou  # noqa: E402
from lepjax.io import atomic_write_bytes, atomic_write_text, run_metadata  # noqa: E402
from lepjax.pytree import pytree_dataclass, tree_bytes  # noqa: E402

N_CONSECUTIVE = 3  # SPEC section 7: a run reaches the threshold once it stays above it for 3 evaluations


# --------------------------------------------------------------------------- the switch process

@pytree_dataclass
class SwitchParams:
    """gauss / ou: the two processes' params; use_ou: () float32, 1 = OU lane, 0 = Gaussian lane."""

    gauss: gaussian.GaussianParams
    ou: ou.OUParams
    use_ou: jax.Array


def switch_params(kind: str, sigma: float) -> SwitchParams:
    if kind not in ("gaussian", "ou"):
        raise ValueError(f"gaussian_or_ou: kind must be 'gaussian' or 'ou', got {kind!r}")
    return SwitchParams(gauss=gaussian.make_params(sigma=sigma), ou=ou.make_params(sigma=sigma),
                        use_ou=jnp.asarray(1.0 if kind == "ou" else 0.0, jnp.float32))


def make_gaussian_or_ou(action_size: int) -> NoiseProcess:
    """Gaussian or OU per lane (``SwitchParams.use_ou``); each lane's noise has exactly its process' law."""
    g, o = exploration.make_gaussian(action_size), exploration.make_ou(action_size)

    def make(kind="gaussian", sigma=exploration.DEFAULT_SIGMA):
        return switch_params(kind, sigma)

    def init(key, p):
        return o.init(key, p.ou)

    def reset(key, state, p):
        return o.reset(key, state, p.ou)

    def sample(key, state, obs, t, p):
        kg, ko = jax.random.split(key)
        eps_g, _ = g.sample(kg, exploration.NoState(), obs, t, p.gauss)
        eps_o, state = o.sample(ko, state, obs, t, p.ou)
        return jnp.where(p.use_ou > 0.5, eps_o, eps_g), state

    return NoiseProcess("gaussian_or_ou", action_size, make, init, reset, sample)


# --------------------------------------------------------------------------- analysis

def time_to_threshold(curve, steps, thr, k=N_CONSECUTIVE):
    """First eval step from which ``k`` consecutive evaluations are >= thr (None: censored)."""
    ok = np.asarray(curve) >= thr
    for i in range(len(ok) - k + 1):
        if ok[i:i + k].all():
            return int(steps[i])
    return None


def analyse(result: dict) -> dict:
    """Per-setting summaries from the per-lane normalised curves (in place; returns ``result``)."""
    thr = result["threshold"]
    steps = np.asarray(result["eval_steps"])
    norm = np.asarray(result["curves_normalised"], dtype=float)  # (L, n)
    lanes = result["lanes"]
    per = []
    for si, st in enumerate(result["settings"]):
        idx = [i for i, ln in enumerate(lanes) if ln["setting"] == si]
        c = norm[idx] if len(steps) else np.zeros((len(idx), 0))
        final = c[:, -1] if c.shape[1] else np.full(len(idx), np.nan)
        last3 = c[:, -N_CONSECUTIVE:].mean(1) if c.shape[1] else final
        ttt = [time_to_threshold(row, steps, thr) for row in c]
        # per instance: mean over seeds of the final value; an instance is solved if that mean >= thr
        inst = sorted({lanes[i]["instance"] for i in idx})
        inst_final = [float(np.mean([final[j] for j, i in enumerate(idx) if lanes[i]["instance"] == q]))
                      for q in inst]
        per.append({
            **st,
            "n_lanes": len(idx), "n_instances": len(inst),
            "mean_curve": c.mean(0).tolist() if c.shape[1] else [],
            "std_curve": c.std(0).tolist() if c.shape[1] else [],
            "final_mean": float(np.mean(final)), "final_std": float(np.std(final)),
            "final_median": float(np.median(final)),
            "last3_mean": float(np.mean(last3)),
            "frac_runs_final_ge_thr": float(np.mean(final >= thr)),
            "frac_instances_final_ge_thr": float(np.mean(np.asarray(inst_final) >= thr)),
            "frac_runs_last3_all_ge_thr": float(np.mean([(row[-N_CONSECUTIVE:] >= thr).all() for row in c]))
            if c.shape[1] >= N_CONSECUTIVE else float("nan"),
            "frac_runs_reached_thr": float(np.mean([t is not None for t in ttt])),
            "time_to_threshold": ttt,
            "mean_curve_crossing_step": time_to_threshold(c.mean(0), steps, thr, k=1) if c.shape[1] else None,
        })
    best = max(range(len(per)), key=lambda i: (per[i]["frac_instances_final_ge_thr"], per[i]["final_mean"]))
    result["per_setting"] = per
    result["best_setting"] = {"index": best, "label": per[best]["label"],
                              "frac_instances_final_ge_thr": per[best]["frac_instances_final_ge_thr"],
                              "final_mean": per[best]["final_mean"]}
    return result


def summary_table(result: dict) -> str:
    lines = [f"reach threshold {result['threshold']} (normalised return); {result['steps_done']:,} steps/lane; "
             f"{len(result['lanes'])} lanes",
             "| noise | lanes | final norm. return mean +- std | median | frac instances >= thr (final) | "
             "frac runs last 3 >= thr | frac reached (3 evals) | mean-curve crossing |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for p in result["per_setting"]:
        cross = f"{p['mean_curve_crossing_step']:,}" if p["mean_curve_crossing_step"] else "-"
        lines.append(f"| {p['label']} | {p['n_lanes']} | {p['final_mean']:.3f} +- {p['final_std']:.3f} | "
                     f"{p['final_median']:.3f} | {p['frac_instances_final_ge_thr']:.2f} | "
                     f"{p['frac_runs_last3_all_ge_thr']:.2f} | {p['frac_runs_reached_thr']:.2f} | {cross} |")
    lines.append(f"best noise: {result['best_setting']['label']}")
    return "\n".join(lines)


def plot(result: dict, path) -> bool:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception as e:  # the device image may lack matplotlib: plot later with --plot-only
        print(f"[ddpg_reach] no plot ({e!r})", flush=True)
        return False
    steps = np.asarray(result["eval_steps"])
    if not len(steps):
        return False
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for p in result["per_setting"]:
        m, s = np.asarray(p["mean_curve"]), np.asarray(p["std_curve"])
        ls = "-" if p["kind"] == "gaussian" else "--"
        line, = ax.plot(steps, m, ls, label=f"{p['label']} ({p['frac_instances_final_ge_thr']:.0%} >= thr)")
        ax.fill_between(steps, m - s, m + s, color=line.get_color(), alpha=0.12)
    ax.axhline(result["threshold"], color="k", ls=":", lw=1, label=f"threshold {result['threshold']}")
    ax.set_xlabel("env steps per lane")
    ax.set_ylabel("normalised return (return / episode length)")
    n_inst = result["config"]["instances"]
    ax.set_title(f"DDPG (baselines) on KUKA reach: {n_inst} instances x {result['config']['seeds']} seed(s)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return True


# --------------------------------------------------------------------------- main

def _tree_to_list(tree):
    """A pytree dataclass (e.g. TaskParams) as a JSON-ready dict of nested lists."""
    import dataclasses
    if dataclasses.is_dataclass(tree):
        return {f.name: _tree_to_list(getattr(tree, f.name)) for f in dataclasses.fields(tree)}
    return np.asarray(tree).tolist()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/ddpg_reach")
    ap.add_argument("--instances", type=int, default=50)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--gauss-sigmas", type=float, nargs="*", default=[0.1, 0.2, 0.3])
    ap.add_argument("--ou-sigmas", type=float, nargs="*", default=[0.1, 0.2, 0.3])
    ap.add_argument("--max-steps", type=int, default=1_000_000, help="env steps per lane (upper bound)")
    ap.add_argument("--eval-every", type=int, default=10_000, help="env steps per chunk / curve point")
    ap.add_argument("--periods-per-chunk", type=int, default=1)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--num-envs", type=int, default=1, help="envs per lane stepped together (DDPGConfig.num_envs)")
    ap.add_argument("--train-steps", type=int, default=50, help="gradient steps per cycle (Baselines: 50)")
    ap.add_argument("--replay", type=int, default=None, help="replay capacity (default min(1e6, max-steps))")
    ap.add_argument("--seed", type=int, default=0, help="lane keys")
    ap.add_argument("--instance-seed", type=int, default=2019, help="task instances")
    ap.add_argument("--time-budget-s", type=float, default=None, help="stop starting chunks after this (from start)")
    ap.add_argument("--deadline", type=float, default=None, help="absolute epoch seconds, like --time-budget-s")
    ap.add_argument("--wait-for", default=None, help="compile, then wait for this file before running")
    ap.add_argument("--tiny", action="store_true", help="CPU smoke run: 2 instances, gaussian 0.2, 2000 steps")
    ap.add_argument("--plot-only", default=None, metavar="JSON", help="redo analysis + PNG from a saved JSON")
    args = ap.parse_args(argv)
    t_start = time.time()
    if args.plot_only:
        result = analyse(json.loads(Path(args.plot_only).read_text()))
        print(summary_table(result))
        png = Path(args.plot_only).with_suffix(".png")
        if plot(result, png):
            print(f"[ddpg_reach] wrote {png}")
        return result
    if args.tiny:
        args.instances, args.seeds = 2, 1
        args.gauss_sigmas, args.ou_sigmas = [0.2], []
        args.max_steps, args.eval_every, args.eval_episodes = 2000, 1000, 2
    deadline = args.deadline
    if args.time_budget_s is not None:
        deadline = min(deadline or math.inf, t_start + args.time_budget_s)
    replay_cap = args.replay or min(1_000_000, args.max_steps)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = envs.make("reach")
    thr = envs.threshold("reach")
    settings = [{"kind": "gaussian", "sigma": s, "label": f"gaussian {s:g}"} for s in args.gauss_sigmas]
    settings += [{"kind": "ou", "sigma": s, "label": f"ou {s:g}"} for s in args.ou_sigmas]
    if not settings:
        raise SystemExit("no noise settings")
    noise = make_gaussian_or_ou(env.action_size)
    cfg = ddpg.make_config("baselines", exploration=noise, replay_capacity=replay_cap, total_steps=args.max_steps,
                           eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                           num_envs=args.num_envs, train_steps=args.train_steps)
    lanes, hps, keys = [], [], []
    base = jax.random.key(args.seed)
    for si, st in enumerate(settings):
        for q in range(args.instances):
            for sd in range(args.seeds):
                lanes.append({"setting": si, "instance": q, "seed": sd})
                hps.append(ddpg.make_hparams(cfg, noise=switch_params(st["kind"], st["sigma"])))
                keys.append(jax.random.fold_in(base, sd * 1_000_003 + q))
    L = len(lanes)
    hps = exploration.stack_params(hps)
    keys = jnp.stack(keys)
    inst_params = jax.vmap(env.sample_params)(jax.random.split(jax.random.key(args.instance_seed), args.instances))
    inst_idx = jnp.asarray([ln["instance"] for ln in lanes])
    env_params = jax.tree.map(lambda x: x[inst_idx], inst_params)

    trainer = ddpg.make_train(cfg, env)
    n_cycles = cfg.cycles_per_eval * args.periods_per_chunk
    chunk_steps = n_cycles * cfg.cycle_steps
    init_j = jax.jit(jax.vmap(trainer.init))
    chunk_j = jax.jit(jax.vmap(functools.partial(trainer.train_chunk, n_cycles=n_cycles)), donate_argnums=0)
    device = f"{jax.devices()[0].platform}: {jax.devices()[0].device_kind}"
    print(f"[ddpg_reach] {device}; {L} lanes = {len(settings)} settings x {args.instances} instances x "
          f"{args.seeds} seeds; {cfg.num_envs} envs/lane;"
          f" chunk {chunk_steps} steps; max {args.max_steps}; replay {replay_cap}", flush=True)
    t0 = time.time()
    shape = jax.eval_shape(init_j, keys, env_params, hps)
    init_c = init_j.lower(keys, env_params, hps).compile()
    chunk_c = chunk_j.lower(shape).compile()
    compile_s = time.time() - t0
    state_bytes = tree_bytes(shape)
    print(f"[ddpg_reach] compiled in {compile_s:.1f} s; state {state_bytes / 2**30:.2f} GiB", flush=True)
    if args.wait_for:
        tw = time.time()
        while not os.path.exists(args.wait_for):
            if deadline and time.time() > deadline:
                break
            time.sleep(1.0)
        print(f"[ddpg_reach] waited {time.time() - tw:.1f} s for {args.wait_for}", flush=True)

    meta = run_metadata({**vars(args), "replay_capacity": replay_cap, "n_lanes": L, "ddpg_config": str(cfg)})
    result = {
        "meta": meta, "config": {**vars(args), "replay_capacity": replay_cap, "chunk_steps": chunk_steps},
        "ddpg_config": {k: (str(v) if k == "exploration" else v) for k, v in vars(cfg).items()},
        "threshold": thr, "episode_length": env.episode_length, "settings": settings, "lanes": lanes,
        "instances": _tree_to_list(inst_params), "device": device, "compile_s": compile_s,
        "state_bytes": state_bytes,
    }
    t_run = time.time()
    state = jax.block_until_ready(init_c(keys, env_params, hps))
    try:
        st = jax.devices()[0].memory_stats() or {}
    except Exception:
        st = {}
    result["mem_after_init_bytes"] = st.get("bytes_in_use")
    steps, curves, chunk_times, train_ret, closs = [], [], [], [], []
    done = 0
    while done < args.max_steps:
        est = chunk_times[-1] if chunk_times else 0.0
        if deadline and time.time() + est * 1.05 > deadline:
            print(f"[ddpg_reach] deadline: stopping at {done:,} steps/lane", flush=True)
            break
        tc = time.time()
        state, m = chunk_c(state)
        ret = np.asarray(m["eval_return"])  # (L, periods) -- blocks until the chunk is done
        chunk_times.append(time.time() - tc)
        steps.extend(int(s) for s in np.asarray(m["eval_step"])[0])
        curves.append(ret)
        er = np.asarray(m["episode_return"])
        train_ret.append(np.nanmean(np.where(np.isfinite(er), er, np.nan), axis=1) if np.isfinite(er).any() else
                         np.full(L, np.nan))
        closs.append(np.asarray(m["critic_loss"]).mean(1))
        done = steps[-1]
        curve = np.concatenate(curves, axis=1)
        norm = curve / env.episode_length
        result.update(
            steps_done=done, eval_steps=steps, curves=curve.tolist(), curves_normalised=norm.tolist(),
            train_episode_return_per_chunk=np.stack(train_ret, 1).tolist(),
            critic_loss_per_chunk=np.stack(closs, 1).tolist(),
            chunk_times_s=chunk_times, run_s=time.time() - t_run,
            env_steps_per_s=L * chunk_steps * len(chunk_times) / sum(chunk_times),
            losses_finite=bool(np.all(np.isfinite(np.stack(closs)))),
        )
        analyse(result)
        atomic_write_text(out / "ddpg_reach.json", json.dumps(result))
        fr = " ".join(f"{p['label']}:{p['final_mean']:.2f}/{p['frac_instances_final_ge_thr']:.2f}"
                      for p in result["per_setting"])
        print(f"  {done:>8,} steps  {time.time() - t_start:6.0f} s  chunk {chunk_times[-1]:.1f} s  "
              f"{result['env_steps_per_s']:,.0f} env-steps/s | mean/frac>=thr {fr}", flush=True)
    try:
        st = jax.devices()[0].memory_stats() or {}
    except Exception:
        st = {}
    result["peak_mem_bytes"] = st.get("peak_bytes_in_use")
    result["total_s"] = time.time() - t_start
    if "eval_steps" not in result:
        print("[ddpg_reach] no chunk ran", flush=True)
        atomic_write_text(out / "ddpg_reach.json", json.dumps(result))
        return result
    atomic_write_text(out / "ddpg_reach.json", json.dumps(result))
    print(summary_table(result), flush=True)
    if plot(result, out / "ddpg_reach.png"):
        print(f"[ddpg_reach] wrote {out / 'ddpg_reach.png'}", flush=True)
    return result


if __name__ == "__main__":
    main()
