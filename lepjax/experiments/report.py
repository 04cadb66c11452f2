"""Statistics, tables and figures of a figure-3-7 run directory, from its saved curves alone.

Methods shown: the best setting of each family ("best" = highest mean normalised return over the
whole curve, averaged over instances and seeds: the paper plots "the best configuration for each
algorithm" without saying how it was chosen; the area under the curve rewards speed and final level
alike), and for Fig. 7 every setting of a family pooled. For each method: the paper's mean-curve
crossing, per-run time-to-threshold (3 evaluations above, censored at the last step), fraction solved,
Kaplan-Meier median and restricted mean time (tau = the last grid step), IQM of the final return, and
for LEP against the fastest of the paper's DDPG baselines (and each family beyond the paper): the
RMST speed-up and the probability of improvement of the final return. CIs are 95 % cluster-bootstrap
intervals over task instances (``analysis.cluster_bootstrap_ci``). Per DDPG method the exploration
magnitude (|noise|, its std, |noise| / |policy action|) and per LEP its held-out NLL by data source.

The figure's title names the task, the preset and the runs per method; it shows the threshold with its
value and, as a reference, the normalised return of doing nothing (zero action,
``lepjax.experiments.zero_action``). With fewer than ``figures.MIN_RUNS_FOR_BAND`` runs a method's
runs are drawn one by one instead of a quantile band.
"""
import json
import re
from pathlib import Path

import numpy as np

from lepjax import analysis as A
from lepjax.io import atomic_write_text

N_BOOT = 2000  # bootstrap resamples per CI (rliable's default for its profiles, lepjax.analysis)


FAMILY_LABELS = {"ddpg_gaussian": "DDPG Gaussian", "ddpg_ou": "DDPG OU", "ddpg_pink": "DDPG pink",
                 "ddpg_gsde": "DDPG gSDE", "ddpg_param_noise": "DDPG param noise", "ppo": "PPO"}


def _family(name: str) -> str:
    preset, _, base = name.partition("_") if name.startswith("lillicrap_") else ("", "", name)
    label = FAMILY_LABELS.get(base, "DDPG + LEP " + base[4:] if base.startswith("lep_") else base)
    return label + (f" ({preset})" if preset else "")


def _pooled_label(family: str) -> str:
    """Fig. 7's label of a family pooled over its settings: "DDPG Gaussian (pooled)", "DDPG + LEP
    (pooled)" (every h), "DDPG OU (lillicrap, pooled)"."""
    family = re.sub(r" h\d+", "", family)
    return family[:-1] + ", pooled)" if family.endswith(")") else family + " (pooled)"


def choices(groups: dict, pooled: bool = False) -> dict:
    """{label: [(group, value index or None for all its values), ...]}: per family its best value
    ("best": highest mean normalised return over the whole curve) and of the LEP h groups the best
    (one pair each); or, ``pooled`` (Fig. 7: "all the parametrizations we tested"), every value of a
    family and every LEP h group of a preset under one label."""
    out = {}
    for name, g in groups.items():
        family, curve, v = _family(name), g["curve"], g["lane_value"]
        if pooled:
            out.setdefault(_pooled_label(family), []).append((name, None))
            continue
        scores = [np.mean(curve[v == k]) for k in range(len(g["values"]))]
        best = int(np.argmax(scores))
        lep_or_ppo = name.endswith("ppo") or "lep_h" in name
        out[family if lep_or_ppo else f"{family} sigma={g['values'][best]:g}"] = [(name, best)]
    if not pooled:  # LEP h values are separate groups: keep the best h only (per preset)
        for preset in {"", " (lillicrap)"}:
            leps = {k: c for k, c in out.items() if k.startswith("DDPG + LEP") and k.endswith(preset)
                    and (preset or not k.endswith(")"))}
            if len(leps) > 1:
                score = lambda k: np.mean(groups[out[k][0][0]]["curve"])  # noqa: E731
                best = max(leps, key=score)
                for k in leps:
                    if k != best:
                        out.pop(k)
    return out


