"""RESULTS.md: the paper's claims (SPEC section 6) beside ours, regenerated from stored run data.

  python -m lepjax.experiments.results runs/paper RESULTS.md     # or: lepjax results --out runs/paper --path RESULTS.md
  lepjax results --out experiments/results/quick --path RESULTS.md --campaign experiments/results/paper

By default the file goes into the run folder itself (``<out>/RESULTS.md``). An existing results file is
never replaced by one that holds less: a figure it has results for that the new data lacks (or has
only at a smaller preset than ``paper``) makes ``write_results`` refuse, unless ``force``.

Every number comes from a figure's saved statistics (``<fig>_stats.json``, ``fig1_data.npz``); a
figure without data is listed as "not run". Each claim gets a mechanical verdict, so the words cannot
drift from the numbers:
  * speed-up claims ("LEP more than 2x faster"): reproduced if the cluster-bootstrap 95 % CI (over instances) of the
    RMST speed-up lies above the factor, not reproduced if it lies below, else inconclusive;
  * parity (Fig. 5): reproduced if the CI contains 1;
  * "PPO fails": reproduced if PPO solved none of its runs; "converges": every method's mean curve
    crosses the threshold; "tighter final distribution": LEP's final-return IQR < DDPG's;
  * a figure where no run of any method reached the threshold: inconclusive (every claim is relative);
    where only LEP and the DDPG it is compared with both never did, their speed-up and parity
    claims are inconclusive (RMSTs censored at the last step compare nothing), with the final
    returns' P(LEP > DDPG) CI beside them as the evidence there is; the others judged;
  * "LEP barely degrades" (Fig. 7; the paper: "still produces a majority of satisfactory policies"):
    reproduced if more than half of LEP's runs pooled over every h solved;
  * Fig. 1: state-only circular variance > STATE_ONLY_NEAR_UNIFORM and the history-conditioned one at
    k = 1 below half of it (analytic and learned).
"""
import sys
from pathlib import Path

import numpy as np

from lepjax.errors import UserError
from lepjax.io import atomic_write_text, check_writable, load_npz, read_json

NEITHER_SOLVED = "inconclusive (neither LEP nor the DDPG it is compared with reached the threshold)"
NOT_RUN = "not run"  # the "ours" cell of a figure without stored data
PARTIAL_VERDICT = "none: runs still to train"  # a figure drawn with `lepjax plot --partial`
PAPER_SCALE = ("paper", "paper3")  # presets at the paper's scale (the others are small runs)

STATE_ONLY_NEAR_UNIFORM = 0.8  # ours: circular variance 1 = uniform; 0.8 = "near uniform"
# The factor a speed-up CI must clear: "more than 2x" (Figs. 3, 4); "about 2x" (Fig. 6) read as > 1.5x (ours).
SPEEDUP_FACTOR = {"fig3": 2.0, "fig4": 2.0, "fig6": 1.5}
CLAIMS = {
    "fig1": "the state-only mixture is near uniform; conditioning on history focuses it",
    "fig3": "all converge; LEP more than 2x faster than DDPG; PPO slower",
    "fig4": "LEP more than 2x faster than DDPG; PPO fails",
    "fig5": "no gain but no harm (parity); PPO just misses",
    "fig6": "LEP about 2x faster; tighter final distribution; PPO fails",
    "fig7": "LEP barely degrades; DDPG's mean never reaches the threshold",
}


def _ci(d):
    return f"{d['estimate']:.2f} [{d['lo']:.2f}, {d['hi']:.2f}]"


def _final_versus(poi) -> str:
    """LEP's final return against DDPG's by the P(LEP > DDPG) CI: "lower: P(LEP > DDPG) 0.14 [0.04, 0.24]"."""
    word = "higher" if poi["lo"] > 0.5 else "lower" if poi["hi"] < 0.5 else "alike"
    return f"{word}: P(LEP > DDPG) {_ci(poi)}"


def _speed_verdict(sp, factor):
    if sp is None:
        return "no LEP / DDPG pair"
    if sp["lo"] > factor:
        return "reproduced"
    if sp["hi"] < factor:
        return "not reproduced"
    return "inconclusive"


def _is_paper(label: str) -> bool:
    """A method of the paper (DDPG Gaussian / OU, DDPG + LEP, PPO) in the default (Baselines) preset;
    fig 7's labels carry " (pooled)" (over its instances), the Lillicrap row " (lillicrap)"."""
    label = label.removesuffix(" (pooled)")
    return not label.endswith(")") and label.startswith(("DDPG Gaussian", "DDPG OU", "DDPG + LEP", "PPO"))


