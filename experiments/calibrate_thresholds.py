"""Calibrate the success thresholds of the four KUKA tasks with scripted controllers (paper Sec. IV-C).

For every task: roll out the full scripted solution and every partial one on N random instances,
report normalised returns (min / mean / max) and the physical success rate, and check that the
frozen threshold of ``lepjax.envs.success`` lies strictly between the best partial and worst full
score. Prints a Markdown table (the README's) and exits non-zero if a threshold does not separate.

    python experiments/calibrate_thresholds.py --instances 32
"""
import argparse
import sys
import time

import lepjax  # noqa: F401
import jax
import numpy as np

from lepjax.envs import make
from lepjax.envs.scripted import modes, scripted_rollouts
from lepjax.envs.success import THRESHOLDS, physical_success


def calibrate(task, n, seed=0):
    env = make(task)
    params = jax.vmap(env.sample_params)(jax.random.split(jax.random.PRNGKey(seed), n))
    names = list(modes(task))
    out = scripted_rollouts(env, params, names, jax.random.PRNGKey(seed + 1))
    score = np.asarray(out["reward"].sum(-1)) / env.episode_length  # (M, N)
    phys = jax.vmap(jax.vmap(lambda tr, p: physical_success(task, tr, p)[0]), in_axes=(0, None))(out, params)
    return names, score, np.asarray(phys)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--instances", type=int, default=32)
    ap.add_argument("--tasks", nargs="*", default=list(THRESHOLDS))
    args = ap.parse_args(argv)
    ok = True
    print("| task | mode | what it does | min | mean | max | physical success |")
    print("|---|---|---|---|---|---|---|")
    for task in args.tasks:
        t0 = time.time()
        names, score, phys = calibrate(task, args.instances)
        for i, name in enumerate(names):
            desc = modes(task)[name][0]
            print(f"| {task} | {name} | {desc} | {score[i].min():.3f} | {score[i].mean():.3f} | "
                  f"{score[i].max():.3f} | {phys[i].mean():.0%} |")
        worst_full, best_partial = score[0].min(), score[1:].max()
        sep = best_partial < THRESHOLDS[task] < worst_full
        ok &= bool(sep)
        print(f"| {task} | **threshold** | best partial {best_partial:.3f} < {THRESHOLDS[task]:.3f} < worst full "
              f"{worst_full:.3f}: {'separates' if sep else 'DOES NOT SEPARATE'} | | | | ({time.time() - t0:.0f} s) |",
              flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
