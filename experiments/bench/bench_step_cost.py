"""What the env's own choices cost per control step, each against the alternative, in ONE process (CPU).

Each case compiles two programs (``jit(lax.scan(vmap(step)))`` over ``--steps`` control steps, B
lanes, small random actions drawn inside the program) and times them alternately (A B A B ...), so
load from other processes hits both alike; the median of ``--repeats`` calls is reported with the
ratio. Cases (issue 14; "old" = the code before it, rebuilt here as subclasses):
  refresh    force task, ``env.step``: the returned state's own forward pass (``KukaEnv.refresh`` =
             ``mjx.forward``, now) vs the kinematics-only refresh it replaced (force one substep old).
  autoreset  force task, ``AutoReset(env).step`` (a reset computed every step): the kinematics-only
             reset (now) vs make_data + full forward pass (old); both with the new refresh.
  net        force task, ``AutoReset(env).step``: the code now vs the old code (both changes).
  table      reach task, ``env.step``: the one model with the table moved out of reach (now) vs the
             arm alone without a table (the old reach model).

    python experiments/bench/bench_step_cost.py                      # every case, B = 64
    python experiments/bench/bench_step_cost.py --cases refresh --batch 64 --steps 100 --repeats 5
Measured (experiments/results/bench_step_cost_cpu.json, 2-core CPU, B = 64, 2026-12-15): time ratios
new/old refresh 1.110, autoreset 0.823, net 0.934, table 1.102.
"""
import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import lepjax  # noqa: E402,F401  (XLA flags before jax is used)
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from mujoco import mjx  # noqa: E402

from lepjax.envs import arm as A  # noqa: E402
from lepjax.envs.kuka import KukaEnv  # noqa: E402
from lepjax.envs.wrappers import AutoReset  # noqa: E402

ACTION_SCALE = 0.3  # random actions uniform in +-0.3: the arm moves, nothing saturates (ours)


class KinematicsRefresh(KukaEnv):
    """The env before the force fix: after the substeps only kinematics is recomputed."""

    def refresh(self, d):
        return mjx.kinematics(self.mjx_model, d)


class ForwardReset(KukaEnv):
    """The reset before issue 14: make_data + a full forward pass (kinematics, contacts, solver)."""

    def reset(self, key, params):
        obs, s = super().reset(key, params)
        return obs, s.replace(data=mjx.forward(self.mjx_model, s.data))


class OldEnv(ForwardReset, KinematicsRefresh):
    """Both: the env before issue 14 (apart from its separate model per task)."""


class FreeModel(KukaEnv):
    """The arm alone (``robots/kuka_lwr/lwr4p.xml``, no table, no contact pair): the old reach model."""

    def __init__(self, task):
        super().__init__(task)
        self.arm = A.ArmModel(table=False)
        self.mj_model, self.mjx_model = self.arm.mj_model, self.arm.mjx_model


def step_program(env, batch, steps, wrap=None):
    """jit(states, params, key) -> final states after ``steps`` vmapped control steps of ``wrap(env)``."""
    e = wrap(env) if wrap else env

    def run(states, params, key):
        def body(s, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (batch, e.action_size), minval=-ACTION_SCALE, maxval=ACTION_SCALE)
            _, s, _, _, _ = jax.vmap(e.step)(jax.random.split(ks, batch), s, a, params)
            return s, None

        return jax.lax.scan(body, states, jax.random.split(key, steps))[0]

    return jax.jit(run)


def start(env, batch, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    params = jax.vmap(env.sample_params)(keys)
    _, states = jax.jit(jax.vmap(env.reset))(keys, params)
    return states, params


def compare(name, a, b, batch, steps, repeats):
    """a, b: (label, program, states, params). Alternating timed calls; returns a result dict."""
    times = {a[0]: [], b[0]: []}
    for label, prog, s, p in (a, b):
        t0 = time.perf_counter()
        jax.block_until_ready(prog(s, p, jax.random.PRNGKey(1)))  # compile + one run
        print(f"  {name}/{label}: compile + first call {time.perf_counter() - t0:.1f} s", flush=True)
    for i in range(repeats):
        for label, prog, s, p in (a, b):
            t0 = time.perf_counter()
            jax.block_until_ready(prog(s, p, jax.random.PRNGKey(2 + i)))
            times[label].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    rate = {k: batch * steps / v for k, v in med.items()}
    out = {"case": name, "batch": batch, "steps": steps, "median_s": med, "ctrl_steps_per_s": rate,
           "ratio_s": med[b[0]] / med[a[0]], "times_s": times}
    print(f"{name}: {a[0]} {rate[a[0]]:,.0f} ctrl steps/s, {b[0]} {rate[b[0]]:,.0f} ctrl steps/s; "
          f"time {b[0]}/{a[0]} = {out['ratio_s']:.3f}", flush=True)
    return out


def case_refresh(args):
    old, new = KinematicsRefresh("force"), KukaEnv("force")
    s, p = start(new, args.batch)
    return compare("refresh", ("kinematics (old)", step_program(old, args.batch, args.steps), s, p),
                   ("forward (new)", step_program(new, args.batch, args.steps), s, p),
                   args.batch, args.steps, args.repeats)


def case_autoreset(args):
    old, new = ForwardReset("force"), KukaEnv("force")
    s, p = start(new, args.batch)
    return compare("autoreset", ("forward reset (old)", step_program(old, args.batch, args.steps, AutoReset), s, p),
                   ("kinematics reset (new)", step_program(new, args.batch, args.steps, AutoReset), s, p),
                   args.batch, args.steps, args.repeats)


def case_net(args):
    old, new = OldEnv("force"), KukaEnv("force")
    s, p = start(new, args.batch)
    return compare("net", ("old code", step_program(old, args.batch, args.steps, AutoReset), s, p),
                   ("new code", step_program(new, args.batch, args.steps, AutoReset), s, p),
                   args.batch, args.steps, args.repeats)


def case_table(args):
    old, new = FreeModel("reach"), KukaEnv("reach")
    s_old, p = start(old, args.batch)
    s_new, _ = start(new, args.batch)
    return compare("table", ("arm alone (old)", step_program(old, args.batch, args.steps), s_old, p),
                   ("far table (new)", step_program(new, args.batch, args.steps), s_new, p),
                   args.batch, args.steps, args.repeats)


CASES = {"refresh": case_refresh, "autoreset": case_autoreset, "net": case_net, "table": case_table}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args(argv)
    results = [CASES[c](args) for c in args.cases]
    if args.out:
        Path(args.out).write_text(json.dumps({"device": str(jax.devices()[0]), "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