def _kuka_row(fig, stats):
    paper = {k: r for k, r in stats.items() if _is_paper(k)}
    lep = next((k for k in paper if k.startswith("DDPG + LEP")), None)
    ddpg = [k for k in paper if k.startswith("DDPG") and k != lep]
    sp = stats[lep].get("speedup_rmst") if lep else None
    parts, verdicts = [], []
    for k, r in paper.items():
        parts.append(f"{k}: solved {r['fraction_solved']:.0%}, final IQM {r['final_iqm']['estimate']:.3f}")
    if sp:
        parts.append(f"LEP speed-up (RMST) vs {stats[lep]['vs']}: {_ci(sp)}")
    ppo = paper.get("PPO")
    if all(r["fraction_solved"] == 0 for r in paper.values()):
        return "; ".join(parts), "inconclusive: no run of any method reached the threshold"
    versus = stats.get(stats[lep].get("vs"), {}) if sp else {}
    censored = None
    if sp and stats[lep]["fraction_solved"] == 0 == versus.get("fraction_solved"):
        censored = f"{NEITHER_SOLVED}, final return {_final_versus(stats[lep]['prob_improvement_final'])}"
    if fig in ("fig3", "fig4", "fig6"):
        factor = SPEEDUP_FACTOR[fig]
        verdicts.append(f"speed-up > {factor:g}x: {censored or _speed_verdict(sp, factor)}")
    if fig == "fig5":
        parity = "no LEP / DDPG pair" if sp is None else "reproduced" if sp["lo"] <= 1.0 <= sp["hi"] else "not reproduced"
        verdicts.append(f"parity: {censored or parity}")
    if fig == "fig3":
        conv = all(np.isfinite(r["mean_curve_crossing"]) for r in paper.values())
        verdicts.append(f"all converge: {'reproduced' if conv else 'not reproduced'}")
        if ppo is not None and lep and ddpg:
            slower = ppo["rmst"] > max(stats[lep]["rmst"], min(stats[k]["rmst"] for k in ddpg))
            verdicts.append(f"PPO slower: {'reproduced' if slower else 'not reproduced'}")
    if fig in ("fig4", "fig6") and ppo is not None:
        verdicts.append(f"PPO fails: {'reproduced' if ppo['fraction_solved'] == 0 else 'not reproduced'}")
    if fig == "fig6" and lep and ddpg:
        tight = stats[lep]["final_iqr"] < min(stats[k]["final_iqr"] for k in ddpg)
        verdicts.append(f"tighter final distribution: {'reproduced' if tight else 'not reproduced'}")
    if fig == "fig7" and lep:
        most = stats[lep]["fraction_solved"] > 0.5
        verdicts.append(f"LEP barely degrades (most pooled runs solve): {'reproduced' if most else 'not reproduced'}")
    if fig == "fig7" and ddpg:
        never = all(not np.isfinite(stats[k]["mean_curve_crossing"]) for k in ddpg)
        verdicts.append(f"DDPG mean never reaches the threshold: {'reproduced' if never else 'not reproduced'}")
    return "; ".join(parts), "; ".join(verdicts)


def _versus(c: dict) -> str:
    """Mechanical verdict of LEP against another method: faster / slower / inconclusive by the RMST
    speed-up CI against 1."""
    sp = c["speedup_rmst"]
    return "LEP faster" if sp["lo"] > 1.0 else "LEP slower" if sp["hi"] < 1.0 else "inconclusive"


def _fig_dir(out_root, fig: str, config=None) -> Path:
    """Where ``fig`` is drawn under ``out_root``: ``<out_root>/<fig>``, or, for a campaign ``config``,
    that config's folder there (``collect.figure_dir``: ``paper3`` beside ``paper``)."""
    from lepjax import experiments
    from lepjax.experiments import collect  # noqa: PLC0415

    return experiments.run_dir(fig, out_root) if config is None else collect.figure_dir(out_root, config, fig)


