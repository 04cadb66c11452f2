"""RESULTS.md's rows: which methods count as the paper's, and the mechanical verdicts."""
import math

from lepjax.experiments import results


def _ci(estimate, lo, hi):
    return {"estimate": estimate, "lo": lo, "hi": hi}


def _row(solved, crossing, rmst, iqr=0.1, speedup=None, vs=None, poi=(0.5, 0.3, 0.7)):
    r = {"fraction_solved": solved, "final_iqm": {"estimate": 0.8, "lo": 0.7, "hi": 0.9},
         "mean_curve_crossing": crossing, "rmst": rmst, "final_iqr": iqr}
    if speedup:
        r.update(speedup_rmst=_ci(*speedup), vs=vs, prob_improvement_final=_ci(*poi))
    return r


def test_fig3_verdicts_from_the_speedup_ci_convergence_and_ppo():
    stats = {"DDPG Gaussian sigma=0.2": _row(1.0, 40_000, 50_000),
             "DDPG + LEP h25": _row(1.0, 15_000, 20_000, speedup=(2.5, 2.2, 2.9), vs="DDPG Gaussian sigma=0.2"),
             "PPO": _row(0.5, math.inf, 90_000),
             "DDPG + LEP h25 (lillicrap)": _row(0.0, math.inf, 100_000)}  # not a paper method: not in the row
    ours, verdict = results._kuka_row("fig3", stats)
    assert "lillicrap" not in ours and "LEP speed-up (RMST) vs DDPG Gaussian sigma=0.2: 2.50 [2.20, 2.90]" in ours
    assert verdict == "speed-up > 2x: reproduced; all converge: not reproduced; PPO slower: reproduced"
    stats["DDPG + LEP h25"]["speedup_rmst"] = {"estimate": 1.5, "lo": 0.9, "hi": 1.9}
    assert results._kuka_row("fig3", stats)[1].startswith("speed-up > 2x: not reproduced")


def test_speedup_and_parity_are_inconclusive_where_neither_lep_nor_its_ddpg_solved():
    """Both arms censored at the last step give an RMST ratio of exactly 1: no evidence of parity or of
    a missing speed-up; the final returns' comparison is named beside it. PPO's claim is still judged."""
    stats = {"DDPG Gaussian sigma=0.5": _row(0.0, math.inf, 1_024_000),
             "DDPG + LEP h100": _row(0.0, math.inf, 1_024_000, speedup=(1.0, 1.0, 1.0), vs="DDPG Gaussian sigma=0.5"),
             "PPO": _row(0.67, 819_200, 742_400)}
    alike = f"{results.NEITHER_SOLVED}, final return alike: P(LEP > DDPG) 0.50 [0.30, 0.70]"
    assert results._kuka_row("fig4", stats)[1] == f"speed-up > 2x: {alike}; PPO fails: not reproduced"
    assert results._kuka_row("fig5", stats)[1] == f"parity: {alike}"
    stats["DDPG + LEP h100"]["prob_improvement_final"] = _ci(0.14, 0.04, 0.24)
    assert results._kuka_row("fig6", stats)[1].startswith(
        f"speed-up > 1.5x: {results.NEITHER_SOLVED}, final return lower: P(LEP > DDPG) 0.14 [0.04, 0.24];")
    stats["DDPG + LEP h100"]["prob_improvement_final"] = _ci(0.7, 0.55, 0.85)
    assert "final return higher: P(LEP > DDPG) 0.70 [0.55, 0.85]" in results._kuka_row("fig5", stats)[1]
    stats["DDPG Gaussian sigma=0.5"]["fraction_solved"] = 0.5  # DDPG solved some: LEP's zero counts
    assert results._kuka_row("fig4", stats)[1].startswith("speed-up > 2x: not reproduced")
    assert results._kuka_row("fig5", stats)[1] == "parity: reproduced"


