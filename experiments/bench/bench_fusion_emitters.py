"""XLA:CPU fusion emitters: lepjax's default (``--xla_cpu_use_fusion_emitters=false``) against =true.

Reach, B = 64, the env program of ``bench_env.py`` (its ``Job``), each flag in its own subprocess with
a fresh compilation cache, so compile times are real. A child writes its partial result after every
stage (init, lower, compile, first chunk), so a child the timeout cuts still says how far it got.
Why lepjax sets the flag: docs/design-notes.md "XLA:CPU fusion emitters".

    python experiments/bench/bench_fusion_emitters.py --out fusion.json
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_env import Job, init_states, make  # noqa: E402

import jax  # noqa: E402

FLAG = "--xla_cpu_use_fusion_emitters"
TASK, BATCH = "reach", 64


def child(args):
    """One flag setting (this process's XLA_FLAGS), stage by stage into ``args.child_out``."""
    env = make(TASK)
    r = {"xla_flags": os.environ.get("XLA_FLAGS", ""), "batch": BATCH}
    out = Path(args.child_out)

    def stage(name, t0):
        r[name] = time.perf_counter() - t0
        out.write_text(json.dumps(r))
        print(f"  [{r['xla_flags']}] {name}: {r[name]:.1f} s", flush=True)

    t0 = time.perf_counter()
    job = Job(env, TASK, "home", BATCH, "env", init_states(env, BATCH, "home"), args)
    stage("init_s", t0)
    t0 = time.perf_counter()
    job.lower()
    stage("lower_s", t0)
    t0 = time.perf_counter()
    job.compile()
    stage("compile_s", t0)
    t0 = time.perf_counter()
    jax.block_until_ready(job.call(1, 0))
    stage("first_chunk_s", t0)
    r["first_chunk_ctrl_sps"] = BATCH * args.chunk / r["first_chunk_s"]
    if r["first_chunk_s"] < 10.0:  # fast enough to time properly
        r.update(job.run())
    else:
        r["ctrl_sps"] = r["first_chunk_ctrl_sps"]
        r["timed_from"] = "first chunk only (slow)"
    out.write_text(json.dumps(r))


def experiment(args):
    """Both settings, one subprocess each; returns their results and the speed / compile ratios."""
    res = {}
    for label, flag in (("default_false", None), ("emitters_true", f"{FLAG}=true")):
        env = dict(os.environ)
        flags = " ".join(f for f in env.get("XLA_FLAGS", "").split() if FLAG not in f)
        env["XLA_FLAGS"] = (flags + " " + flag).strip() if flag else flags
        with tempfile.TemporaryDirectory() as tmp:
            env["LEPJAX_CACHE_DIR"] = tmp  # fresh cache: real compile times
            outf = Path(tmp) / "r.json"
            cmd = [sys.executable, __file__, "--_child", str(outf), "--steps", str(args.steps),
                   "--chunk", str(args.chunk), "--repeats", str(args.repeats), "--target-s", str(args.target_s)]
            t0 = time.perf_counter()
            try:
                subprocess.run(cmd, env=env, check=True, timeout=args.timeout)
            except subprocess.TimeoutExpired:
                print(f"  {label}: timed out after {args.timeout:.0f} s", flush=True)
            r = json.loads(outf.read_text()) if outf.exists() else {"xla_flags": env["XLA_FLAGS"]}
            r["wall_s"] = time.perf_counter() - t0
        if "ctrl_sps" not in r:
            r["timed_out_s"] = args.timeout
        else:
            print(f"  {label}: {r['ctrl_sps']:.0f} ctrl steps/s, compile {r['compile_s']:.1f} s "
                  f"(XLA_FLAGS={r['xla_flags']!r})", flush=True)
        res[label] = r
    f, t = res["default_false"], res["emitters_true"]
    if "ctrl_sps" in f and "ctrl_sps" in t:
        res["speed_ratio_false_over_true"] = f["ctrl_sps"] / t["ctrl_sps"]
        res["compile_ratio_true_over_false"] = t["compile_s"] / f["compile_s"]
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=50, help="max control steps per timed rollout")
    ap.add_argument("--chunk", type=int, default=10, help="control steps per inner lax.scan")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--target-s", type=float, default=0.5, help="aim for this wall time per timed rollout")
    ap.add_argument("--timeout", type=float, default=280.0, help="seconds per child before it is cut")
    ap.add_argument("--out", default=None, help="JSON file")
    ap.add_argument("--_child", dest="child_out", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.min_steps, args.baseline_gravity = args.chunk, "model"  # what Job.run and Job read
    if args.child_out:
        return child(args)
    if args.out and not os.access(Path(args.out).resolve().parent, os.W_OK):
        raise SystemExit(f"--out {args.out}: its folder is not writable; choose another path")
    if jax.default_backend() != "cpu":
        raise SystemExit(f"{FLAG} is an XLA:CPU flag; this process's backend is {jax.default_backend()}")
    print(f"fusion emitters ({TASK}, B={BATCH}):", flush=True)
    res = experiment(args)
    if args.out:
        tmp = Path(args.out + ".tmp")
        tmp.write_text(json.dumps(res, indent=1))
        os.replace(tmp, args.out)
    if "speed_ratio_false_over_true" in res:
        f, t = res["default_false"], res["emitters_true"]
        print(f"\nfalse {f['ctrl_sps']:.0f} vs true {t['ctrl_sps']:.0f} ctrl steps/s "
              f"(x{res['speed_ratio_false_over_true']:.1f}); compile false {f['compile_s']:.1f} s vs true "
              f"{t['compile_s']:.1f} s")


if __name__ == "__main__":
    main()
