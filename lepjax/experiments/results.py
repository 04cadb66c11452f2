"""RESULTS.md: the paper's claims (SPEC section 6) beside ours, regenerated from stored run data.

  python -m lepjax.experiments.results runs/paper RESULTS.md     # or: lepjax results --out runs/paper --path RESULTS.md

By default the file goes into the run folder itself (``<out>/RESULTS.md``). An existing results file is
never replaced by one that holds less: a figure it has results for that the new data lacks (or has
only at a smaller preset than ``paper``) makes ``write_results`` refuse, unless ``force``.

Every number comes from a figure's saved statistics (``<fig>_stats.json``, ``fig1_data.npz``); a
figure without data is listed as "not run". Each claim gets a mechanical verdict, so the words cannot
drift from the numbers:
  * speed-up claims ("LEP more than 2x faster"): reproduced if the stratified bootstrap 95 % CI of the
    RMST speed-up lies above the factor, not reproduced if it lies below, else inconclusive;
  * parity (Fig. 5): reproduced if the CI contains 1;
  * "PPO fails": reproduced if PPO solved none of its runs; "converges": every method's mean curve
    crosses the threshold; "tighter final distribution": LEP's final-return IQR < DDPG's;
  * a figure where no run of any method reached the threshold: inconclusive (every claim is relative);
  * Fig. 1: state-only circular variance > STATE_ONLY_NEAR_UNIFORM and the history-conditioned one at
    k = 1 below half of it (analytic and learned).
"""
import sys
from pathlib import Path

import numpy as np

from lepjax.errors import UserError
from lepjax.io import atomic_write_text, check_writable, load_npz, read_json

NOT_RUN = "not run"  # the "ours" cell of a figure without stored data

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


def _speed_verdict(sp, factor):
    if sp is None:
        return "no LEP / DDPG pair"
    if sp["lo"] > factor:
        return "reproduced"
    if sp["hi"] < factor:
        return "not reproduced"
    return "inconclusive"


def _kuka_row(fig, stats):
    lep = next((k for k in stats if k.startswith("DDPG + LEP")), None)
    ddpg = [k for k in stats if k.startswith("DDPG") and k != lep]
    sp = stats[lep].get("speedup_rmst") if lep else None
    parts, verdicts = [], []
    for k, r in stats.items():
        parts.append(f"{k}: solved {r['fraction_solved']:.0%}, final IQM {r['final_iqm']['estimate']:.3f}")
    if sp:
        parts.append(f"LEP speed-up (RMST) vs {stats[lep]['vs']}: {_ci(sp)}")
    ppo = stats.get("PPO")
    if all(r["fraction_solved"] == 0 for r in stats.values()):
        return "; ".join(parts), "inconclusive: no run of any method reached the threshold"
    if fig in ("fig3", "fig4", "fig6"):
        factor = SPEEDUP_FACTOR[fig]
        verdicts.append(f"speed-up > {factor:g}x: {_speed_verdict(sp, factor)}")
    if fig == "fig5":
        verdicts.append("parity: " + ("no LEP / DDPG pair" if sp is None else
                                      "reproduced" if sp["lo"] <= 1.0 <= sp["hi"] else "not reproduced"))
    if fig == "fig3":
        conv = all(np.isfinite(r["mean_curve_crossing"]) for r in stats.values())
        verdicts.append(f"all converge: {'reproduced' if conv else 'not reproduced'}")
    if fig in ("fig4", "fig6") and ppo is not None:
        verdicts.append(f"PPO fails: {'reproduced' if ppo['fraction_solved'] == 0 else 'not reproduced'}")
    if fig == "fig6" and lep and ddpg:
        tight = stats[lep]["final_iqr"] < min(stats[k]["final_iqr"] for k in ddpg)
        verdicts.append(f"tighter final distribution: {'reproduced' if tight else 'not reproduced'}")
    if fig == "fig7" and ddpg:
        never = all(not np.isfinite(stats[k]["mean_curve_crossing"]) for k in ddpg)
        verdicts.append(f"DDPG mean never reaches the threshold: {'reproduced' if never else 'not reproduced'}")
    return "; ".join(parts), "; ".join(verdicts)