def test_fig7_pooled_methods_are_the_papers():
    stats = {"DDPG Gaussian (pooled)": _row(0.2, math.inf, 90_000),
             "DDPG + LEP (pooled)": _row(0.8, 30_000, 40_000, speedup=(2.0, 1.5, 2.6), vs="DDPG Gaussian (pooled)"),
             "DDPG OU (lillicrap, pooled)": _row(0.9, 30_000, 40_000),  # not a paper method: not in the row
             "PPO (pooled)": _row(0.0, math.inf, 102_400)}
    ours, verdict = results._kuka_row("fig7", stats)
    assert ours.startswith("DDPG Gaussian (pooled): solved 20%") and "PPO (pooled)" in ours and "lillicrap" not in ours
    assert verdict == ("LEP barely degrades (most pooled runs solve): reproduced; "
                       "DDPG mean never reaches the threshold: reproduced")
    stats["DDPG + LEP (pooled)"]["fraction_solved"] = 0.5
    assert results._kuka_row("fig7", stats)[1].startswith("LEP barely degrades (most pooled runs solve): not reproduced")
    nobody = {k: _row(0.0, math.inf, 102_400) for k in stats}
    assert results._kuka_row("fig7", nobody)[1] == "inconclusive: no run of any method reached the threshold"


def test_campaign_lines_count_the_runs_of_the_finished_paper_units(tmp_path):
    import numpy as np

    from lepjax.experiments import campaign
    from lepjax.runtime import records

    assert results.campaign_lines(tmp_path) == []  # no units there
    root = results.PAPER_CAMPAIGN
    lines = results.campaign_lines(root)
    assert lines, f"{root} holds committed paper units"
    cfg = campaign.resolve_config(root, "paper")  # the split into units that folder records
    done = [u for u in campaign.plan(cfg) if records.is_done(f"{root}/units", u.name)]
    assert f"{len(done)} of {len(campaign.plan(cfg))} units done" in "\n".join(lines)
    runs = {}  # (fig, task, group) -> [(solved, final)], over every finished train unit
    for u in (u for u in done if u.kind == "train"):
        curves = records.load_npz(f"{root}/units/{u.name}/curves.npz")
        for i, ln in enumerate(u.lanes):
            runs.setdefault((ln.fig, ln.task, ln.group), []).append((curves["solved"][i], curves["final_normalised"][i]))
    for (fig, task, group), r in runs.items():
        row = next(x for x in lines if x.startswith(f"| {fig} | {task} | {group} |"))
        n, k = len(r), int(sum(x[0] for x in r))
        assert f"| {n} | {k} ({k / n:.0%}) | {np.mean([x[1] for x in r]):.3f} |" in row, row


def test_paper3_lines_table_only_its_own_units_and_count_the_shared_ones():
    """The ``paper3`` section of the paper folder (``shown``: the ``paper`` config above it) tables the
    units ``paper`` lacks, counts the shared ones, gives the estimated minutes left, and pools the runs
    of its own finished units only (its seeds 1 and 2 of LEP and PPO beside ``paper``'s seed 0)."""
    import numpy as np

    from lepjax.experiments import campaign
    from lepjax.runtime import records

    root = results.PAPER_CAMPAIGN
    paper, p3 = campaign.resolve_config(root, "paper"), campaign.resolve_config(root, "paper3")
    shared = {u.name for u in campaign.plan(paper)}
    own = [u for u in campaign.plan(p3) if u.name not in shared]
    lines = results.campaign_lines(root, "paper3", shown=paper)
    text = "\n".join(lines)
    states = campaign.status(root, p3)
    done = sum(r["state"] == "done" for r in states)
    left = sum(r["est_s"] for r in states if r["state"] != "done") / 60
    assert f"{done} of {len(states)} units done, {len(shared)} of them shared with `paper`" in text
    assert f"about {left:.0f} estimated H100 minutes left" in text
    tabled = [x.split(" | ")[0][2:] for x in lines if x.startswith("| ") and x.count(" | ") == 3
              and not x.startswith("| unit |")]
    assert tabled == [u.name for u in own]
    runs = {}
    for u in (u for u in own if u.kind == "train" and records.is_done(f"{root}/units", u.name)):
        curves = records.load_npz(f"{root}/units/{u.name}/curves.npz")
        for i, ln in enumerate(u.lanes):
            runs.setdefault((ln.fig, ln.task, ln.group), []).append((curves["solved"][i], curves["final_normalised"][i]))
    assert runs, f"{root} holds committed paper3 units"
    got = [x for x in lines if x.startswith("| fig") and not x.startswith("| fig |")]
    assert len(got) == len(runs)
    for (fig, task, group), r in runs.items():
        row = next(x for x in got if x.startswith(f"| {fig} | {task} | {group} |"))
        n, k = len(r), int(sum(x[0] for x in r))
        assert row.endswith(f"| {n} | {k} ({k / n:.0%}) | {np.mean([x[1] for x in r]):.3f} |"), row
    assert not any(x.startswith("### Pilots") for x in lines)  # pilots are paper's lines; its figures its own:
    fig_rows = [x for x in lines if x.startswith("| [fig")]
    assert all(f"({root}/{campaign.config_key(p3)}/fig" in x for x in fig_rows), fig_rows


