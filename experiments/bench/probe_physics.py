"""Where does an env control step spend its time? Physics variants of the KUKA env, timed in one process.

Each variant is the lepjax env with one physics setting changed; every (variant, task, B) is one
jitted program from ``bench_env.env_program`` (random actions drawn inside the program, no host
transfer), timed as the median of ``--repeats`` calls of about ``--target-s`` each; its compiled
kernels are counted per while-loop body (``profile_iteration.kernel_counts``: the control step, its
physics steps, ...).

Variants (joined with '+', e.g. ``owngrav+it4``), all relative to the shipped model:
  base        the env as shipped (Newton with the MJCF's iterations, gravity compensation inside
              MuJoCo: gravcomp through the actuators, clamped at the torque limits; MJX's small
              Cholesky factors written out, ``lepjax.envs.small_cholesky``).
  owngrav     gravity compensation as lepjax did it up to commit 201960f: no gravcomp in the model,
              our own g(q) (``arm.gravity_torque``) after an extra ``mjx.kinematics`` pass per
              physics step, torque clipped by us. Same physics to float rounding.
  itN         solver iterations = N (N > 1 wraps MJX's Newton solver in a ``while_loop``).
  lsN         line-search iterations = N.
  cusolver    MJX's own dense Cholesky factor / solve (``KukaEnv(cholesky="mjx")``: cuSOLVER calls on
              a GPU), as shipped up to session 37: the same physics to float rounding.

XLA flags (e.g. CUDA-graph command buffers) are process-wide: run the script once per flag set.

    python experiments/bench/probe_physics.py --variants base it4 owngrav+it4 --tasks force:contact --batches 32 4096
"""
import argparse
import json
import os
import platform
import sys
import time

import bench_env as B  # noqa: E402  (its sibling script; imports lepjax, which sets XLA_FLAGS)
import profile_iteration as PI  # noqa: E402  (sibling: kernel counts of a compiled program)
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from lepjax.envs import arm as A  # noqa: E402
from lepjax.envs.kuka import KukaEnv  # noqa: E402


class VariantEnv(KukaEnv):
    """A KukaEnv whose MuJoCo model / physics step differ in the settings named by ``variant``."""

    def __init__(self, task: str, variant: str):
        parts = variant.split("+")
        super().__init__(task, cholesky="mjx" if "cusolver" in parts else "unrolled")
        self.variant = variant
        self.owngrav = "owngrav" in parts
        spec = mujoco.MjSpec.from_file(str(A.TABLE_XML))  # the scene every task's env uses (arm.py)
        if self.owngrav:  # ngravcomp is fixed at compile time: change the spec, not the model
            for body in spec.bodies:
                body.gravcomp = 0.0
            for joint in spec.joints:
                joint.actgravcomp = False
        m = spec.compile()
        for part in parts:
            if part in ("base", "owngrav", "cusolver"):
                continue
            if part.startswith("it"):
                m.opt.iterations = int(part[2:])
            elif part.startswith("ls"):
                m.opt.ls_iterations = int(part[2:])
            else:
                raise ValueError(f"unknown variant part {part!r} in {variant!r}")
        self.mj_model = m
        self.mjx_model = mjx.put_model(m)
        self.arm.mj_model, self.arm.mjx_model = m, self.mjx_model

    def physics_step(self, d, action):
        if not self.owngrav:
            return super().physics_step(d, action)
        d = mjx.kinematics(self.mjx_model, d)
        tau = jnp.clip(self._scale * action + A.gravity_torque(self.arm, d), -self._limits, self._limits)
        return mjx.step(self.mjx_model, d.replace(ctrl=tau))


def time_program(env, batch, start, args):
    host = B.init_states(env, batch, start)  # contact_qpos works with or without the model's gravcomp
    states, params = jax.device_put(host)
    prog = B.env_program(env, batch, args.chunk)
    key = jax.random.PRNGKey(1)
    t0 = time.perf_counter()
    compiled = prog.lower(states, params, key, 1).compile()
    compile_s = time.perf_counter() - t0
    kernels = [body["kernels"] for body in PI.kernel_counts(compiled)["loop_bodies"]]
    jax.block_until_ready(compiled(states, params, key, 1))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(states, params, key, 2))
    per_chunk = max((time.perf_counter() - t0) / 2, 1e-6)
    n = int(np.clip(args.target_s / per_chunk, 1, args.max_chunks))
    t, times, out = B._time_calls(lambda n_chunks, _: compiled(states, params, key, n_chunks), n, args.repeats)
    steps = n * args.chunk
    return {
        "variant": env.variant, "task": env.task, "start": start, "batch": batch,
        "ctrl_steps_per_s": batch * steps / t, "ms_per_ctrl_step": 1e3 * t / steps,
        "compile_s": compile_s, "kernels_per_loop_body": kernels, "timed_steps": steps, "times_s": times,
        "contact_frac": float(out[2]) / (batch * steps) if start == "contact" else 0.0,
        "reward_mean": float(out[1]) / (batch * steps),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", nargs="+", default=["base", "it4", "owngrav+it4"])
    ap.add_argument("--tasks", nargs="+", default=["force:contact", "reach"])
    ap.add_argument("--batches", type=int, nargs="+", default=[32, 4096])
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument("--target-s", type=float, default=1.0)
    ap.add_argument("--max-chunks", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tag", default="", help="label stored with the rows (e.g. the XLA flag set)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    meta = {"device": str(jax.devices()[0]), "jax": jax.__version__, "host": platform.node(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""), "tag": args.tag, "argv": sys.argv[1:],
            "commit": B._git_commit()}
    rows = []
    for spec in args.tasks:
        task, _, start = spec.partition(":")
        for variant in args.variants:
            env = VariantEnv(task, variant)
            for batch in args.batches:
                r = time_program(env, batch, start or "home", args)
                r["tag"] = args.tag
                rows.append(r)
                print(f"{args.tag:>8} {variant:>14} {spec:>14} B={batch:<6} {r['ctrl_steps_per_s']:>12,.0f} ctrl/s "
                      f"{r['ms_per_ctrl_step']:8.3f} ms/step  compile {r['compile_s']:.1f} s  "
                      f"contact {r['contact_frac']:.2f}  kernels per loop body {r['kernels_per_loop_body'][:4]}",
                      flush=True)
                if args.out:
                    tmp = args.out + ".tmp"
                    with open(tmp, "w") as f:
                        json.dump({"meta": meta, "rows": rows}, f, indent=1)
                    os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
