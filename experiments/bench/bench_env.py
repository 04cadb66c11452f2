"""Environment stepping throughput: lepjax KUKA envs (MJX) against bare MJX and plain MuJoCo C.

For every task and batch size B it builds ONE jitted program that rolls B environments forward with
random actions in [-1, 1] drawn inside the program (no host transfer): an outer ``fori_loop`` over
chunks of ``--chunk`` control steps, each chunk a ``lax.scan`` of ``vmap(env.step)``. The outer trip
count is a runtime argument, so one compiled program serves the calibration call and the timed calls.

Lines per (task, B):
  env   lepjax ``env.step`` (5 physics steps + reward + one kinematics refresh each).
  bare  ``lax.scan(vmap(mjx.step))`` on the same model with random policy torques in ctrl: no reward,
        no kinematics refresh. env/bare = overhead of our env layer.
  C     plain MuJoCo (``mujoco.rollout``, one thread per core, persistent pool), open-loop random
        policy torques. MJX/C compares env against it.
  The model does the gravity compensation itself (gravcomp through the actuators), so bare and C
  see the same gravity-compensated arm as env (``--baseline-gravity model``, the default).
  ``--baseline-gravity zero`` switches gravity off instead (how the lines were run before the model
  had gravcomp, commits up to 201960f). TASK:contact (tasks with the table) starts every env with
  the tip resting on the table instead of 0.17 m above it.
Reported: control steps/s = B * steps / time (median of ``--repeats``), physics steps/s (x5), compile s
(``jit(...).lower().compile()`` wall time; a persistent-cache hit is flagged, its time is a load).

The XLA:CPU fusion-emitter check (reach, B = 64, =true against lepjax's =false) is
``bench_fusion_emitters.py`` beside this file.

    python experiments/bench/bench_env.py                                   # CPU, B = 1 .. 1024
    python experiments/bench/bench_env.py --full --out bench_gpu.json       # B = 1 .. 65536
    python experiments/bench/bench_env.py --render a.json b.json            # tables of saved results
The GPU command (compiles in threads, largest batches first, time budgets) is in BENCHMARKS.md.
"""
import argparse
import datetime
import json
import os
import platform
import statistics
from concurrent.futures import ThreadPoolExecutor
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
os.environ.setdefault("LEPJAX_CACHE_DIR", str(REPO / ".jax_cache"))

import lepjax  # noqa: E402,F401  (sets XLA_FLAGS before jax is used)


import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout as mj_rollout  # noqa: E402

from lepjax.envs import kuka_constants as C  # noqa: E402
from lepjax._config import CACHE_EVENTS  # noqa: E402
from lepjax.envs import make  # noqa: E402
from lepjax.experiments.bench import (  # noqa: E402
    bare_program, baseline_models, contact_qpos, env_program, init_states,
)

DEFAULT_BATCHES = [1, 4, 16, 64, 256, 1024]
FULL_BATCHES = [1, 4, 16, 64, 256, 1024, 4096, 16384, 65536]
SUB = C.CONTROL_SUBSTEPS

_EVENTS = CACHE_EVENTS  # persistent-cache hits / misses, counted by lepjax._config