def _lanes(groups: dict, picks: list, field: str) -> np.ndarray:
    """``field`` of the lanes ``picks`` (``choices``) names, groups concatenated along lanes."""
    return np.concatenate([groups[name][field][slice(None) if k is None else groups[name]["lane_value"] == k]
                           for name, k in picks])


def methods(groups: dict, pooled: bool = False) -> dict:
    """{label: (curves (R, G), strata (R,))} of ``choices``."""
    return {label: (_lanes(groups, picks, "curve"), _lanes(groups, picks, "lane_instance"))
            for label, picks in choices(groups, pooled).items()}


def exploration(groups: dict, pooled: bool = False) -> dict:
    """{label: {abs_noise, noise_std (means over action dims), noise_to_action, first / last period's
    noise_to_action}} of the DDPG methods of ``choices`` (training-step means of their runs)."""
    from lepjax.agents.ddpg import exploration_summary  # noqa: PLC0415

    out = {}
    for label, picks in choices(groups, pooled).items():
        if any("explore" not in groups[name] for name, _ in picks):
            continue
        e = _lanes(groups, picks, "explore")  # (R, P, 4, act)
        steps = np.diff(np.concatenate([[0], np.asarray(groups[picks[0][0]]["eval_steps"], np.float64)]))
        whole = exploration_summary(e.sum((0, 1)), steps.sum() * len(e))
        first = exploration_summary(e[:, 0].sum(0), steps[0] * len(e))
        last = exploration_summary(e[:, -1].sum(0), steps[-1] * len(e))
        out[label] = {"abs_noise": float(whole["abs_noise"].mean()), "noise_std": float(whole["noise_std"].mean()),
                      "noise_to_action": float(whole["noise_to_action"]),
                      "noise_to_action_first": float(first["noise_to_action"]),
                      "noise_to_action_last": float(last["noise_to_action"])}
    return out


def _is_lep(label):
    return label.startswith("DDPG + LEP")


PAPER_DDPG = ("DDPG Gaussian", "DDPG OU")  # the paper's DDPG baselines; the other families are beyond it


def _preset_of(label: str) -> str:
    return label[label.rindex("(") + 1:-1] if label.endswith(")") and "(" in label else ""


def compare(steps, base, new, thr: float, seed: int = 0) -> dict:
    """LEP (``new``) against a DDPG method (``base``), each (curves (R, G), instances (R,)): the RMST
    speed-up and P(new > base) of the final return, with cluster-bootstrap 95 % CIs (instances
    resampled, the same draws for both: ``analysis.cluster_bootstrap_ci``)."""
    tau = float(steps[-1])
    tb, ob = A.time_to_threshold(steps, base[0], thr)
    tn, on = A.time_to_threshold(steps, new[0], thr)
    data = (np.column_stack([tb, ob]), np.column_stack([tn, on]))

    def ratio(db, dn, cb, cn):
        rb, rn = (A.restricted_mean(d[:, 0], d[:, 1] > 0.5, tau) for d in (db, dn))
        return np.float64(rb) / np.float64(rn)

    def ratios(db, dn):  # (B, K, r, 2) each: all resamples at once
        rb, rn = (A.restricted_mean_batched(d[..., 0].reshape(len(d), -1), d[..., 1].reshape(len(d), -1) > 0.5, tau)
                  for d in (db, dn))
        return rb / rn

    sp = A.cluster_bootstrap_ci(data, (base[1], new[1]), ratio, N_BOOT, seed=seed, batched=ratios)
    fx, fy = A.final_returns(new[0]), A.final_returns(base[0])
    poi = A.cluster_bootstrap_ci((fx, fy), (new[1], base[1]),
                                 lambda x, y, cx, cy: A.probability_of_improvement(x, y, cx, cy), N_BOOT, seed=seed,
                                 batched=A.probability_of_improvement_clusters)
    pick = lambda ci: {f: float(getattr(ci, f)) for f in ("estimate", "lo", "hi")}  # noqa: E731
    return {"speedup_rmst": pick(sp), "prob_improvement_final": pick(poi)}


