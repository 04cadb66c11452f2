"""Statistics, tables and figures of a figure-3-7 run directory, from its saved curves alone.

Methods shown: the best setting of each family ("best" = highest mean normalised return over the
whole curve, averaged over instances and seeds: the paper plots "the best configuration for each
algorithm" without saying how it was chosen; the area under the curve rewards speed and final level
alike), and for Fig. 7 every setting of a family pooled. For each method: the paper's mean-curve
crossing, per-run time-to-threshold (3 evaluations above, censored at the last step), fraction solved,
Kaplan-Meier median and restricted mean time (tau = the last grid step), IQM of the final return with
a stratified bootstrap CI, and for LEP against the best DDPG: the RMST speed-up and the probability of
improvement of the final return, both with stratified (by instance) bootstrap 95 % CIs.

The figure's title names the task, the preset and the runs per method; it shows the threshold with its
value and, as a reference, the normalised return of doing nothing (zero action,
``lepjax.experiments.zero_action``). With fewer than ``figures.MIN_RUNS_FOR_BAND`` runs a method's
runs are drawn one by one instead of a quantile band.
"""
import json
from pathlib import Path

import numpy as np

from lepjax import analysis as A
from lepjax.io import atomic_write_text, load_npz, read_json

N_BOOT = 2000  # bootstrap resamples per CI (rliable's default for its profiles, lepjax.analysis)


def methods(groups: dict, pooled: bool = False) -> dict:
    """{label: (curves (R, G), strata (R,))}: per family its best value, or all values pooled."""
    out = {}
    for name, g in groups.items():
        family = {"ddpg_gaussian": "DDPG Gaussian", "ddpg_ou": "DDPG OU", "ddpg_pink": "DDPG pink",
                  "ppo": "PPO"}.get(name, "DDPG + LEP " + name[4:] if name.startswith("lep_") else name)
        curve, v = g["curve"], g["lane_value"]
        if pooled:
            out[family + " (pooled)"] = (curve, g["lane_instance"])
            continue
        scores = [np.mean(curve[v == k]) for k in range(len(g["values"]))]
        best = int(np.argmax(scores))
        label = family if name == "ppo" or name.startswith("lep_") else f"{family} sigma={g['values'][best]:g}"
        out[label] = (curve[v == best], g["lane_instance"][v == best])
    if not pooled:  # LEP h values are separate groups: keep the best h only
        leps = {k: val for k, val in out.items() if k.startswith("DDPG + LEP")}
        if len(leps) > 1:
            best = max(leps, key=lambda k: np.mean(leps[k][0]))
            for k in leps:
                if k != best:
                    out.pop(k)
    return out


def _is_lep(label):
    return label.startswith("DDPG + LEP")


def statistics(steps, meths: dict, thr: float, seed: int = 0) -> dict:
    tau = float(steps[-1])
    rows = {}
    for label, (curve, strata) in meths.items():
        times, obs = A.time_to_threshold(steps, curve, thr)
        final = A.final_returns(curve)
        rows[label] = {
            "runs": int(curve.shape[0]), "instances": int(len(np.unique(strata))),
            "mean_curve_crossing": A.mean_curve_crossing(steps, curve, thr),
            "fraction_solved": A.fraction_solved(obs), "km_median": A.km_median(times, obs),
            "rmst": A.restricted_mean(times, obs, tau), "final_mean": float(np.mean(final)),
            "final_iqr": float(np.subtract(*np.percentile(final, [75, 25]))),
            "final_iqm": A.stratified_bootstrap_ci(final, strata, A.iqm, N_BOOT, seed=seed)._asdict(),
        }
        rows[label]["final_iqm"].pop("samples", None)
    ddpgs = [k for k in meths if k.startswith("DDPG") and not _is_lep(k)]
    leps = [k for k in meths if _is_lep(k)]
    if ddpgs and leps:
        base = min(ddpgs, key=lambda k: rows[k]["rmst"])  # the fastest DDPG (smallest RMST)
        for k in leps:
            tb, ob = A.time_to_threshold(steps, meths[base][0], thr)
            tn, on = A.time_to_threshold(steps, meths[k][0], thr)
            sp = A.speedup(tb, ob, meths[base][1], tn, on, meths[k][1], stat="rmst", tau=tau, n_boot=N_BOOT, seed=seed)
            poi = A.probability_of_improvement_ci(A.final_returns(meths[k][0]), A.final_returns(meths[base][0]),
                                                  meths[k][1], meths[base][1], n_boot=N_BOOT, seed=seed)
            rows[k]["vs"] = base
            rows[k]["speedup_rmst"] = {f: getattr(sp, f) for f in ("estimate", "lo", "hi")}
            rows[k]["prob_improvement_final"] = {f: getattr(poi, f) for f in ("estimate", "lo", "hi")}
    return rows


def _fmt(x):
    return "never" if x == float("inf") else f"{x:,.0f}"


