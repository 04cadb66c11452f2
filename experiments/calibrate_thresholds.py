"""Calibrate the success thresholds of the four KUKA tasks with scripted controllers (paper Sec. IV-C).

For every task: roll out the full scripted solution and every partial one on N random instances
drawn with ``lepjax.envs.success.CALIBRATION_SEED`` (a key used nowhere else), report normalised
returns (min / mean / max) and the physical success rate, and check the frozen threshold of
``lepjax.envs.success`` against the rule: best partial < threshold - MARGIN and worst full >
threshold + MARGIN (spec section 3, issue 14). Prints docs/tasks.md's Markdown table with both margins
(threshold - best partial, worst full - threshold) and exits non-zero when a margin is < MARGIN.

    python experiments/calibrate_thresholds.py --instances 200
    python experiments/calibrate_thresholds.py --instances 200 --tasks reach --save /tmp/reach.npz
    python experiments/calibrate_thresholds.py --instances 50 --tasks force --scale FORCE_SCALE=10

``--scale NAME=VALUE`` is a sensitivity probe: the reward kernel's scale NAME (one of REWARD_SCALES, in
``kuka_constants``) set to VALUE for this run. The frozen thresholds belong to the frozen scales, so
the table then judges the midpoint rule's threshold of these scores instead; nothing is changed.
"""
import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import lepjax  # noqa: E402,F401
import jax  # noqa: E402
import numpy as np  # noqa: E402

from lepjax.envs import kuka_constants as C  # noqa: E402
from lepjax.envs import make  # noqa: E402
from lepjax.envs.scripted import modes, scripted_rollouts  # noqa: E402
from lepjax.envs.success import CALIBRATION_SEED, MARGIN, THRESHOLDS, physical_success  # noqa: E402


def calibration_keys(task: str, seed: int = CALIBRATION_SEED):
    """(instance key, rollout key) of ``task``: folded from ``seed`` with the task id, so every task
    and the two uses get their own stream."""
    key = jax.random.fold_in(jax.random.PRNGKey(seed), C.TASK_IDS[task])
    return tuple(jax.random.split(key))


def calibrate(task: str, n: int, seed: int = CALIBRATION_SEED):
    """Scores of every mode on ``n`` instances: (mode names, scores (M, N), physical success (M, N),
    params, metrics dict of (M, N) arrays). Mode 0 is the full solution."""
    env = make(task)
    k_inst, k_roll = calibration_keys(task, seed)
    params = jax.vmap(env.sample_params)(jax.random.split(k_inst, n))
    names = list(modes(task))
    out = scripted_rollouts(env, params, names, k_roll)
    score = np.asarray(out["reward"].sum(-1)) / env.episode_length  # (M, N)
    ok, met = jax.vmap(jax.vmap(lambda tr, p: physical_success(task, tr, p)), in_axes=(0, None))(out, params)
    return names, score, np.asarray(ok), params, {k: np.asarray(v) for k, v in met.items()}


def suggested_threshold(score: np.ndarray) -> float:
    """The rule the frozen thresholds follow: midpoint of best partial and worst full, rounded down to 0.01."""
    return float(np.floor(50.0 * (score[1:].max() + score[0].min()) + 1e-9) / 100.0)


def margins(score: np.ndarray, thr: float):
    """(best partial, worst full, threshold - best partial, worst full - threshold) of scores (M, N)."""
    best_partial, worst_full = float(score[1:].max()), float(score[0].min())
    return best_partial, worst_full, thr - best_partial, worst_full - thr