def spread(final, strata) -> dict:
    """The final return's spread across instances (std of the per-instance means) and across seeds
    (mean over instances of the std of its runs; None with one run per instance)."""
    ids = np.unique(strata)
    means = np.asarray([final[strata == i].mean() for i in ids])
    within = [final[strata == i].std(ddof=1) for i in ids if np.sum(strata == i) > 1]
    return {"instance_spread": float(means.std(ddof=1)) if len(ids) > 1 else None,
            "seed_spread": float(np.mean(within)) if within else None}


def statistics(steps, meths: dict, thr: float, seed: int = 0) -> dict:
    """Per method: runs, instances, the paper's mean-curve crossing, fraction solved, Kaplan-Meier
    median and RMST of the time to threshold, final mean / IQR / IQM (cluster-bootstrap CI). Per LEP
    method, against the fastest of the paper's DDPG baselines of its preset (``vs``): ``compare``;
    and against every DDPG family beyond the paper (``beyond``)."""
    tau = float(steps[-1])
    rows = {}
    for label, (curve, strata) in meths.items():
        times, obs = A.time_to_threshold(steps, curve, thr)
        final = A.final_returns(curve)
        iq = A.cluster_bootstrap_ci((final,), (strata,), lambda x, c: A.iqm(x), N_BOOT, seed=seed,
                                    batched=lambda x: A.iqm(x.reshape(len(x), -1), axis=1))
        rows[label] = {
            "runs": int(curve.shape[0]), "instances": int(len(np.unique(strata))),
            "mean_curve_crossing": A.mean_curve_crossing(steps, curve, thr),
            "fraction_solved": A.fraction_solved(obs), "km_median": A.km_median(times, obs),
            "rmst": A.restricted_mean(times, obs, tau), "final_mean": float(np.mean(final)),
            "final_iqr": float(np.subtract(*np.percentile(final, [75, 25]))),
            "final_iqm": {f: float(getattr(iq, f)) for f in ("estimate", "lo", "hi")},
            **spread(final, strata),
        }
    leps = [k for k in meths if _is_lep(k)]
    for k in leps:
        preset = _preset_of(k)
        paper = [b for b in meths if not _is_lep(b) and _preset_of(b) == preset
                 and any(b.startswith(p) for p in PAPER_DDPG)]
        if paper:
            base = min(paper, key=lambda b: rows[b]["rmst"])  # the fastest (smallest RMST)
            rows[k]["vs"] = base
            rows[k].update(compare(steps, meths[base], meths[k], thr, seed))
        beyond = [b for b in meths if b.startswith("DDPG") and not _is_lep(b) and not preset and not _preset_of(b)
                  and not any(b.startswith(p) for p in PAPER_DDPG)]
        if beyond:
            rows[k]["beyond"] = {b: compare(steps, meths[b], meths[k], thr, seed) for b in beyond}
    return rows


def _fmt(x):
    return "never" if x == float("inf") else f"{x:,.0f}"


def table(rows: dict, thr: float) -> str:
    lines = [f"threshold {thr:.3f} (normalised return); times in env steps; CIs: 95 %, cluster bootstrap over "
             "task instances (the same draws for the methods compared)"]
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
    beyond = [(k, b, c) for k, r in rows.items() for b, c in r.get("beyond", {}).items()]
    if beyond:
        lines += ["", "Beyond the paper: LEP against the other exploration families", "",
                  "| LEP | against | LEP speed-up (RMST) [CI] | P(LEP > it) final [CI] |", "|---|---|---|---|"]
        for k, b, c in beyond:
            sp, poi = c["speedup_rmst"], c["prob_improvement_final"]
            lines.append(f"| {k} | {b} | {sp['estimate']:.2f} [{sp['lo']:.2f}, {sp['hi']:.2f}] | "
                         f"{poi['estimate']:.2f} [{poi['lo']:.2f}, {poi['hi']:.2f}] |")
    return "\n".join(lines) + "\n"