def table(rows: dict, thr: float) -> str:
    lines = [f"threshold {thr:.3f} (normalised return); times in env steps; CIs: stratified bootstrap 95 %"]
    if all(r["runs"] == r["instances"] for r in rows.values()):
        lines.append("(one run per instance: a bootstrap within instances cannot vary, so every CI has zero width)")
    lines += ["", "| method | runs | mean curve crosses | solved | KM median | RMST | final IQM [95 % CI] | "
             "LEP speed-up (RMST) [CI] | P(LEP > DDPG) final [CI] |", "|---|---:|---:|---:|---:|---:|---|---|---|"]
    for label, r in rows.items():
        iq = r["final_iqm"]
        sp = r.get("speedup_rmst")
        poi = r.get("prob_improvement_final")
        lines.append(
            f"| {label} | {r['runs']} | {_fmt(r['mean_curve_crossing'])} | {r['fraction_solved']:.0%} | "
            f"{_fmt(r['km_median'])} | {_fmt(r['rmst'])} | {iq['estimate']:.3f} [{iq['lo']:.3f}, {iq['hi']:.3f}] | "
            + (f"{sp['estimate']:.2f} [{sp['lo']:.2f}, {sp['hi']:.2f}] vs {r['vs']}" if sp else "") + " | "
            + (f"{poi['estimate']:.2f} [{poi['lo']:.2f}, {poi['hi']:.2f}]" if poi else "") + " |")
    return "\n".join(lines) + "\n"


def load_groups(run_dir) -> dict:
    """{group: dict of arrays} of the finished groups in ``run_dir`` (``groups/*.npz`` but the
    ``*_params`` files), each read through ``lepjax.io.load_npz``: a damaged file is named, with the fix."""
    out = {}
    for p in sorted((Path(run_dir) / "groups").glob("*.npz")):
        if p.stem.endswith("_params"):
            continue
        out[p.stem] = load_npz(p, "group curves", "delete {path} and rerun the same lepjax reproduce command to "
                               "retrain that group")
    return out


def run_preset(run_dir) -> str:
    """The preset recorded in ``run_dir/config.json`` ("?" when the run has none)."""
    path = Path(run_dir) / "config.json"
    if not path.exists():
        return "?"
    doc = read_json(path, "run config", "rerun the lepjax reproduce command that made the run (it rewrites {path})")
    return str(doc.get("config", {}).get("preset", "?"))


def figure_title(fig: str, task: str, preset: str, meths: dict) -> str:
    """"fig3: reach task, quick preset, 2 runs per method" (or "2-6 runs" when methods differ)."""
    runs = sorted({int(c.shape[0]) for c, _ in meths.values()})
    n = f"{runs[0]}" if len(runs) == 1 else f"{runs[0]}-{runs[-1]}"
    return f"{fig}: {task} task, {preset} preset, {n} run{'s' if runs[-1] != 1 else ''} per method"


def report(run_dir, fig: str, groups: dict, *, seed: int = 0, zero_action: float = None) -> dict:
    """Write ``<fig>_table.md``, ``<fig>_stats.json`` and ``<fig>.png`` into ``run_dir``. ``zero_action``:
    the reference line's value (default: ``zero_action_return`` of the figure's task, cached)."""
    from lepjax.experiments.compare import FIG_TASK
    from lepjax.experiments.zero_action import zero_action_return

    run_dir = Path(run_dir)
    if not groups:
        raise ValueError(f"report: no finished groups in {run_dir}")
    any_g = next(iter(groups.values()))
    steps, thr = any_g["eval_steps"], float(any_g["threshold"])
    pooled = fig == "fig7"
    meths = methods(groups, pooled=pooled)
    rows = statistics(steps, meths, thr, seed)
    task = FIG_TASK[fig][0]
    zero = zero_action_return(task) if zero_action is None else float(zero_action)
    atomic_write_text(run_dir / f"{fig}_table.md", table(rows, thr))
    atomic_write_text(run_dir / f"{fig}_stats.json", json.dumps(rows, indent=1, default=float))
    _figure(run_dir / f"{fig}.png", fig, steps, meths, thr, figure_title(fig, task, run_preset(run_dir), meths), zero)
    return rows


def _figure(path, fig, steps, meths, thr, title, zero_action):
    from lepjax.analysis import figures as F

    n = 2 if fig in ("fig6", "fig7") else 1
    f, axes = F.subplots(1, n, figsize=(6.5 * n, 4.4), squeeze=False)
    ax = axes[0, 0]
    F.plot_learning_curves(ax, steps, {k: c for k, (c, _) in meths.items()}, thr=thr,
                           strata=None, band="iqr", references={"zero action (do nothing)": zero_action})
    ax.set_title(f"{title}\nnoise-free evaluation (normalised return)", fontsize=10)
    if n == 2:
        F.plot_final_distributions(axes[0, 1], {k: A.final_returns(c) for k, (c, _) in meths.items()}, thr=thr)
        axes[0, 1].set_title("final-return distribution")
    f.tight_layout()
    F.save_figure(f, path)
    F.pyplot().close(f)


__all__ = ["methods", "statistics", "table", "report", "load_groups", "run_preset", "figure_title", "N_BOOT"]