def _fig1_row(d):
    so = float(d["state_only_var_mean"])
    an, ls = d["analytic_var_mean"], d["lstm_var_mean"]
    k1 = int(np.argmax(d["history_lengths"] >= 1))
    ok = (float(an[0]) > STATE_ONLY_NEAR_UNIFORM and so > STATE_ONLY_NEAR_UNIFORM
          and an[k1] < 0.5 * an[0] and ls[k1] < 0.5 * so)
    ours = (f"circular variance state-only {float(an[0]):.2f} (analytic) / {so:.2f} (learned h=1); "
            f"k={int(d['history_lengths'][k1])}: {float(an[k1]):.3f} (analytic) / {float(ls[k1]):.3f} (LSTM)")
    return ours, "reproduced" if ok else "not reproduced"


def _check_out(out_root) -> None:
    if not Path(out_root).is_dir():
        raise UserError(f"--out {out_root}: no such folder; give the --out folder of a `lepjax reproduce` run "
                        "(e.g. runs/quick)")


def rows(out_root) -> list:
    """One row per figure from the stored data under ``out_root``; UserError if it is not a folder or
    holds no figure's results."""
    from lepjax import experiments

    _check_out(out_root)
    out = []
    for fig in experiments.FIGURES:
        d = experiments.run_dir(fig, out_root)
        preset = "?"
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
        out.append({"fig": fig, "claim": CLAIMS[fig], "ours": ours, "verdict": verdict, "preset": preset,
                    "figure": str(d / f"{fig}.png")})
    if all(r["ours"] == NOT_RUN for r in out):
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
            if f not in new or (preset == "paper" and new[f] != "paper")]


def default_path(out_root) -> Path:
    """Where ``lepjax results`` writes without --path: the run folder's own RESULTS.md."""
    return Path(out_root) / "RESULTS.md"


def write_results(out_root, path=None, force: bool = False) -> str:
    """Write the results table of ``out_root`` to ``path`` (default ``default_path``) and return it.
    Refuses (UserError) to replace a file that holds results the new table would lose, unless ``force``."""
    from lepjax.io import git_commit

    path = Path(path) if path is not None else default_path(out_root)
    _check_out(out_root)
    check_writable(path, "--path", kind="file")
    table = rows(out_root)
    if path.exists() and not force:
        lost = lost_results(path.read_text(encoding="utf-8", errors="replace"), table)
        if lost:
            raise UserError(f"--path {path} holds results for {', '.join(lost)} that --out {out_root} lacks (or has only "
                            "at a smaller preset); writing would lose them. Give --out the folder they came from, "
                            "another --path, or --force")
    lines = ["# Results: the paper's claims beside ours", "",
             f"Generated by `python -m lepjax.experiments.results {out_root} {path}` from the stored run "
             f"data under `{out_root}` (lepjax commit {git_commit()}). Verdicts are mechanical (rules in "
             "`lepjax/experiments/results.py`); CIs are stratified (by instance) bootstrap 95 % intervals.", "",
             "| fig | paper's claim | preset | ours | verdict |", "|---|---|---|---|---|"]
    for r in table:
        lines.append(f"| {r['fig']} | {r['claim']} | {r['preset']} | {r['ours']} | {r['verdict']} |")
    small = sorted({r["preset"] for r in table if r["preset"] not in ("paper", "?")})
    if small:
        lines += ["", f"**Not paper-scale:** rows of preset(s) {small} come from small runs (few instances, one seed, "
                  "short training); their verdicts say what those runs show, not whether the paper's claim holds. "
                  "The paper-scale rows need `lepjax reproduce all --preset paper` (a GPU), then this command."]
    text = "\n".join(lines) + "\n"
    atomic_write_text(path, text)
    return text


if __name__ == "__main__":
    try:
        print(write_results(sys.argv[1] if len(sys.argv) > 1 else "runs/paper",
                            sys.argv[2] if len(sys.argv) > 2 else None))
    except ValueError as e:
        sys.exit(f"results: error: {e}")
