"""Set the pilot lanes of a sensitivity folder (a campaign config with some fields changed, trained as
pilots) beside the same lanes of the base campaign, lane by lane, and write ``<folder>/compare.md``.

    python experiments/compare_sensitivity.py experiments/results/sensitivity/ddpg_train_steps_800

A lane is the same run in both folders but for the changed fields: the same training key, task
instance, method and value (``lanes.Lane``). Per lane: the final and the best normalised return and
the env steps of the first evaluation at the threshold, in each folder; per (figure, method, value):
the runs, how many reached the threshold at all, the mean final and best returns, and the mean of
the per-lane final differences with its standard error (paired: their std / sqrt(n), ddof 1); per
(figure, method) where a lane reaches the threshold, the env steps to it (a lane that never gets there
counted at one evaluation past the end): the medians, how many lanes are later, the same or sooner,
and the delay averaged over the values and seeds of each task instance, with its standard error over
the instances (lanes of one instance share it, so they are not independent draws); and per figure,
LEP's RMST speed-up over each other row and P(LEP > it) of the final return in each protocol,
with RESULTS.md's cluster-bootstrap CIs, on the pilots' lanes, all seeds and each (does the change
move the verdict?).
The fields that differ are read from the two ``campaign.json`` files.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

from lepjax.experiments import campaign, collect, pilots, report
from lepjax.experiments.results import _ci as ci
from lepjax.io import atomic_write_text, check_writable


DEFAULT_BASE = "experiments/results/paper"


def _first(curve, steps, thr):
    hit = np.flatnonzero(np.asarray(curve) >= thr)
    return f"{int(steps[hit[0]]):,}" if hit.size else "never"


def first_at_threshold(curve, steps, thr) -> float:
    """Env steps of the first evaluation of ``curve`` (E,) at ``thr``; one evaluation past the last
    (steps[-1] + its spacing) where none is."""
    hit = np.flatnonzero(np.asarray(curve) >= thr)
    steps = np.asarray(steps, float)
    return float(steps[hit[0]]) if hit.size else float(steps[-1] + (steps[-1] - steps[-2]))


def time_to_threshold_rows(lanes) -> list:
    """The table rows of env steps to the threshold, per (fig, method): ``lanes`` is a list of
    ((fig, method, value, instance, seed), first base, first here, reached base, reached here)."""
    by = {}
    for key, old, new, hit_old, hit_new in lanes:
        by.setdefault(key[:2], []).append((key, old, new, hit_old, hit_new))
    rows = []
    for (fig, method), g in sorted(by.items()):
        if not any(x[3] or x[4] for x in g):
            continue
        old, new = np.array([x[1] for x in g]), np.array([x[2] for x in g])
        per_instance = {}
        for key, o, n, _, _ in g:
            per_instance.setdefault(key[3], []).append(n - o)
        delay = np.array([np.mean(v) for _, v in sorted(per_instance.items())])
        se = f"{delay.std(ddof=1) / np.sqrt(len(delay)):,.0f}" if len(delay) > 1 else "n/a"
        values = ", ".join(f"{v:g}" for v in sorted({x[0][2] for x in g}))
        rows.append(f"| {fig} | {method} | {values} | {len(g)} | {np.median(old):,.0f} / {np.median(new):,.0f} | "
                    f"{int((new > old).sum())} / {int((new == old).sum())} / {int((new < old).sum())} | "
                    f"{delay.mean():+,.0f} | {se} | {len(delay)} |")
    return rows


def speedup_rows(lanes) -> list:
    """The table rows of LEP's speed-up over each other row (method, value) of its figure, in each protocol, on all
    seeds and, where there are several, on each seed's lanes: ``lanes`` is a list of (fig, method,
    value, instance, seed, steps (G,), curve base (G,), curve here (G,), threshold). The statistic and
    CIs of RESULTS.md's verdicts (``report.compare``: RMST speed-up and P(LEP > it) of the final return,
    cluster bootstrap over instances), on these lanes only, of the (instance, seed) pairs both rows have."""
    by = {}
    for fig, method, value, instance, seed, steps, old, new, thr in lanes:
        by.setdefault((fig, method, value), []).append((instance, seed, np.asarray(steps), old, new, thr))
    rows = []
    for (fig, method, value), g_all in sorted(by.items()):
        for (fig_b, method_b, value_b), gb_all in sorted(by.items()):
            if method != "lep" or fig_b != fig or method_b == "lep":
                continue
            steps = g_all[0][2]
            if any(x[2].shape != steps.shape or np.any(x[2] != steps) for x in g_all + gb_all):
                raise ValueError(f"{fig}: the lanes of LEP h {value:g} and {method_b} {value_b:g} are evaluated "
                                 "at different env steps; their speed-up needs one grid")
            both = {x[:2] for x in g_all} & {x[:2] for x in gb_all}  # the (instance, seed) pairs of both rows
            seeds = sorted({sd for _, sd in both})
            for which in ["all"] + (seeds if len(seeds) > 1 else []):
                g, g_b = ([x for x in grp if x[:2] in both and which in ("all", x[1])] for grp in (g_all, gb_all))
                cells = []
                for k in (3, 4):  # base, here
                    pair = [(np.array([x[k] for x in grp]), np.array([x[0] for x in grp])) for grp in (g_b, g)]
                    cells.append(report.compare(steps, pair[0], pair[1], float(g[0][5])))
                rows.append(f"| {fig} | LEP h {value:g} | {method_b} {value_b:g} | {which} | {len(g)} / {len(g_b)} | "
                            f"{ci(cells[0]['speedup_rmst'])} | {ci(cells[1]['speedup_rmst'])} | "
                            f"{ci(cells[0]['prob_improvement_final'])} | {ci(cells[1]['prob_improvement_final'])} |")
    return rows


UNIT_LAYOUT = ("unit_parts", "unit_lanes", "unit_memory_gib")  # how lanes are cut into units: no lane's outcome


def compare(folder, base, preset: str = "paper") -> str:
    """compare.md's text for the pilots of ``folder`` against the units (and pilots) of ``base``."""
    cfg = campaign.recorded_configs(folder, preset)
    base_cfg = campaign.recorded_configs(base, preset)
    if len(cfg) != 1 or len(base_cfg) != 1:
        raise ValueError(f"{folder} and {base} must each record one {preset} config; they record {len(cfg)} and "
                         f"{len(base_cfg)}")
    cfg, base_cfg = cfg[0], base_cfg[0]
    a, b = cfg.to_dict(), base_cfg.to_dict()
    changed = {k: (b[k], a[k]) for k in a if a[k] != b[k] and k not in UNIT_LAYOUT}
    base_runs = {ln: (curves, j) for ln, _, curves, j in
                 (x for fig in ("fig3", "fig4", "fig5", "fig6") for x in collect.lanes_of(
                     collect.finished_train_units(base, base_cfg), fig))}
    rows, groups, firsts, speeds = [], {}, [], []
    for unit, curves in pilots.finished(folder, cfg):
        steps = np.asarray(curves["eval_steps"])
        for j, ln in enumerate(unit.lanes):
            if ln not in base_runs:
                continue
            bc, bj = base_runs[ln]
            thr = float(curves["threshold"][j])
            new, old = np.asarray(curves["curve_normalised"][j]), np.asarray(bc["curve_normalised"][bj])
            order = (ln.fig, ln.method, ln.value, ln.instance, ln.seed)
            rows.append((order, f"| {ln.fig} | {ln.method} | {ln.value:g} | {ln.instance} | {old[-1]:.3f} | "
                                f"{new[-1]:.3f} | {old.max():.3f} | {new.max():.3f} | {_first(old, steps, thr)} | "
                                f"{_first(new, steps, thr)} |"))
            groups.setdefault((ln.fig, ln.method, ln.value), []).append((old, new, thr))
            firsts.append((order, first_at_threshold(old, steps, thr), first_at_threshold(new, steps, thr),
                           bool((old >= thr).any()), bool((new >= thr).any())))
            speeds.append((ln.fig, ln.method, ln.value, ln.instance, ln.seed, steps, old, new, thr))
    if not rows:
        raise ValueError(f"{folder}: no finished pilot there has a lane that {base} has trained")
    what = ", ".join(f"`{k}` {v[0]} -> {v[1]}" for k, v in changed.items()) or "nothing"
    lines = [f"# `{folder}` against `{base}`", "", f"Changed: {what}. Written by "
             f"`python experiments/compare_sensitivity.py {folder}"
             f"{'' if preset == 'paper' else f' --preset {preset}'}"
             f"{'' if str(base) == DEFAULT_BASE else f' --base {base}'}`.", "",
             "| fig | method | value | runs | reached the threshold (base / here) | final mean (base / here) | "
             "best mean (base / here) | mean final difference (here - base) | its s.e. |",
             "|---|---|---:|---:|---|---|---|---:|---:|"]
    for (fig, method, value), g in sorted(groups.items()):
        old = np.array([x[0] for x in g])
        new = np.array([x[1] for x in g])
        thr = np.array([x[2] for x in g])[:, None]
        diff = new[:, -1] - old[:, -1]
        se = f"{diff.std(ddof=1) / np.sqrt(len(diff)):.3f}" if len(diff) > 1 else "n/a"
        lines.append(f"| {fig} | {method} | {value:g} | {len(g)} | {int((old >= thr).any(1).sum())} / "
                     f"{int((new >= thr).any(1).sum())} | {old[:, -1].mean():.3f} / {new[:, -1].mean():.3f} | "
                     f"{old.max(1).mean():.3f} / {new.max(1).mean():.3f} | {diff.mean():+.3f} | {se} |")
    timing = time_to_threshold_rows(firsts)
    if timing:
        lines += ["", "Env steps to the threshold, where a lane reaches it (never: one evaluation past the end); "
                  "the delay is here - base, averaged over the lanes of each instance, its s.e. over the instances:",
                  "", "| fig | method | values | runs | median (base / here) | later / same / sooner here | "
                  "mean delay per instance | its s.e. | instances |", "|---|---|---|---:|---|---|---:|---:|---:|",
                  *timing]
    speed = speedup_rows(speeds)
    if speed:
        lines += ["", "LEP against each other row of its figure, on these lanes in each protocol: the RMST "
                  "speed-up (> 1: LEP reaches the threshold sooner) and P(LEP > it) of the final return, 95 % "
                  "cluster-bootstrap CIs over instances (RESULTS.md's statistic), on all seeds and on each:", "",
                  "| fig | LEP | against | seeds | runs (LEP / it) | speed-up base | speed-up here | P(LEP > it) base | "
                  "P(LEP > it) here |", "|---|---|---|---|---|---|---|---|---|", *speed]
    lines += ["", "Per lane (normalised return; the first evaluation at the threshold in env steps):", "",
              "| fig | method | value | instance | final base | final here | best base | best here | first base | "
              "first here |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
              *(row for _, row in sorted(rows))]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", help="the sensitivity folder (its campaign.json and pilots)")
    ap.add_argument("--base", default=DEFAULT_BASE, help="the campaign it varies")
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args(argv)
    out = Path(args.folder) / "compare.md"
    try:
        check_writable(out, "compare.md", kind="file")
        text = compare(args.folder, args.base, args.preset)
    except ValueError as e:
        print(f"compare_sensitivity: {e}", file=sys.stderr)
        return 1
    atomic_write_text(out, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