def test_campaign_lines_give_each_drawn_figure_its_row_and_a_partial_one_no_verdict(tmp_path):
    """A figure drawn in the campaign's folder (here: stored statistics of fig 3 drawn from 40 of its 90
    runs) gets its row after the units' and pilots' tables: PARTIAL, with no verdict."""
    import json
    import shutil

    root = tmp_path / "paper"
    shutil.copytree(results.PAPER_CAMPAIGN, root, ignore=shutil.ignore_patterns("fig[0-9]"))
    assert not any("Figures drawn so far" in x for x in results.campaign_lines(root))
    stats = {"DDPG Gaussian sigma=0.2": _row(0.67, 870_400, 793_600),
             "DDPG + LEP h10": _row(0.83, 563_200, 571_733, speedup=(1.39, 0.94, 2.0), vs="DDPG Gaussian sigma=0.2"),
             "PPO": _row(1.0, 102_400, 93_867)}
    (root / "fig3").mkdir()
    (root / "fig3" / "fig3_stats.json").write_text(json.dumps(stats))
    (root / "fig3" / "config.json").write_text(json.dumps({"config": {"preset": "paper"}, "runs": 40, "expected_runs": 90}))
    lines = results.campaign_lines(root)
    head = lines.index(next(x for x in lines if x.startswith("### Figures drawn so far")))
    assert lines[head + 2:head + 4] == ["| fig | ours | verdict |", "|---|---|---|"]
    row = lines[head + 4]
    assert row.startswith(f"| [fig3]({root / 'fig3' / 'fig3.png'}) | PARTIAL (40 of 90 runs): DDPG Gaussian sigma=0.2: solved 67%")
    assert "LEP speed-up (RMST) vs DDPG Gaussian sigma=0.2: 1.39 [0.94, 2.00]" in row
    assert row.endswith("| none: runs still to train |") and len(lines) == head + 5


