"""The LEP unit's fit, one program per h (before) against every h as a lane of one program (now), in ONE
process (CPU or GPU).

An LEP unit trains one LEP per window length h (paper preset: h = 10, 25, 50, 100; 20 000 Adam steps of
64 windows each, 128 LSTM units). ``lep.train_lep`` per h, one after another, against
``lep.train_leps`` of all of them at once (shorter windows cut as long as the longest and masked), on
synthetic trajectories of the KUKA sizes (17-dim states, 7-dim actions). The process starts with a
fresh persistent compilation cache and the modes share no program, so each mode's wall time includes
its compilations, as a unit's does; the steady rate is the seconds per Adam step of the chunks after
the first. Prints one JSON row per mode and the ratio together / one by one.

    python experiments/bench/bench_lep_fit.py                      # paper sizes, 1 000 steps
    python experiments/bench/bench_lep_fit.py --steps 2000 --json /tmp/lep_fit.json
On a GPU the steps are latency-bound (H200, paper lep1, one program per h: 38 / 30 / 46 / 84 s for
h = 10 / 25 / 50 / 100 at 20 000 steps), so all h at once should take about the longest h's time; on a
CPU the masked steps of the shorter windows are paid in full (4 x 100 window steps against 185).
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OBS, ACT, TRAJ_STEPS = 17, 7, 200  # the KUKA env's observation and action sizes; trajectory steps (ours)


def data(seed: int, n: int):
    """Smooth random trajectories (a random walk of states, actions a noisy function of the last two)."""
    from lepjax import lep

    rng = np.random.default_rng(seed)
    s = np.cumsum(0.1 * rng.normal(size=(n, TRAJ_STEPS + 1, OBS)), axis=1)
    a = np.tanh(s[:, 1:, :ACT] - s[:, :-1, :ACT] + 0.05 * rng.normal(size=(n, TRAJ_STEPS, ACT)))
    return lep.TrajectoryDataset(s[:, 1:], a, None, {"sources": [{"source": "synthetic"}]})


def fit(mode: str, hs, args) -> dict:
    import jax
    from lepjax import lep

    train, held = data(0, args.trajectories), data(1, max(args.trajectories // 10, 2))
    tcfg = lep.LEPTrainConfig(lr=1e-3, batch_size=args.batch, steps=args.steps, eval_every=args.eval_every,
                              val_windows=256)
    cfgs = [lep.LEPConfig(OBS, ACT, h, hidden=args.hidden) for h in hs]
    keys = [jax.random.fold_in(jax.random.key(0), h) for h in hs]
    t0 = time.perf_counter()
    if mode == "together":
        hists = [h for _, h in lep.train_leps(keys, cfgs, train, held, tcfg)]
    else:
        hists = [lep.train_lep(k, c, train, held, tcfg)[1] for k, c in zip(keys, cfgs)]
    wall = time.perf_counter() - t0
    # steady rate: the chunks after the first (which compiles), summed over the programs run
    programs = hists[:1] if mode == "together" else hists  # (the lanes of one program share its clock)
    steady = sum(h["seconds"][-1] - h["seconds"][0] for h in programs)
    n_steady = args.steps - args.eval_every
    return {"mode": mode, "hs": list(hs), "wall_s": wall, "steady_s_per_step": steady / n_steady,
            "final_val_nll": [float(h["val_nll"][-1]) for h in hists]}


def main(argv=None):
    from lepjax.cli import positive_int  # (argparse type: one line for a bad value)

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hs", type=positive_int, nargs="+", default=[10, 25, 50, 100], help="window lengths (paper's)")
    ap.add_argument("--steps", type=positive_int, default=1000, help="Adam steps per LEP (paper: 20 000)")
    ap.add_argument("--eval-every", type=positive_int, default=250, help="steps per chunk (paper: 500)")
    ap.add_argument("--batch", type=positive_int, default=64, help="windows per step (paper: 64)")
    ap.add_argument("--hidden", type=positive_int, default=128, help="LSTM units (paper preset: 128)")
    ap.add_argument("--trajectories", type=positive_int, default=400, help="training trajectories")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    if args.steps % args.eval_every or args.steps <= args.eval_every:
        sys.exit(f"bench_lep_fit: --steps {args.steps} must be a multiple of --eval-every {args.eval_every} above it")
    if max(args.hs) > TRAJ_STEPS:
        sys.exit(f"bench_lep_fit: --hs {max(args.hs)}: the synthetic trajectories are {TRAJ_STEPS} steps long")
    if args.json is not None and not args.json.parent.is_dir():
        sys.exit(f"bench_lep_fit: --json {args.json}: no folder {args.json.parent}")
    import jax
    from lepjax.io import atomic_write_text

    rows = []
    for mode in ("one_by_one", "together"):
        rows.append(fit(mode, args.hs, args))
        print(json.dumps(rows[-1]), flush=True)

    ratio = {"device": jax.devices()[0].device_kind, "backend": jax.default_backend(),
             "wall_ratio_together": rows[1]["wall_s"] / rows[0]["wall_s"],
             "steady_ratio_together": rows[1]["steady_s_per_step"] / rows[0]["steady_s_per_step"]}
    print(json.dumps(ratio), flush=True)
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(rows + [ratio], indent=1) + "\n")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as fresh_cache:  # before jax is imported (the modes share no program)
        os.environ["LEPJAX_CACHE_DIR"] = fresh_cache
        main()
