"""From a campaign's finished units to each figure's groups, tables and pictures (no training).

  groups = collect.figure_groups("experiments/results/paper", cfg, "fig3")   # {group: arrays}
  collect.plot("experiments/results/paper", cfg)          # <results>/<fig>/: png, table, stats, config

A figure's *groups* are its lanes grouped by method family (``Lane.group``: ddpg_gaussian, ddpg_ou,
..., lep_h25, ppo, lillicrap_ddpg_ou, ...), gathered from whichever units trained them:
``curve`` (runs, curve points) normalised returns, ``lane_value`` (index into ``values``),
``lane_instance``, ``lane_seed``, ``eval_steps``, ``threshold``, and for DDPG ``explore`` (runs,
curve points, 4, act: the exploration statistics of ``lepjax.agents.ddpg.EXPLORE_STATS``, summed
per curve period). ``lepjax.experiments.report`` turns them into the statistics.
"""
import re
from pathlib import Path

import numpy as np

from lepjax.experiments import configs as K
from lepjax.experiments import lanes as LN
from lepjax.runtime import records


def _units_root(results) -> Path:
    return Path(results) / "units"


def finished_train_units(results, config: K.CampaignConfig) -> list:
    """(unit, its curves) of every finished train unit of the plan, then of every
    finished pilot of ``config`` (``lepjax.experiments.pilots``); a lane may be in several: its first
    counts (``lanes_of``)."""
    from lepjax.experiments import campaign, pilots  # noqa: PLC0415

    root = _units_root(results)
    out = []
    for u in campaign.plan(config):
        if u.kind == "train" and records.is_done(root, u.name):
            curves = records.load_npz(root / u.name / "curves.npz", f"unit {u.name}'s curves",
                                      fix=f"delete {root / u.name} and rerun the campaign to redo the unit")
            out.append((u, curves))
    return out + pilots.finished(results, config)


def lanes_of(trained, fig: str):
    """(lane, unit, curves, index in the unit) of ``fig``'s lanes (fig7: fig6's) in ``trained``
    (``finished_train_units``), each lane once: from the first unit that has it."""
    src = "fig6" if fig == "fig7" else fig
    seen = set()
    for u, curves in trained:
        for j, ln in enumerate(u.lanes):
            if ln.fig == src and ln not in seen:
                seen.add(ln)
                yield ln, u, curves, j


def figure_groups(results, config: K.CampaignConfig, fig: str, trained=None) -> dict:
    """{group: arrays} of ``fig``'s lanes in the finished units and pilots (fig7: fig6's lanes); empty
    if none."""
    rows = {}
    for ln, _, curves, j in lanes_of(trained if trained is not None else finished_train_units(results, config), fig):
        rows.setdefault(ln.group, []).append((ln, curves, j))
    out = {}
    for group, items in sorted(rows.items()):
        values = tuple(sorted({ln.value for ln, _, _ in items}))
        order = sorted(range(len(items)), key=lambda k: (items[k][0].value, items[k][0].instance, items[k][0].seed))
        items = [items[k] for k in order]
        curve = np.stack([c["curve_normalised"][j] for _, c, j in items])
        g = {"curve": curve, "eval_steps": items[0][1]["eval_steps"], "values": np.asarray(values),
             "lane_value": np.asarray([values.index(ln.value) for ln, _, _ in items]),
             "lane_instance": np.asarray([ln.instance for ln, _, _ in items]),
             "lane_seed": np.asarray([ln.seed for ln, _, _ in items]),
             "threshold": float(items[0][1]["threshold"][items[0][2]])}
        if all("explore" in c for _, c, _ in items):
            g["explore"] = np.stack([c["explore"][j] for _, c, j in items]).astype(np.float64)  # stored float32
        out[group] = g
    return out