def test_a_figure_the_campaign_drew_from_all_its_runs_replaces_the_small_runs_row(tmp_path):
    """RESULTS.md's claims table takes a figure's row from the paper-scale campaign once that figure is
    drawn there from all its runs; a partial one leaves the small run's row in the table."""
    import json
    import shutil

    root, quick = tmp_path / "paper", tmp_path / "quick"
    shutil.copytree(results.PAPER_CAMPAIGN, root, ignore=shutil.ignore_patterns("fig[0-9]"))
    small = {"DDPG Gaussian sigma=0.2": _row(0.0, math.inf, 102_400),
             "DDPG + LEP h25": _row(0.0, math.inf, 102_400, speedup=(1.0, 1.0, 1.0), vs="DDPG Gaussian sigma=0.2"),
             "PPO": _row(0.5, 51_200, 80_000)}
    big = {"DDPG Gaussian sigma=0.3": _row(0.5, 870_400, 836_267),
           "DDPG + LEP h10": _row(0.83, 460_800, 571_733, speedup=(1.46, 1.13, 1.94), vs="DDPG Gaussian sigma=0.3"),
           "PPO": _row(1.0, 102_400, 93_867)}
    for folder, preset, runs in ((quick, "quick", {"fig3": 6, "fig4": 6}), (root, "paper", {"fig3": 90, "fig4": 40})):
        for fig, n in runs.items():
            (folder / fig).mkdir(parents=True)
            (folder / fig / f"{fig}_stats.json").write_text(json.dumps(big if preset == "paper" else small))
            (folder / fig / "config.json").write_text(json.dumps({"config": {"preset": preset}, "runs": n,
                                                                   "expected_runs": 90 if preset == "paper" else n}))
    text = results.write_results(quick, tmp_path / "RESULTS.md", campaign=root)
    fig3 = next(x for x in text.splitlines() if x.startswith("| fig3 |"))
    fig4 = next(x for x in text.splitlines() if x.startswith("| fig4 |"))
    assert f"| paper | [figure]({root / 'fig3' / 'fig3.png'}): DDPG Gaussian sigma=0.3: solved 50%" in fig3
    assert fig3.endswith("| speed-up > 2x: not reproduced; all converge: reproduced; PPO slower: not reproduced |")
    assert f"| quick | [figure]({quick / 'fig4' / 'fig4.png'}): DDPG Gaussian sigma=0.2: solved 0%" in fig4
    assert results.held_results(text) == {"fig3": "paper", "fig4": "quick"}
    heads = [x for x in text.splitlines() if x.startswith("## The ")]  # paper3's progress after paper's
    assert heads[:2] == [f"## The paper-scale campaign so far (`{root}`, preset `paper`)",
                         f"## The `paper3` campaign so far (`{root}`, the same folder)"]


def test_a_partial_figure_keeps_only_the_methods_whose_runs_are_all_trained():
    """``collect.complete_methods`` on paper3's fig 3: a method with one run short is left out, the LEP
    h groups count as one method (one h short drops every h: the best h is chosen among them), a
    Lillicrap method apart from the Baselines one, and a method with no run at all is named too."""
    import collections

    import numpy as np

    from lepjax.experiments import collect, configs
    from lepjax.experiments import lanes as LN

    cfg = configs.preset("paper3")
    want = collections.Counter(ln.group for ln in LN.figure_lanes(cfg) if ln.fig == "fig3")
    groups = {g: {"curve": np.zeros((n, 3))} for g, n in want.items()}
    kept, left = collect.complete_methods(cfg, "fig3", groups)
    assert kept == groups and left == []
    groups["ddpg_pink"] = {"curve": np.zeros((want["ddpg_pink"] - 1, 3))}
    groups["lep_h50"] = {"curve": np.zeros((want["lep_h50"] - 1, 3))}
    del groups["ddpg_param_noise"]
    kept, left = collect.complete_methods(cfg, "fig3", groups)
    assert left == ["ddpg_param_noise", "ddpg_pink", "lep"]
    assert sorted(kept) == sorted(g for g in want if g not in ("ddpg_pink", "ddpg_param_noise")
                                  and not g.startswith("lep_h"))
    assert "lillicrap_lep_h25" in kept and "lillicrap_ddpg_ou" in kept
    assert collect.complete_methods(cfg, "fig7", {})[1] == sorted(  # fig 7: fig 6's lanes
        {collect._family(ln.group) for ln in LN.figure_lanes(cfg) if ln.fig == "fig6"})