def exploration_table(expl: dict, lep: dict = None) -> str:
    """Markdown: per DDPG method its exploration magnitude; per LEP window its held-out NLL by source."""
    lines = ["", "Exploration (training-step means): |noise| per action dimension, its std, and |noise| / |policy "
             "action| over the whole run, its first and last curve period", "",
             "| method | mean abs noise | noise std | abs noise / abs action | first period | last period |",
             "|---|---:|---:|---:|---:|---:|"]
    for label, r in expl.items():
        lines.append(f"| {label} | {r['abs_noise']:.3f} | {r['noise_std']:.3f} | {r['noise_to_action']:.2f} | "
                     f"{r['noise_to_action_first']:.2f} | {r['noise_to_action_last']:.2f} |")
    if lep:
        lines += ["", f"LEP held-out NLL (nats per action dimension; a state-independent Gaussian scores "
                  f"{lep['val_nll_marginal_gaussian']:.3f}), trained on {lep['n_train']} trajectories", "",
                  "| h | val NLL | by source |", "|---:|---:|---|"]
        for h, r in sorted(lep["leps"].items(), key=lambda kv: int(kv[0])):
            by = ", ".join(f"{k} {v:.3f}" for k, v in r["val_nll_by_source"].items())
            lines.append(f"| {h} | {r['final_val_nll']:.3f} | {by} |")
    return "\n".join(lines) + "\n"


def figure_title(fig: str, task: str, preset: str, meths: dict) -> str:
    """"fig3: reach task, quick preset, 2 runs per method" (or "2-6 runs" when methods differ)."""
    runs = sorted({int(c.shape[0]) for c, _ in meths.values()})
    n = f"{runs[0]}" if len(runs) == 1 else f"{runs[0]}-{runs[-1]}"
    return f"{fig}: {task} task, {preset} preset, {n} run{'s' if runs[-1] != 1 else ''} per method"


def report(run_dir, fig: str, groups: dict, *, seed: int = 0, preset: str = None, task: str = None, lep: dict = None,
           partial: bool = False, zero_action: float = None, pilot_runs: int = 0, left_out=()) -> dict:
    """Write ``<fig>_table.md``, ``<fig>_stats.json`` and ``<fig>.png`` into ``run_dir``. ``lep``: the
    LEP unit's record counts (held-out NLL per h and source); ``partial``: some lanes are missing;
    ``left_out``: the methods (group names) not shown until all their runs are trained;
    ``pilot_runs``: how many runs come from pilots (``lepjax.experiments.pilots``), said in the table;
    ``zero_action``: the reference line's value (default: ``zero_action_return`` of ``task``, cached)."""
    from lepjax.experiments.zero_action import zero_action_return

    run_dir = Path(run_dir)
    if not groups:
        raise ValueError(f"report: no finished groups in {run_dir}")
    any_g = next(iter(groups.values()))
    steps, thr = any_g["eval_steps"], float(any_g["threshold"])
    pooled = fig == "fig7"
    meths = methods(groups, pooled=pooled)
    rows = statistics(steps, meths, thr, seed)
    expl = exploration(groups, pooled=pooled)
    for label, r in expl.items():
        rows[label]["exploration"] = r
    head = (f"{fig}: task {task}, preset {preset}" + (" (PARTIAL: some runs are not trained yet)" if partial else "")
            + (f"; methods left out until all their runs are trained: {', '.join(left_out)}" if left_out else "")
            + (f"; {pilot_runs} of the runs trained as pilots (experiments/pilot_lanes.py)" if pilot_runs else ""))
    atomic_write_text(run_dir / f"{fig}_table.md", head + "\n\n" + table(rows, thr) + exploration_table(expl, lep))
    zero = zero_action_return(task) if zero_action is None else float(zero_action)
    atomic_write_text(run_dir / f"{fig}_stats.json", json.dumps(rows, indent=1, default=float))
    title = figure_title(fig, task, preset, meths) + (" (PARTIAL: runs still to train)" if partial else "")
    _figure(run_dir / f"{fig}.png", fig, steps, meths, thr, title, zero)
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


__all__ = ["methods", "choices", "exploration", "statistics", "compare", "table", "exploration_table", "report", "figure_title", "N_BOOT"]