def _partial_note(d: Path) -> str:
    """", partial: N of M runs" for a figure drawn with ``lepjax plot --partial``, else ""."""
    if not (d / "config.json").exists():
        return ""
    cfg = read_json(d / "config.json", "figure config", "rerun lepjax plot with its --out (it rewrites {path})")
    runs, want = cfg.get("runs"), cfg.get("expected_runs")
    n = lambda x: f"{x:,}".replace(",", " ")  # noqa: E731
    return f", partial: {n(runs)} of {n(want)} runs" if runs is not None and want and runs < want else ""


def beyond_rows(out_root, config=None) -> list:
    """Beyond the paper: per figure, LEP against each exploration family the paper did not try (pink
    noise, parameter noise, gSDE), and the Lillicrap-preset row (its LEP against its OU). ``config``:
    read the figures of that campaign config (``_fig_dir``); "fig" then names its preset, and whether the
    figure is partial (drawn with the methods whose runs are all trained, ``collect.complete_methods``)."""
    out = []
    for fig in ("fig3", "fig4", "fig5", "fig6"):
        d = _fig_dir(out_root, fig, config)
        path = d / f"{fig}_stats.json"
        if not path.exists():
            continue
        stats = read_json(path, f"{fig} statistics", f"rerun lepjax plot {fig} --out {out_root} (it rewrites {{path}})")
        label = fig if config is None else f"{fig} ({config.preset}{_partial_note(d)})"
        for lep, r in stats.items():
            if not lep.startswith("DDPG + LEP"):
                continue
            against = list(r.get("beyond", {}).items())
            if lep.endswith("(lillicrap)") and "speedup_rmst" in r:
                against.append((r["vs"], {k: r[k] for k in ("speedup_rmst", "prob_improvement_final")}))
            for other, c in against:
                neither = r.get("fraction_solved") == 0 == stats.get(other, {}).get("fraction_solved")
                verdict = (f"inconclusive (neither reached the threshold), final return "
                           f"{_final_versus(c['prob_improvement_final'])}" if neither else _versus(c))
                out.append({"fig": label, "lep": lep, "other": other, "speedup": _ci(c["speedup_rmst"]),
                            "poi": _ci(c["prob_improvement_final"]), "verdict": verdict})
    return out


def _fig1_row(d):
    so = float(d["state_only_var_mean"])
    an, ls = d["analytic_var_mean"], d["lstm_var_mean"]
    k1 = int(np.argmax(d["history_lengths"] >= 1))
    ok = (float(an[0]) > STATE_ONLY_NEAR_UNIFORM and so > STATE_ONLY_NEAR_UNIFORM
          and an[k1] < 0.5 * an[0] and ls[k1] < 0.5 * so)
    ours = (f"circular variance state-only {float(an[0]):.2f} (analytic) / {so:.2f} (learned h=1); "
            f"k={int(d['history_lengths'][k1])}: {float(an[k1]):.3f} (analytic) / {float(ls[k1]):.3f} (LSTM)")
    return ours, "reproduced" if ok else "not reproduced"


PAPER_CAMPAIGN = "experiments/results/paper"  # where the paper-scale units are committed (docs/campaign.md)