def test_the_beyond_table_reads_paper3s_figures_and_says_where_one_is_partial(tmp_path):
    """RESULTS.md's beyond-the-paper table takes its rows from the figures of ``paper3`` (drawn in its
    own folder beside ``paper``'s), names that preset and, for a partial figure, its runs; where neither
    LEP nor the family solved, the verdict says so and gives the final-return comparison."""
    import json
    import shutil

    from lepjax.experiments import campaign, collect

    root, quick = tmp_path / "paper", tmp_path / "quick"
    shutil.copytree(results.PAPER_CAMPAIGN, root, ignore=shutil.ignore_patterns("fig[0-9]"))
    small = {"DDPG Gaussian sigma=0.2": _row(0.0, math.inf, 102_400), "PPO": _row(0.5, 51_200, 80_000)}
    (quick / "fig3").mkdir(parents=True)
    (quick / "fig3" / "fig3_stats.json").write_text(json.dumps(small))
    (quick / "fig3" / "config.json").write_text(json.dumps({"config": {"preset": "quick"}, "runs": 2, "expected_runs": 2}))
    p3 = campaign.resolve_config(root, "paper3")
    lep = _row(0.8, 500_000, 600_000, speedup=(1.1, 0.9, 1.3), vs="DDPG Gaussian sigma=0.5")
    lep["beyond"] = {"DDPG pink sigma=0.5": {"speedup_rmst": _ci(0.87, 0.78, 0.97), "prob_improvement_final": _ci(0.3, 0.1, 0.5)}}
    lep4 = _row(0.0, math.inf, 1_024_000, speedup=(1.0, 1.0, 1.0), vs="DDPG Gaussian sigma=0.5")
    lep4["beyond"] = {"DDPG gSDE sigma=0.1": {"speedup_rmst": _ci(1.0, 1.0, 1.0), "prob_improvement_final": _ci(0.96, 0.89, 1.0)}}
    for fig, stats, runs in (("fig3", {"DDPG + LEP h10": lep, "DDPG pink sigma=0.5": _row(0.9, 400_000, 500_000)}, 450),
                             ("fig4", {"DDPG + LEP h25": lep4, "DDPG gSDE sigma=0.1": _row(0.0, math.inf, 1_024_000)}, 576)):
        d = collect.figure_dir(root, p3, fig)
        assert d.parent.name != "paper", d  # paper3's own folder, not paper's
        d.mkdir(parents=True)
        (d / f"{fig}_stats.json").write_text(json.dumps(stats))
        (d / "config.json").write_text(json.dumps({"config": {"preset": "paper3"}, "runs": runs, "expected_runs": 576,
                                                   "methods_left_out": ["ddpg_param_noise"] if runs < 576 else []}))
    text = results.write_results(quick, tmp_path / "RESULTS.md", campaign=root)
    rows = [x for x in text.splitlines() if x.startswith("| fig3 (paper3") or x.startswith("| fig4 (paper3")]
    assert rows == [
        "| fig3 (paper3, partial: 450 of 576 runs) | DDPG + LEP h10 | DDPG pink sigma=0.5 | 0.87 [0.78, 0.97] | "
        "0.30 [0.10, 0.50] | LEP slower |",
        "| fig4 (paper3) | DDPG + LEP h25 | DDPG gSDE sigma=0.1 | 1.00 [1.00, 1.00] | 0.96 [0.89, 1.00] | "
        "inconclusive (neither reached the threshold), final return higher: P(LEP > DDPG) 0.96 [0.89, 1.00] |"], rows
    drawn = [x for x in text.splitlines() if x.startswith(f"| [fig3]({collect.figure_dir(root, p3, 'fig3')}")]
    assert len(drawn) == 1 and "PARTIAL (450 of 576 runs; left out until all their runs are trained: ddpg_param_noise)" in drawn[0]
    # the claims table: paper3's complete fig 4 replaces the missing row; its partial fig 3 stays out
    claim_rows = tuple(f"| {f} | {results.CLAIMS[f]} |" for f in ("fig3", "fig4"))
    main = [x for x in text.splitlines() if x.startswith(claim_rows)]
    assert [x.split(" | ")[2] for x in main] == ["quick", "paper3"], main
    assert f"[figure]({collect.figure_dir(root, p3, 'fig4') / 'fig4.png'})" in main[1]
    assert results.held_results(text) == {"fig3": "quick", "fig4": "paper3"}
    assert ", and after it the row of `paper3` where it drew a figure from all its runs (lepjax commit" in text
    # after paper's own complete fig 4: both rows, paper's first
    (root / "fig4").mkdir()
    (root / "fig4" / "fig4_stats.json").write_text(json.dumps(small))
    (root / "fig4" / "config.json").write_text(json.dumps({"config": {"preset": "paper"}, "runs": 40,
                                                          "expected_runs": 40}))
    text = results.write_results(quick, tmp_path / "RESULTS.md", campaign=root)
    main = [x for x in text.splitlines() if x.startswith(claim_rows[1])]
    assert [x.split(" | ")[2] for x in main] == ["paper", "paper3"], main