def lep_summaries(results, config: K.CampaignConfig) -> dict:
    """{"lep1": counts, "lep2": counts} of the finished LEP units (selection, NLL per h and source)."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    root = _units_root(results)
    return {u.program: records.read_record(root, u.name)["counts"] for u in campaign.plan(config)
            if u.kind == "lep" and records.is_done(root, u.name)}


def config_figures(config: K.CampaignConfig) -> list:
    """The figures ``config`` draws: its own, and fig7 (pooled from fig6's runs) with fig6."""
    return [f for f in (*config.figures, "fig7") if f != "fig7" or "fig6" in config.figures]


def expected_runs(config: K.CampaignConfig, fig: str) -> int:
    src = "fig6" if fig == "fig7" else fig
    return sum(ln.fig == src for ln in LN.figure_lanes(config))


def _family(group: str) -> str:
    """The method a figure-table group belongs to: its LEP h groups are one method (the best h is
    chosen among them, ``report.choices``), every other group its own."""
    return re.sub(r"lep_h\d+$", "lep", group)


def complete_methods(config: K.CampaignConfig, fig: str, groups: dict) -> tuple:
    """(the groups of ``fig``'s methods whose runs are all trained, sorted names of the methods left
    out): a partial figure compares only complete methods, so its statistics (and each method's best
    setting) are what the whole figure gives them."""
    src = "fig6" if fig == "fig7" else fig
    want = {}
    for ln in LN.figure_lanes(config):
        if ln.fig == src:
            want[ln.group] = want.get(ln.group, 0) + 1
    short = {_family(g) for g, n in want.items() if len(groups.get(g, {}).get("curve", ())) < n}
    return {g: v for g, v in groups.items() if _family(g) not in short}, sorted(short)


def missing(results, config: K.CampaignConfig, figs=None, trained=None) -> dict:
    """{fig: (runs trained, runs expected, names of the units with its lanes still to finish)} of the
    figures of ``config`` (or ``figs``) that are not all trained."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    figs = figs or config_figures(config)
    trained = trained if trained is not None else finished_train_units(results, config)
    done = {u.name for u, _ in trained}
    out = {}
    for fig in figs:
        src = "fig6" if fig == "fig7" else fig
        n = sum(1 for _ in lanes_of(trained, fig))
        want = expected_runs(config, fig)
        if n < want:
            out[fig] = (n, want, [u.name for u in campaign.plan(config) if u.kind == "train" and u.name not in done
                                  and any(ln.fig == src for ln in u.lanes)])
    return out


def figure_dir(results, config: K.CampaignConfig, fig: str) -> Path:
    """Where ``fig`` of ``config`` is drawn: ``<results>/<fig>`` for the first config the folder
    records (``campaign.json``), ``<results>/<key>/<fig>`` for the others (``paper3`` beside ``paper``)."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    path = Path(results) / "campaign.json"
    keys = list(records.read_json(path, "campaign record")["configs"]) if path.exists() else []
    key = campaign.config_key(config)
    return Path(results) / fig if not keys or keys[0] == key else Path(results) / key / fig


def plot(results, config: K.CampaignConfig, figs=None, *, allow_partial: bool = False) -> dict:
    """Figure, table and statistics of every figure of ``config`` (or ``figs``) whose lanes are all
    trained, into ``<results>/<fig>/``; returns {fig: statistics}. ``allow_partial``: also figures
    with some lanes still untrained, with the methods whose runs are all trained (``complete_methods``;
    the table names the others)."""
    from lepjax.experiments import pilots, report  # noqa: PLC0415

    figs = figs or config_figures(config)
    trained = finished_train_units(results, config)
    leps = lep_summaries(results, config)
    out = {}
    for fig in figs:
        groups = figure_groups(results, config, fig, trained)
        n = sum(len(g["curve"]) for g in groups.values())
        want = expected_runs(config, fig)
        if not groups or (n < want and not allow_partial):
            continue
        left_out = []
        if n < want:  # partial: only the methods whose runs are all trained
            groups, left_out = complete_methods(config, fig, groups)
            if not groups:
                continue
        d = figure_dir(results, config, fig)
        d.mkdir(parents=True, exist_ok=True)
        from_pilots = sum(u.name.startswith(pilots.PREFIX) for _, u, _, _ in lanes_of(trained, fig))
        meta = {"fig": fig, "preset": config.preset, "task": K.FIG_TASK[fig], "runs": n, "expected_runs": want,
                "runs_from_pilots": from_pilots, "methods_left_out": left_out, "config": config.to_dict()}
        records.write_json(d / "config.json", meta)
        out[fig] = report.report(d, fig, groups, preset=config.preset, task=K.FIG_TASK[fig],
                                 lep=leps.get(K.FIG_LEP[fig]), partial=n < want, pilot_runs=from_pilots,
                                 left_out=left_out)
    return out


def cost_rows(results, config: K.CampaignConfig) -> list:
    """Per finished unit of the plan: lanes, env steps per lane, wall / compile / train seconds,
    env-steps/s, peak device memory, device, commit, and the units it ran beside in one worker
    (``records.side_by_side``; the campaign's cost table)."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    root = _units_root(results)
    done = [u for u in campaign.plan(config) if records.is_done(root, u.name)]
    recs = {u.name: records.read_record(root, u.name) for u in done}
    beside = records.side_by_side(recs)
    rows = []
    for u in done:
        rec = recs[u.name]
        c = rec.get("counts", {})
        t = c.get("timings", {})
        rows.append({"unit": u.name, "kind": f"{u.kind}:{u.program}", "lanes": len(u.lanes),
                     "env_steps_per_lane": c.get("env_steps_per_lane"), "wall_s": rec.get("wall_s"),
                     "compile_s": t.get("compile_s"), "train_s": t.get("train_s"),
                     "env_steps_per_s": t.get("env_steps_per_s"), "est_s": u.est_s,
                     "device_peak_bytes": c.get("memory", {}).get("device_peak_bytes"),
                     "device": rec.get("device"), "git_commit": rec.get("git_commit"),
                     "beside": beside.get(u.name, []), "span": (rec.get("worker"), rec.get("start_unix_s"),
                                                                rec.get("end_unix_s"))})
    return rows


def device_seconds(rows) -> float:
    """Seconds the units of ``rows`` (``cost_rows``) held their devices: per worker, the union of their
    runs' spans, so units side by side count once; a row without a span counts its wall seconds."""
    total, spans = 0.0, {}
    for r in rows:
        w, a, b = r.get("span") or (None, None, None)
        if w is None or a is None or b is None:
            total += r["wall_s"] or 0
        else:
            spans.setdefault(w, []).append((a, b))
    for ivs in spans.values():
        end = -float("inf")
        for a, b in sorted(ivs):
            total += max(0.0, b - max(a, end))
            end = max(end, b)
    return total


def cost_table(rows) -> str:
    gib = lambda b: f"{b / 2**30:.1f}" if b else "-"  # noqa: E731
    num = lambda x, f="{:.0f}": f.format(x) if x is not None else "-"  # noqa: E731
    lines = ["| unit | kind | lanes | env steps / lane | wall s | compile s | train s | env-steps/s | est. s | "
             "peak GiB | device | beside |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        lines.append(f"| {r['unit']} | {r['kind']} | {r['lanes'] or '-'} | {num(r['env_steps_per_lane'])} | "
                     f"{num(r['wall_s'])} | {num(r['compile_s'])} | {num(r['train_s'])} | "
                     f"{num(r['env_steps_per_s'], '{:,.0f}')} | {num(r['est_s'])} | {gib(r['device_peak_bytes'])} | "
                     f"{r['device']} | {', '.join(r.get('beside', []))} |")
    total, held = sum(r["wall_s"] or 0 for r in rows) / 60, device_seconds(rows) / 60
    shared = f" ({held:.1f} device minutes: units side by side counted once)" if held < total - 0.05 else ""
    return "\n".join(lines) + f"\n\n{len(rows)} units, {total:.1f} minutes of wall time in all{shared}\n"


__all__ = ["figure_dir", "cost_rows", "cost_table", "device_seconds", "figure_groups", "complete_methods", "finished_train_units", "lanes_of", "lep_summaries",
           "plot", "expected_runs", "config_figures", "missing"]