def campaign_lines(results, preset: str = "paper", shown=None) -> list:
    """Markdown lines on the ``preset`` campaign in ``results`` while its figures are not all drawn:
    each unit's state and device, and per (figure, task, method) of its finished train units the runs,
    how many were at or above the task's threshold at their last evaluation, and the mean final normalised
    return; then the table of its pilots (``pilots.table``), if any, and the row of each figure drawn
    there so far (``rows``; a partial one has no verdict). [] where ``results`` holds no finished unit
    of it. ``shown``: the config of a campaign of the same folder whose lines come before (``paper``
    before ``paper3``): the units they share are counted, not tabled again, and the pilots and figures
    are left to its lines."""
    from lepjax.experiments import campaign
    from lepjax.runtime import records

    units_root = Path(results) / "units"
    if not units_root.is_dir():
        return []
    config = campaign.resolve_config(results, preset)  # as recorded there, with its --set
    states = campaign.status(results, config)
    if not any(r["state"] == "done" for r in states):
        return []
    before = set() if shown is None else {u.name for u in campaign.plan(shown)}
    own = [r for r in states if r["name"] not in before]
    done = sum(r["state"] == "done" for r in states)
    left = sum(r["est_s"] for r in states if r["state"] != "done") / 60
    if shown is None:
        lines = ["", f"## The paper-scale campaign so far (`{results}`, preset `{preset}`)", "",
                 f"{done} of {len(states)} units done; the figures are drawn once all their runs are trained "
                 "(by units or pilots; `lepjax plot FIG --partial` draws them before).", ""]
    else:
        lines = ["", f"## The `{preset}` campaign so far (`{results}`, the same folder)", "",
                 f"{done} of {len(states)} units done, {len(states) - len(own)} of them shared with `{shown.preset}` "
                 f"(above); about {left:.0f} estimated H100 minutes left (`lepjax campaign status {results} "
                 f"--preset {preset}`). Its figures are drawn once all its runs are trained; before, `lepjax plot all "
                 f"--out {results} --partial` draws them with the methods whose runs are all trained.", ""]
    lines += ["| unit | state | device | wall s |", "|---|---|---|---:|"]
    lines += [f"| {r['name']} | {r['state']} | {r.get('device', '') or ''} | "
              f"{'' if r.get('wall_s') is None else round(r['wall_s'])} |" for r in own]
    groups = {}
    for u in campaign.plan(config):
        if u.kind != "train" or u.name in before or not records.is_done(units_root, u.name):
            continue
        curves = load_npz(units_root / u.name / "curves.npz", f"unit {u.name} curves",
                          f"delete {units_root / u.name} and rerun the campaign to retrain it")
        for i, ln in enumerate(u.lanes):
            g = groups.setdefault((ln.fig, ln.task, ln.group), [])
            g.append((bool(curves["solved"][i]), float(curves["final_normalised"][i])))
    if groups:
        whose = "" if shown is None else f" of `{preset}` beyond `{shown.preset}`'s: its other seeds and methods"
        lines += ["", f"Runs of the finished train units{whose} (one run per task instance and seed; `pipe`: the "
                  "continuous-learning pipeline's policies):", "",
                  "| fig | task | method | runs | at threshold (last evaluation) | final normalised, mean |",
                  "|---|---|---|---:|---:|---:|"]
        for (fig, task, group), runs in sorted(groups.items()):
            solved = sum(r[0] for r in runs)
            lines.append(f"| {fig} | {task} | {group} | {len(runs)} | {solved} ({solved / len(runs):.0%}) | "
                         f"{np.mean([r[1] for r in runs]):.3f} |")
    from lepjax.experiments import pilots  # noqa: PLC0415

    if shown is None and pilots.finished(results, config):
        body = pilots.table(results, config).splitlines()[1:]  # its own title off
        lines += ["", f"### Pilots (`{pilots.root(results).parent}`)", *body]
    drawn = [r for r in rows(results, allow_empty=True, config=config) if r["ours"] != NOT_RUN]
    if drawn:
        lines += ["", f"### Figures drawn so far (`lepjax plot FIG --out {results}`, `--partial` before all runs are "
                  "trained)", "", "| fig | ours | verdict |", "|---|---|---|"]
        lines += [f"| [{r['fig']}]({r['figure']}) | {r['ours']} | {r['verdict']} |" for r in drawn]
    return lines


STRONGER = ("paper3",)
"""Presets a paper-scale results folder may hold beside ``paper``, reported after it (``write_results``)."""


def stronger_configs(campaign) -> list:
    """The configs of the ``STRONGER`` presets a campaign folder records beside ``paper`` (as recorded,
    with their --set), reported after it; [] without ``paper``."""
    from lepjax.experiments.campaign_plan import recorded_configs, resolve_config  # noqa: PLC0415

    if not (Path(campaign) / "campaign.json").exists():
        return []
    recorded = {c.preset for c in recorded_configs(campaign)}
    return [resolve_config(campaign, p) for p in STRONGER if p in recorded and "paper" in recorded]


def _check_out(out_root) -> None:
    if not Path(out_root).is_dir():
        raise UserError(f"--out {out_root}: no such folder; give the --out folder of a `lepjax reproduce` run "
                        "(e.g. runs/quick)")


