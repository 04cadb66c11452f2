"""Training throughput of DDPG and PPO (env steps/s, gradient updates included) against the number of lanes.

For every agent and lane count L it builds the programs a real run uses,

    init   = jit(vmap(trainer.init))
    chunk  = jit(vmap(partial(trainer.train_chunk, n_cycles=K)), donate_argnums=0)
    evalp  = jit(vmap(noise-free evaluation of the lane's current policy))   (for the subtraction)

compiles them (``.lower().compile()``), then per (agent, L): init once, one warm-up chunk, ``--repeats``
timed chunks (median), and the evaluation program alone. On a GPU (``--procs``, default one process
per case) every case is lowered and compiled in its own process at the same time (tracing MJX takes
tens of seconds and holds the GIL), and after all have compiled the timed runs go one at a time, in
case order (largest L first), so no two timings overlap and no compilation runs beside them.
A chunk is K cycles and ends with one ``eval_episodes``-episode evaluation (``eval_every`` = the chunk),
so the evaluation is timed separately and subtracted:

    train env-steps/s   = L * chunk_steps / (t_chunk - t_eval)          (env steps + gradient steps)
    incl-eval env-steps/s = L * chunk_steps / t_chunk                    (what the timed chunk did)
    1M-step lane time   = 1e6 * (t_chunk - t_eval) / chunk_steps + (1e6 / 51200) * t_eval * 10 / E
                          (the default grid: one 10-episode evaluation every 51_200 steps; E = the
                          timed evaluation's episodes, 10 on GPU, 1 on CPU, scaled linearly)
    300 x 1M extrapolation = ceil(300 / L) sequential batches of L lanes x the 1M-step lane time.

DDPG: ``baselines`` preset (64-64, 100 env steps + 50 gradient steps per cycle, batch 64; with
``--ddpg-envs E`` 100 steps of E envs per lane + ``--ddpg-train-steps`` gradient steps) with
Gaussian noise sigma 0.2 (``--ddpg-noise``); adaptive parameter noise (Baselines' default, it costs an
extra perturbed actor and an adaptation batch every gradient step) at ``--param-noise-lanes``.
PPO: ``baselines`` preset (2048 steps, 10 epochs x 32 minibatches per update, one env per lane).
Replay capacity ``--replay`` (Baselines: 1e6; it sets memory, not speed: add and sample are O(1)).

Reported per row: env-steps/s total and per lane, compile seconds (per program; a persistent-cache
hit is flagged), state bytes (the vmapped train state, analytic), device memory in use after init
and the process' peak so far (``jax.devices()[0].memory_stats()``, GPU only), and the extrapolation.

    python experiments/bench/bench_train.py                       # CPU: L = 1 2 4 8
    python experiments/bench/bench_train.py --gpu --out $OUT/bench_train_gpu.json   # L = 1 8 32 128 300
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
os.environ.setdefault("LEPJAX_CACHE_DIR", str(REPO / ".jax_cache"))

import lepjax  # noqa: E402,F401  (sets XLA_FLAGS and float32 matmul precision before jax is used)

import jax  # noqa: E402

from lepjax import envs  # noqa: E402
from lepjax._config import CACHE_EVENTS  # noqa: E402
from lepjax.experiments.bench import TrainCase, train_table  # noqa: E402
from lepjax.io import atomic_write_text, run_metadata  # noqa: E402

CPU_LANES = [1, 2, 4, 8]
GPU_LANES = [1, 8, 32, 128, 300]

_EVENTS = CACHE_EVENTS  # persistent-cache hits / misses, counted by lepjax._config


def Case(agent, noise, lanes, n_envs, env, args):
    """The (agent, noise, L, E) case of ``args`` (``lepjax.experiments.bench.TrainCase``)."""
    return TrainCase(agent, noise, lanes, env, num_envs=n_envs, train_steps=_train_steps(args, n_envs),
                     sigma=args.ddpg_sigma, ddpg_cycles=args.ddpg_cycles, ppo_cycles=args.ppo_cycles,
                     replay=args.replay, eval_episodes=args.eval_episodes, seed=args.seed)


markdown = train_table  # (rows, device) -> the markdown table


def _train_steps(args, n_envs):
    """DDPG gradient steps per cycle for E = ``n_envs`` (``--ddpg-train-steps``, aligned with ``--ddpg-envs``)."""
    ts = args.ddpg_train_steps
    if len(ts) == 1:
        return ts[0]
    if len(ts) != len(args.ddpg_envs):
        raise SystemExit(f"--ddpg-train-steps {ts}: give one value or one per --ddpg-envs value {args.ddpg_envs}")
    return ts[args.ddpg_envs.index(n_envs)] if n_envs in args.ddpg_envs else 50


def _specs(args, lanes, ppo_lanes, pn_lanes):
    """(agent, noise, L, E) in run order: largest L first (the 300-lane target first), DDPG (each
    ``--ddpg-envs`` E; param noise with E = 1) then PPO (E = 1)."""
    out = []
    for L in sorted(set(lanes) | set(ppo_lanes) | set(pn_lanes), reverse=True):
        if "ddpg" in args.agents and L in lanes:
            out += [("ddpg", args.ddpg_noise, L, e) for e in args.ddpg_envs]
        if "ddpg" in args.agents and L in pn_lanes:
            out.append(("ddpg", "param_noise", L, 1))
        if "ppo" in args.agents and L in ppo_lanes:
            out.append(("ppo", None, L, 1))
    return out


def _compile_case(c):
    before = _EVENTS["hits"]
    c.compile_all()
    return _EVENTS["hits"] > before


def _wait_for(pred, timeout, poll=0.5):
    t0 = time.time()
    while not pred():
        if timeout is not None and time.time() - t0 > timeout:
            return False
        time.sleep(poll)
    return True


def _child(args, specs, env):
    """One case in its own process: lower + compile now, then (after every case has compiled, or the
    barrier timed out) wait for the previous case's turn to end, run, write the row."""
    i, d = args._child, Path(args._dir)
    c = Case(*specs[i], env, args)
    t0 = time.perf_counter()
    _compile_case(c)
    c.lower_compile_s = time.perf_counter() - t0
    print(f"  [{i}] compiled {c.name}: lower+compile {c.lower_compile_s:.1f} s "
          f"(chunk {c.compile_s['chunk']:.1f}, init {c.compile_s['init']:.1f}, eval {c.compile_s['eval']:.1f})",
          flush=True)
    (d / f"ready_{i}").touch()
    _wait_for(lambda: len(list(d.glob("ready_*"))) >= len(specs), args.barrier_s)
    if i > 0:
        _wait_for(lambda: (d / f"done_{i - 1}").exists(), None)
    row = c.run(args.repeats)
    row["lower_compile_s"] = c.lower_compile_s
    atomic_write_text(d / f"row_{i}.json", json.dumps(row))
    print(f"  [{i}] {c.name}: {row['train_steps_per_s']:,.0f} env-steps/s ({row['train_steps_per_s_per_lane']:,.0f}/lane), "
          f"chunk {row['t_chunk_s']:.2f} s, eval {row['t_eval_s']:.3f} s, first {row['t_first_chunk_s']:.2f} s, "
          f"300x1M ~ {row['extrap_300x1M_s'] / 60:.1f} min", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gpu", action="store_true", help=f"default lanes {GPU_LANES} (CPU: {CPU_LANES})")
    ap.add_argument("--lanes", type=int, nargs="+", default=None)
    ap.add_argument("--agents", nargs="+", default=["ddpg", "ppo"], choices=["ddpg", "ppo"])
    ap.add_argument("--ppo-lanes", type=int, nargs="*", default=None, help="PPO lane counts (default: --lanes)")
    ap.add_argument("--env", default="reach", choices=["reach", "pointmass"])
    ap.add_argument("--ddpg-noise", default="gaussian")
    ap.add_argument("--ddpg-sigma", type=float, default=0.2)
    ap.add_argument("--param-noise-lanes", type=int, nargs="*", default=None,
                    help="lane counts for DDPG with adaptive parameter noise (default: the largest L)")
    ap.add_argument("--ddpg-cycles", type=int, default=None, help="DDPG cycles (100 env steps) per chunk "
                    "(default 20 GPU, 10 CPU)")
    ap.add_argument("--ddpg-envs", type=int, nargs="+", default=[1],
                    help="DDPG envs per lane (DDPGConfig.num_envs), one case per value")
    ap.add_argument("--ddpg-train-steps", type=int, nargs="+", default=[50],
                    help="DDPG gradient steps per cycle (Baselines 50): one value, or one per --ddpg-envs value")
    ap.add_argument("--ppo-cycles", type=int, default=1, help="PPO updates (2048 env steps) per chunk")
    ap.add_argument("--replay", type=int, default=None, help="DDPG replay capacity (default 1e6 GPU, 1e5 CPU)")
    ap.add_argument("--eval-episodes", type=int, default=None, help="per chunk (default 10 GPU, 1 CPU; the "
                    "1M-step extrapolation scales the timed evaluation to 10 episodes every 51_200 steps)")
    ap.add_argument("--repeats", type=int, default=None, help="timed chunks after the warm-up (default 1 GPU, 2 CPU)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--procs", type=int, default=None, help="cases lowered + compiled in parallel processes "
                    "(default: GPU all cases, CPU 1 = in-process, sequential); runs are always one at a time")
    ap.add_argument("--barrier-s", type=float, default=400.0, help="max wait for all cases to compile")
    ap.add_argument("--time-budget-s", type=float, default=None, help="kill what is still pending after this")
    ap.add_argument("--out", default=None, help="JSON (written after every row)")
    ap.add_argument("--_child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_dir", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    lanes = args.lanes or (GPU_LANES if args.gpu else CPU_LANES)
    args.ddpg_cycles = args.ddpg_cycles or (20 if args.gpu else 10)
    args.replay = args.replay or (1_000_000 if args.gpu else 100_000)
    args.eval_episodes = args.eval_episodes or (10 if args.gpu else 1)
    args.repeats = args.repeats or (1 if args.gpu else 2)
    pn_lanes = [max(lanes)] if args.param_noise_lanes is None else args.param_noise_lanes
    ppo_lanes = lanes if args.ppo_lanes is None else args.ppo_lanes
    specs = _specs(args, lanes, ppo_lanes, pn_lanes)
    env = envs.make(args.env)
    if args._child is not None:
        return _child(args, specs, env)

    procs = args.procs if args.procs is not None else (len(specs) if args.gpu else 1)
    device = f"{jax.devices()[0].platform}: {jax.devices()[0].device_kind}"
    print(f"[bench_train] {device}; jax {jax.__version__}; {len(specs)} cases {specs}; procs {procs}", flush=True)
    meta = run_metadata({k: v for k, v in vars(args).items() if not k.startswith("_")})
    meta.update(device_full=device, procs=procs, cpu_count=os.cpu_count(),
                xla_flags=os.environ.get("XLA_FLAGS", ""), argv=sys.argv[1:] if argv is None else argv)
    rows, skipped = [], []

    def write(final=False):
        if not args.out:
            return
        doc = {"meta": meta, "rows": rows, "skipped": skipped}
        if final:
            doc["markdown"] = markdown(rows, device)
        atomic_write_text(args.out, json.dumps(doc, indent=1))

    def over_budget():
        return args.time_budget_s is not None and time.perf_counter() - t_start > args.time_budget_s

    if procs <= 1:
        for agent, noise, L, E in specs:
            if over_budget():
                skipped.append([agent, noise, L, E])
                print(f"[bench_train] time budget spent: skipping {agent} {noise} L={L}", flush=True)
                continue
            c = Case(agent, noise, L, E, env, args)
            t0 = time.perf_counter()
            _compile_case(c)
            lc = time.perf_counter() - t0
            print(f"  compiled {c.name}: lower+compile {lc:.1f} s (chunk {c.compile_s['chunk']:.1f}, init "
                  f"{c.compile_s['init']:.1f}, eval {c.compile_s['eval']:.1f}; cache hits {c.cache_hit})", flush=True)
            row = c.run(args.repeats)
            row["lower_compile_s"] = lc
            rows.append(row)
            print(f"  {c.name}: {row['train_steps_per_s']:,.0f} env-steps/s ({row['train_steps_per_s_per_lane']:,.0f}/lane), "
                  f"chunk {row['t_chunk_s']:.2f} s, eval {row['t_eval_s']:.3f} s, first {row['t_first_chunk_s']:.2f} s, "
                  f"300x1M ~ {row['extrap_300x1M_s'] / 60:.1f} min", flush=True)
            write()
    else:
        import subprocess
        import tempfile
        d = Path(tempfile.mkdtemp(prefix="bench_train_"))
        base = [sys.executable, str(Path(__file__).resolve())] + (sys.argv[1:] if argv is None else list(argv))
        children = {}
        for i in range(len(specs)):
            children[i] = subprocess.Popen(base + ["--_child", str(i), "--_dir", str(d)])
        pending = set(children)
        while pending:
            for i in sorted(pending):
                if children[i].poll() is not None:
                    pending.discard(i)
                    (d / f"done_{i}").touch()
                    f = d / f"row_{i}.json"
                    if f.exists():
                        rows.append(json.loads(f.read_text()))
                        write()
                    else:
                        skipped.append(list(specs[i]) + [f"exit {children[i].returncode}"])
            if pending and over_budget():
                for i in sorted(pending):
                    children[i].kill()
                    children[i].wait()
                    skipped.append(list(specs[i]) + ["time budget"])
                    (d / f"done_{i}").touch()
                print(f"[bench_train] time budget spent: killed {sorted(pending)}", flush=True)
                pending = set()
            time.sleep(0.5)
    rows.sort(key=lambda r: (r["agent"], r["noise"] or "", r["lanes"]))
    md = markdown(rows, device)
    print(md, flush=True)
    write(final=True)
    print(f"[bench_train] done in {time.perf_counter() - t_start:.1f} s", flush=True)


if __name__ == "__main__":
    main()