def table_rows(task: str, names, score, phys, thr: float, margin: float = MARGIN, seconds=None):
    """Markdown rows of one task (modes, then the threshold row with both margins) and whether both
    margins are >= ``margin``."""
    rows = []
    for i, name in enumerate(names):
        rows.append(f"| {task} | {name} | {modes(task)[name][0]} | {score[i].min():.3f} | {score[i].mean():.3f} | "
                    f"{score[i].max():.3f} | {phys[i].mean():.0%} | |")
    bp, wf, m_lo, m_hi = margins(score, thr)
    ok = m_lo >= margin and m_hi >= margin
    verdict = "ok" if ok else f"MARGIN < {margin}"
    took = f" ({seconds:.0f} s)" if seconds is not None else ""
    rows.append(f"| {task} | **threshold {thr:.2f}** | best partial {bp:.3f}, worst full {wf:.3f}; midpoint rule: "
                f"{suggested_threshold(score):.2f}{took} | | | | | {m_lo:.3f} / {m_hi:.3f} {verdict} |")
    return rows, ok


HEADER = ["| task | mode | what it does | min | mean | max | physical success | margins (thr - best partial / worst full - thr) |",
          "|---|---|---|---|---|---|---|---|"]


REWARD_SCALES = ("POS_SCALE", "ORI_SCALE", "VEL_SCALE", "FORCE_SCALE")
"""The reward kernels' scales (lepjax.envs.kuka_constants) that --scale may set."""


def parse_scales(pairs) -> dict:
    """{NAME: value} of the --scale NAME=VALUE pairs; SystemExit with one line for a bad pair."""
    out = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in REWARD_SCALES:
            raise SystemExit(f"calibrate_thresholds: --scale {pair}: NAME must be one of {', '.join(REWARD_SCALES)}")
        try:
            out[name] = float(value)
        except ValueError:
            out[name] = float("nan")
        if not out[name] > 0:
            raise SystemExit(f"calibrate_thresholds: --scale {pair}: VALUE must be a number > 0 "
                             f"(the frozen {name} is {getattr(C, name)})")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--tasks", nargs="*", default=list(THRESHOLDS), choices=list(THRESHOLDS))
    ap.add_argument("--seed", type=int, default=CALIBRATION_SEED, help="default: CALIBRATION_SEED (do not change)")
    ap.add_argument("--save", help="write every score, success flag, metric and instance to this .npz")
    ap.add_argument("--scale", nargs="*", default=[], metavar="NAME=VALUE",
                    help=f"sensitivity probe: a reward scale ({', '.join(REWARD_SCALES)}) set for this run; "
                         "the margins are then those of the midpoint rule's threshold")
    args = ap.parse_args(argv)
    scales = parse_scales(args.scale)
    frozen = {name: getattr(C, name) for name in scales}
    for name, value in scales.items():
        setattr(C, name, value)  # read when the reward is traced (tasks.reward_terms) ...
    if scales:
        jax.clear_caches()  # ... so no program traced with the frozen scales may serve
    try:
        return _calibrate_all(args, scales, frozen)
    finally:
        for name, value in frozen.items():
            setattr(C, name, value)
        if scales:
            jax.clear_caches()


def _calibrate_all(args, scales: dict, frozen: dict) -> int:
    ok, saved = True, {}
    if scales:
        print("sensitivity probe: " + ", ".join(f"{k} = {v:g} (frozen {frozen[k]:g})" for k, v in scales.items())
              + "; thresholds: the midpoint rule's\n")
    print("\n".join(HEADER))
    for task in args.tasks:
        t0 = time.time()
        names, score, phys, params, met = calibrate(task, args.instances, args.seed)
        thr = suggested_threshold(score) if scales else THRESHOLDS[task]
        rows, task_ok = table_rows(task, names, score, phys, thr, seconds=time.time() - t0)
        print("\n".join(rows), flush=True)
        ok &= task_ok
        saved.update({f"{task}/score": score, f"{task}/phys": phys, f"{task}/modes": np.array(names)})
        saved.update({f"{task}/params/{f}": np.asarray(getattr(params, f)) for f in ("goal", "center", "radius", "speed", "force")})
        saved.update({f"{task}/metric/{k}": v for k, v in met.items()})
    if args.save:
        np.savez(args.save, **saved)
    print(f"\n{args.instances} instances per task, key PRNGKey(CALIBRATION_SEED={args.seed}) folded with the task id; "
          f"rule: both margins >= {MARGIN}: {'met' if ok else 'NOT MET'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