def rows(out_root, allow_empty: bool = False, config=None) -> list:
    """One row per figure from the stored data under ``out_root`` (``config``: that campaign config's
    figures there, ``_fig_dir``); UserError if it is not a folder or (unless ``allow_empty``) holds no
    figure's results."""
    from lepjax import experiments

    _check_out(out_root)
    out = []
    for fig in experiments.FIGURES:
        d = _fig_dir(out_root, fig, config) if fig != "fig1" else experiments.run_dir(fig, out_root)
        preset, cfg = "?", {}
        if (d / "config.json").exists():
            cfg = read_json(d / "config.json", f"{fig} config", f"rerun lepjax reproduce {fig} --out {out_root} "
                            "(it rewrites {path})")
            preset = cfg.get("config", {}).get("preset", "?")
        ours, verdict = NOT_RUN, "-"
        if fig == "fig1":
            path = d / "fig1_data.npz"
            if path.exists():
                ours, verdict = _fig1_row(load_npz(path, "fig1 data", "delete {path} and rerun lepjax reproduce fig1"))
        else:
            path = d / f"{fig}_stats.json"
            if path.exists():
                ours, verdict = _kuka_row(fig, read_json(path, f"{fig} statistics",
                                                         f"rerun lepjax plot {fig} --out {out_root} (it rewrites {{path}})"))
                runs, want = cfg.get("runs"), cfg.get("expected_runs")
                if runs is not None and want is not None and runs < want:  # drawn with `lepjax plot --partial`
                    out_ = cfg.get("methods_left_out")
                    left = f"; left out until all their runs are trained: {', '.join(out_)}" if out_ else ""
                    ours, verdict = f"PARTIAL ({runs} of {want} runs{left}): {ours}", PARTIAL_VERDICT
        out.append({"fig": fig, "claim": CLAIMS[fig], "ours": ours, "verdict": verdict, "preset": preset,
                    "figure": str(d / f"{fig}.png")})
    if not allow_empty and all(r["ours"] == NOT_RUN for r in out):
        raise UserError(f"--out {out_root}: no figure has results there (no <fig>_stats.json or fig1_data.npz); "
                        f"run `lepjax reproduce FIG --out {out_root}` first, or give the folder that has them")
    return out


def held_results(text: str) -> dict:
    """{fig: preset} of the figures a RESULTS.md text has results for (rows whose "ours" is not "not run")."""
    held = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if len(cells) == 5 and cells[0][3:].isdigit() and cells[0].startswith("fig") and cells[3] != NOT_RUN:
            held[cells[0]] = cells[2]
    return held


def lost_results(old_text: str, table: list) -> list:
    """The figures ``old_text`` (a RESULTS.md) has results for that ``table`` (``rows``) would drop:
    no data now, or paper-preset results replaced by a smaller preset."""
    new = {r["fig"]: r["preset"] for r in table if r["ours"] != NOT_RUN}
    return [f for f, preset in held_results(old_text).items()
            if f not in new or (preset in PAPER_SCALE and new[f] not in PAPER_SCALE)]


def default_path(out_root) -> Path:
    """Where ``lepjax results`` writes without --path: the run folder's own RESULTS.md."""
    return Path(out_root) / "RESULTS.md"


def diagnosis_lines(results) -> list:
    """Markdown lines with each report ``experiments/diagnose_policies.py`` wrote into
    ``results/diagnosis/`` (its title one level down), [] if none."""
    reports = sorted((Path(results) / "diagnosis").glob("*.md"))
    if not reports:
        return []
    lines = ["", f"## What the trained policies do (`experiments/diagnose_policies.py`, `{results}/diagnosis/`)"]
    for path in reports:
        text = path.read_text().strip().splitlines()
        lines += ["", "#" + text[0] if text and text[0].startswith("# ") else f"### {path.name}", *text[1:]]
    return lines


def _with_stronger(table: list, full: dict) -> list:
    """``table`` (``rows``) with each row of ``full`` ({fig: row} of a stronger preset's figures drawn from
    all their runs) after its figure's paper-scale row, or in place of a smaller preset's row or a missing one."""
    out = []
    for r in table:
        if r["fig"] not in full or (r["preset"] in PAPER_SCALE and r["ours"] != NOT_RUN):
            out.append(r)
        if r["fig"] in full:
            out.append(full[r["fig"]])
    return out