def _time_calls(call, n_chunks, repeats):
    """Median wall time of ``repeats`` calls ``call(n_chunks, i)`` (each blocked until ready)."""
    times, out = [], None
    for i in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(call(n_chunks, i))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def _calibrate(call, chunk, args):
    """Pick the number of chunks: warm up with one chunk, then aim at ``--target-s`` per call."""
    jax.block_until_ready(call(1, 0))  # first run: allocation etc.
    t0 = time.perf_counter()
    jax.block_until_ready(call(1, 1))
    per_chunk = max(time.perf_counter() - t0, 1e-6)
    lo = max(1, args.min_steps // chunk)
    hi = max(lo, args.steps // chunk)
    return int(np.clip(round(args.target_s / per_chunk), lo, hi)), per_chunk


# -- the programs: lepjax.experiments.bench (env_program, bare_program, baseline_models, init_states) --


def _take(tree, batch):
    return jax.device_put(jax.tree.map(lambda x: x[:batch], tree))


class Job:
    """One (task, start, B, kind) program: lowered, compiled, then timed."""

    def __init__(self, env, spec, start, batch, kind, host_init, args):
        self.env, self.spec, self.start, self.batch, self.kind, self.args = env, spec, start, batch, kind, args
        states, params = _take(host_init, batch)
        chunk = args.chunk
        if kind == "env":
            self.fn = env_program(env, batch, chunk)
            self.key = jax.random.PRNGKey(1)
            self.inputs = (states, params)
        else:
            self.fn = bare_program(env, batch, chunk, args.baseline_gravity)
            self.key = jax.random.PRNGKey(2)
            self.inputs = (states.data,)
        self.compiled = None

    def lower(self):
        t0 = time.perf_counter()
        self.lowered = self.fn.lower(*self.inputs, self.key, jnp.int32(1))
        self.lower_s = time.perf_counter() - t0

    def compile(self):
        hits = _EVENTS["hits"]
        t0 = time.perf_counter()
        self.compiled = self.lowered.compile()
        self.compile_s = time.perf_counter() - t0
        self.cache_hit = _EVENTS["hits"] > hits  # approximate when compiling concurrently
        self.lowered = None
        return self

    def call(self, n, i):
        return self.compiled(*self.inputs, jax.random.fold_in(self.key, i), jnp.int32(n))

    def run(self):
        args = self.args
        n_chunks, _ = _calibrate(self.call, args.chunk, args)
        med, times, out = _time_calls(self.call, n_chunks, args.repeats)
        steps = n_chunks * args.chunk
        total = self.batch * steps
        r = {"ctrl_steps": steps, "lower_s": self.lower_s, "compile_s": self.compile_s,
             "cache_hit": self.cache_hit, "times_s": times, "ctrl_sps": total / med, "phys_sps": total * SUB / med}
        if self.kind == "env":
            qpos = out[0].data.qpos
            r.update(contact_frac=float(out[2]) / total, mean_reward=float(out[1]) / total)
        else:
            qpos = out.qpos
        r["nonfinite_state"] = bool(~np.all(np.isfinite(np.asarray(qpos))))
        self.compiled = None  # free the executable
        return r


def bench_env(env, batch, args, start="home"):
    job = Job(env, env.task, start, batch, "env", init_states(env, batch, start), args)
    job.lower()
    job.compile()
    return job.run()


def bench_c(env, batch, args, nthread, start="home"):
    """mujoco.rollout, open-loop random torques, one MjData per thread, persistent thread pool."""
    m = baseline_models(env, args.baseline_gravity)[0]
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    rng = np.random.default_rng(0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d0 = mujoco.MjData(m)
    nstate = mujoco.mj_stateSize(m, spec)
    nx = min(batch, 1024)  # distinct start states, tiled to the batch
    x0 = np.empty((nx, nstate))
    qc = contact_qpos(env) if start == "contact" else None
    for b in range(nx):
        mujoco.mj_resetData(m, d0)
        d0.qpos[:] = qc if qc is not None else C.HOME_QPOS + rng.uniform(-C.START_NOISE, C.START_NOISE, C.N_JOINTS)
        mujoco.mj_forward(m, d0)
        mujoco.mj_getState(m, d0, x0[b], spec)
    x0 = np.ascontiguousarray(np.tile(x0, (-(-batch // nx), 1))[:batch])
    cap = max(SUB, args.c_max_elems // batch)  # state output: batch x nstep x nstate doubles

    def make_call(nstep):
        ctrl = C.ACTION_TORQUE_SCALE * rng.uniform(-1, 1, (batch, nstep, m.nu))
        state = np.empty((batch, nstep, nstate))
        sens = np.empty((batch, nstep, m.nsensordata)) if m.nsensordata else None

        def call():
            mj_rollout.rollout(m, datas, x0, ctrl, nstep=nstep, state=state, sensordata=sens,
                               persistent_pool=True)
            return state
        return call

    nstep = min(cap, 100)
    probe = make_call(nstep)
    probe()  # warm-up (pool start)
    t0 = time.perf_counter()
    probe()
    per_step = (time.perf_counter() - t0) / nstep
    nstep = int(np.clip(round(args.target_s / max(per_step, 1e-9)), SUB, cap))
    call = make_call(nstep)
    call()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        state = call()
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    phys = batch * nstep / med
    return {"phys_steps": nstep, "nthread": nthread, "times_s": times, "phys_sps": phys,
            "ctrl_sps": phys / SUB, "nonfinite_state": bool(~np.all(np.isfinite(state)))}


# -- report ---------------------------------------------------------------------------------------------
def _git_commit():
    from lepjax.io import git_commit  # noqa: PLC0415

    return os.environ.get("BENCH_GIT_COMMIT") or git_commit()


def _fmt(x, nd=0):
    if x is None:
        return "-"
    if isinstance(x, float) and x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if isinstance(x, float) and x >= 1e4:
        return f"{x / 1e3:.1f} k"
    return f"{x:.{nd}f}"


def markdown(results):
    lines = ["| task | B | env ctrl steps/s | env phys steps/s | env compile s | bare phys steps/s | "
             "bare compile s | env/bare | C phys steps/s | C ctrl steps/s | MJX env/C | contact frac |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        e, b, c = r.get("env"), r.get("bare"), r.get("c")
        eb = e["phys_sps"] / b["phys_sps"] if e and b else None
        ec = e["ctrl_sps"] / c["ctrl_sps"] if e and c else None
        lines.append(
            f"| {r['task']} | {r['batch']} | {_fmt(e and e['ctrl_sps'])} | {_fmt(e and e['phys_sps'])} | "
            f"{_fmt(e and e['compile_s'], 1)}{'*' if e and e['cache_hit'] else ''} | {_fmt(b and b['phys_sps'])} | "
            f"{_fmt(b and b['compile_s'], 1)}{'*' if b and b['cache_hit'] else ''} | {_fmt(eb, 2)} | "
            f"{_fmt(c and c['phys_sps'])} | {_fmt(c and c['ctrl_sps'])} | {_fmt(ec, 3)} | "
            f"{_fmt(e and e['contact_frac'], 2)} |")
    return "\n".join(lines)


def render(files):
    for f in files:
        d = json.loads(Path(f).read_text())
        m = d["meta"]
        print(f"{f}: {m['device_kind']} ({m['backend']}), jax {m['jax']}, mujoco {m['mujoco']}, "
              f"{m['cpu_count']} CPUs, C baseline {m['c_nthread']} threads, {m['date']}")
        order = {}
        for r in d["results"]:
            order.setdefault(r["task"], len(order))
        print(markdown(sorted(d["results"], key=lambda r: (order[r["task"]], r["batch"]))))
        print()


def parse_spec(spec):
    task, _, start = spec.partition(":")
    start = start or "home"
    if start not in ("home", "contact"):
        raise SystemExit(f"bad task spec {spec!r}: use TASK or TASK:contact")
    if start == "contact" and task not in C.TABLE_TASKS:
        raise SystemExit(f"{spec!r}: a contact start needs a task with the table {C.TABLE_TASKS}")
    return task, start


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=None)
    ap.add_argument("--full", action="store_true", help="B = " + " ".join(map(str, FULL_BATCHES)))
    ap.add_argument("--tasks", nargs="+", default=["reach", "force"],
                    help="reach = no table, force = table; TASK:contact starts with the tip resting on the table")
    ap.add_argument("--contact-batches", type=int, nargs="+", default=None,
                    help="batches for TASK:contact specs (default: --batches)")
    ap.add_argument("--steps", type=int, default=200, help="max control steps per timed rollout")
    ap.add_argument("--min-steps", type=int, default=20, help="min control steps per timed rollout")
    ap.add_argument("--target-s", type=float, default=0.5,
                    help="aim for this wall time per timed rollout (between --min-steps and --steps)")
    ap.add_argument("--chunk", type=int, default=10, help="control steps per inner lax.scan")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bare-batches", type=int, nargs="*", default=None,
                    help="batches for the bare-MJX line (default: all; empty: none)")
    ap.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                    help="plain MuJoCo C line (mujoco.rollout)")
    ap.add_argument("--baseline-gravity", choices=["model", "zero"], default="model",
                    help="bare-MJX and C lines: the env's model (gravity compensated by its gravcomp)"
                         " or zero gravity")
    ap.add_argument("--c-max-elems", type=int, default=4_000_000, help="cap on B x physics steps per C call")
    ap.add_argument("--nthread", type=int, default=os.cpu_count(), help="C baseline threads")
    ap.add_argument("--compile-workers", type=int, default=1,
                    help=">1: compile all programs up front, the first alone, the rest in this many threads")
    ap.add_argument("--compile-budget-s", type=float, default=None,
                    help="with --compile-workers > 1: start no compile after this many seconds of compiling")
    ap.add_argument("--largest-first", action="store_true",
                    help="compile and run the largest batches first (a time budget then cuts the small ones)")
    ap.add_argument("--time-budget-s", type=float, default=None,
                    help="skip the remaining runs once this much wall time has passed")
    ap.add_argument("--out", type=str, default=None, help="JSON file")
    ap.add_argument("--render", nargs="+", default=None, metavar="JSON",
                    help="print the Markdown tables of saved result files and exit")
    args = ap.parse_args(argv)

    if args.render:
        return render(args.render)

    batches = args.batches or (FULL_BATCHES if args.full else DEFAULT_BATCHES)
    bare_batches = batches if args.bare_batches is None else args.bare_batches
    specs = [(spec, *parse_spec(spec)) for spec in args.tasks]
    dev = jax.devices()[0]
    env0 = make(specs[0][1])
    meta = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git_commit": _git_commit(), "python": platform.python_version(), "jax": jax.__version__,
        "jaxlib": None, "mujoco": mujoco.__version__, "mjx_impl": type(env0.mjx_model.opt._impl).__name__,
        "backend": jax.default_backend(), "device_kind": dev.device_kind, "n_devices": jax.device_count(),
        "cpu_count": os.cpu_count(), "c_nthread": args.nthread, "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "cache_dir": os.environ.get("LEPJAX_CACHE_DIR"), "argv": sys.argv[1:],
        "compile_workers": args.compile_workers, "baseline_gravity": args.baseline_gravity,
        "solver": {"iterations": int(env0.mj_model.opt.iterations),
                   "ls_iterations": int(env0.mj_model.opt.ls_iterations)},
    }
    try:
        import jaxlib
        meta["jaxlib"] = jaxlib.__version__
    except Exception:
        pass
    try:
        from importlib.metadata import version
        meta["mujoco_mjx"] = version("mujoco-mjx")
    except Exception:
        pass
    print(json.dumps(meta), flush=True)
    t_start = time.perf_counter()
    results = []

    def save():
        if args.out:
            payload = {"meta": meta, "results": results}
            payload["meta"]["wall_s"] = time.perf_counter() - t_start
            Path(args.out).write_text(json.dumps(payload, indent=1))

    # initial states: once per spec at its largest batch, kept on the host, sliced per batch
    cells = []  # (spec, task, start, batch)
    for spec, task, start in specs:
        bs = args.contact_batches if (start == "contact" and args.contact_batches) else batches
        cells += [(spec, task, start, b) for b in bs]
    if args.largest_first:  # stable: tasks stay in the given order within a batch size
        cells.sort(key=lambda c: -c[3])
    host_init = {}
    for spec, task, start in specs:
        bmax = max(c[3] for c in cells if c[0] == spec)
        t0 = time.perf_counter()
        host_init[spec] = init_states(make(task), bmax, start)
        print(f"init {spec}: B={bmax} in {time.perf_counter() - t0:.1f} s", flush=True)

    def make_jobs(cell):
        spec, task, start, b = cell
        kinds = ["env"] + (["bare"] if b in bare_batches else [])
        return [Job(make(task), spec, start, b, k, host_init[spec], args) for k in kinds]

    pending = {}
    if args.compile_workers > 1:  # lower everything (Python, serial), then compile in threads
        t0 = time.perf_counter()
        all_jobs = []
        for cell in cells:
            pending[cell] = make_jobs(cell)
            for j in pending[cell]:
                j.lower()
                all_jobs.append(j)
        t1 = time.perf_counter()
        print(f"lowered {len(all_jobs)} programs in {t1 - t0:.0f} s", flush=True)
        all_jobs[0].compile()
        print(f"compiled {all_jobs[0].spec} B={all_jobs[0].batch} {all_jobs[0].kind} alone in "
              f"{all_jobs[0].compile_s:.1f} s", flush=True)

        def compile_in_budget(j):
            if args.compile_budget_s and time.perf_counter() - t1 > args.compile_budget_s:
                return None  # left uncompiled: its cell is skipped (or runs without it)
            return j.compile()

        with ThreadPoolExecutor(args.compile_workers) as pool:
            done = list(pool.map(compile_in_budget, all_jobs[1:]))
        meta["lower_all_s"], meta["compile_all_s"] = t1 - t0, time.perf_counter() - t1
        meta["n_programs"], meta["n_uncompiled"] = len(all_jobs), sum(d is None for d in done)
        print(f"compiled {len(all_jobs) - meta['n_uncompiled']} of {len(all_jobs)} programs in "
              f"{meta['compile_all_s']:.0f} s ({args.compile_workers} threads after the first)", flush=True)

    for cell in cells:
        spec, task, start, batch = cell
        if args.time_budget_s and time.perf_counter() - t_start > args.time_budget_s:
            print(f"time budget spent: skip {spec} B={batch}", flush=True)
            pending.pop(cell, None)
            continue
        env = make(task)
        r = {"task": spec, "batch": batch, "start": start}
        t0 = time.perf_counter()
        if cell in pending:  # compiled up front; skip what the compile budget left out
            jobs = [j for j in pending.pop(cell) if j.compiled is not None]
            if not jobs or jobs[0].kind != "env":
                print(f"not compiled in budget: skip {spec} B={batch}", flush=True)
                continue
        else:
            jobs = make_jobs(cell)
        for job in jobs:
            if job.compiled is None:
                job.lower()
                job.compile()
            r[job.kind] = job.run()
        e = r["env"]
        print(f"{spec} B={batch} env: {e['ctrl_sps']:.0f} ctrl/s ({e['phys_sps']:.0f} phys/s), "
              f"{e['ctrl_steps']} steps, lower {e['lower_s']:.1f}s compile {e['compile_s']:.1f}s"
              f"{' (cache)' if e['cache_hit'] else ''}, contact {e['contact_frac']:.2f}", flush=True)
        if "bare" in r:
            b = r["bare"]
            print(f"{spec} B={batch} bare: {b['phys_sps']:.0f} phys/s, compile {b['compile_s']:.1f}s, "
                  f"env/bare {e['phys_sps'] / b['phys_sps']:.2f}", flush=True)
        if args.baseline:
            r["c"] = bench_c(env, batch, args, args.nthread, start)
            c = r["c"]
            print(f"{spec} B={batch} C: {c['phys_sps']:.0f} phys/s ({c['nthread']} threads, {c['phys_steps']} "
                  f"steps), MJX/C {e['ctrl_sps'] / c['ctrl_sps']:.3f}", flush=True)
        r["wall_s"] = time.perf_counter() - t0
        results.append(r)
        save()
        del jobs
    if args.baseline:
        mj_rollout.shutdown_persistent_pool()

    save()
    print()
    print(f"device: {meta['device_kind']} ({meta['backend']}), jax {meta['jax']}, mujoco {meta['mujoco']}, "
          f"{meta['cpu_count']} CPUs; C baseline {args.nthread} threads")
    order = {spec: i for i, (spec, _, _) in enumerate(specs)}
    print(markdown(sorted(results, key=lambda r: (order[r["task"]], r["batch"]))))
    print(f"total wall {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