def write_results(out_root, path=None, force: bool = False, campaign=None) -> str:
    """Write the results table of ``out_root`` to ``path`` (default ``default_path``) and return it,
    with ``campaign_lines(campaign)`` (a paper-scale results folder) after it if given. Refuses
    (UserError) to replace a file that holds results the new table would lose, unless ``force``."""
    from lepjax.io import git_commit

    path = Path(path) if path is not None else default_path(out_root)
    _check_out(out_root)
    check_writable(path, "--path", kind="file")
    if campaign is not None and not (Path(campaign) / "units").is_dir():
        raise UserError(f"--campaign {campaign}: no units/ folder there; give a campaign's results folder "
                        f"(e.g. {PAPER_CAMPAIGN})")
    table = rows(out_root)
    if campaign is not None:  # a figure the campaign has drawn from all its runs replaces the small run's row
        done = {r["fig"]: r for r in rows(campaign, allow_empty=True)
                if r["ours"] != NOT_RUN and r["verdict"] != PARTIAL_VERDICT and r["preset"] in PAPER_SCALE}
        table = [done.get(r["fig"], r) for r in table]
    stronger = [] if campaign is None else stronger_configs(campaign)
    for cfg in stronger:
        table = _with_stronger(table, {r["fig"]: r for r in rows(campaign, allow_empty=True, config=cfg)
                                       if r["fig"] != "fig1" and r["ours"] != NOT_RUN and r["verdict"] != PARTIAL_VERDICT})
    if path.exists() and not force:
        lost = lost_results(path.read_text(encoding="utf-8", errors="replace"), table)
        if lost:
            raise UserError(f"--path {path} holds results for {', '.join(lost)} that --out {out_root} lacks (or has only "
                            "at a smaller preset); writing would lose them. Give --out the folder they came from, "
                            "another --path, or --force")
    lines = ["# Results: the paper's claims beside ours", "",
             f"Generated by `lepjax results --out {out_root} --path {path}{'' if campaign is None else ' --campaign ' + str(campaign)}` "
             f"from the stored run data under `{out_root}`"
             f"{'' if campaign is None else f' and, for each figure drawn there from all its runs, `{campaign}`'}"
             f"{''.join(f', and after it the row of `{c.preset}` where it drew a figure from all its runs' for c in stronger)} "
             f"(lepjax commit {git_commit()}). Verdicts are mechanical (rules in "
             "`lepjax/experiments/results.py`); CIs are 95 % cluster-bootstrap intervals over task instances.", "",
             "| fig | paper's claim | preset | ours | verdict |", "|---|---|---|---|---|"]
    for r in table:
        ours = r["ours"] if r["ours"] == NOT_RUN else f"[figure]({r['figure']}): {r['ours']}"
        lines.append(f"| {r['fig']} | {r['claim']} | {r['preset']} | {ours} | {r['verdict']} |")
    extra = beyond_rows(out_root) + ([] if campaign is None else beyond_rows(campaign))
    extra += [r for cfg in stronger for r in beyond_rows(campaign, config=cfg)]
    if extra:
        lines += ["", "## Beyond the paper: does LEP beat pink noise, parameter noise and gSDE?", "",
                  "RMST speed-up of LEP over each (> 1: LEP reaches the threshold sooner) and P(LEP > it) of the "
                  "final return, 95 % cluster-bootstrap CIs over instances; verdict by the speed-up CI against 1. "
                  "A partial figure compares only methods whose runs are all trained, so its rows are final for "
                  "them; its other methods come when their units have run.", "",
                  "| fig | LEP | against | speed-up [CI] | P(LEP better final) [CI] | verdict |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['fig']} | {r['lep']} | {r['other']} | {r['speedup']} | {r['poi']} | {r['verdict']} |"
                  for r in extra]
    small = sorted({r["preset"] for r in table if r["preset"] not in PAPER_SCALE + ("?",)})
    if small:
        lines += ["", f"**Not paper-scale:** rows of preset(s) {small} come from small runs (few instances, one seed, "
                  "short training); their verdicts say what those runs show, not whether the paper's claim holds. "
                  "The paper-scale rows come from `lepjax campaign run experiments/results/paper --preset paper` (a GPU), then this command."]
    if campaign is not None and Path(campaign).resolve() != Path(out_root).resolve():
        lines += campaign_lines(campaign)
        from lepjax.experiments.campaign_plan import resolve_config  # noqa: PLC0415

        for cfg in stronger:
            lines += campaign_lines(campaign, cfg.preset, shown=resolve_config(campaign, "paper"))
    if campaign is not None:
        lines += diagnosis_lines(campaign)
    text = "\n".join(lines) + "\n"
    atomic_write_text(path, text)
    return text


if __name__ == "__main__":
    try:
        print(write_results(sys.argv[1] if len(sys.argv) > 1 else "runs/paper",
                            sys.argv[2] if len(sys.argv) > 2 else None,
                            campaign=sys.argv[3] if len(sys.argv) > 3 else None))
    except ValueError as e:
        sys.exit(f"results: error: {e}")
