"""What the comparison and demo figures show a reader: task, preset and runs in the title, the threshold's
value, the zero-action reference, single runs instead of a band when there are few, and the demo's force
axis on the tracking range with the spikes marked."""
import json

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from lepjax.analysis import figures as F
from lepjax.experiments import demo, report, zero_action


def _curves(runs, seed=0):
    rng = np.random.default_rng(seed)
    return np.clip(np.linspace(0.1, 0.8, 5)[None] + 0.05 * rng.standard_normal((runs, 5)), 0, 1)


def test_few_runs_are_drawn_one_by_one_and_many_as_a_band():
    steps = np.arange(1, 6) * 1000.0
    fig, (a, b) = F.subplots(1, 2)
    F.plot_learning_curves(a, steps, {"few": _curves(2)}, thr=0.73, references={"zero action (do nothing)": 0.33})
    F.plot_learning_curves(b, steps, {"many": _curves(F.MIN_RUNS_FOR_BAND)}, thr=0.73)
    labels = [t.get_text() for t in a.get_legend().get_texts()]
    assert labels == ["few (mean of 2; thin: each run)", "success threshold 0.73", "zero action (do nothing) 0.33"]
    assert not any(isinstance(c, PolyCollection) for c in a.collections)  # no band from 2 runs
    assert sum(line.get_alpha() == F.RUN_ALPHA for line in a.lines) == 2  # each run, thin
    assert any(isinstance(c, PolyCollection) for c in b.collections)
    assert b.get_legend().get_texts()[0].get_text() == f"many (mean, 25-75 %, {F.MIN_RUNS_FOR_BAND} runs)"
    F.pyplot().close(fig)


def _groups(runs):
    steps = np.arange(1, 6) * 6400
    g = lambda vals: {"curve": _curves(runs * len(vals)), "lane_value": np.repeat(np.arange(len(vals)), runs),  # noqa: E731
                      "lane_instance": np.tile(np.arange(runs), len(vals)), "values": np.asarray(vals),
                      "eval_steps": steps, "threshold": np.float32(0.73)}
    return {"ddpg_gaussian": g([0.2]), "ppo": g([0.0])}


def test_report_figure_names_task_preset_and_runs(tmp_path):
    groups = _groups(2)
    meths = report.methods(groups)
    assert report.figure_title("fig3", "reach", "quick", meths) == "fig3: reach task, quick preset, 2 runs per method"
    report.report(tmp_path, "fig3", groups, preset="quick", task="reach", zero_action=0.33)
    assert (tmp_path / "fig3.png").stat().st_size > 10_000
    assert (tmp_path / "fig3_table.md").read_text().startswith("fig3: task reach, preset quick")


def test_fig7_pools_every_setting_of_a_family_and_every_lep_h_of_a_preset():
    """The paper's Fig. 7 uses "all the parametrizations we tested": every sigma of a family and every
    LEP h (separate groups) under one label per preset, their lanes concatenated; the other figures
    keep the best sigma and the best h."""
    steps = np.arange(1, 6) * 6400
    g = lambda vals, level: {"curve": _curves(2 * len(vals)) * level, "lane_value": np.repeat(np.arange(len(vals)), 2),  # noqa: E731
                             "lane_instance": np.tile(np.arange(2), len(vals)), "values": np.asarray(vals),
                             "eval_steps": steps, "threshold": np.float32(0.73)}
    groups = {"ddpg_gaussian": g([0.1, 0.2], 1.0), "lep_h10": g([0.0], 0.5), "lep_h25": g([0.0], 1.0),
              "lillicrap_lep_h25": g([0.0], 1.0), "lillicrap_ddpg_ou": g([0.2], 1.0)}
    pooled = report.methods(groups, pooled=True)
    assert list(pooled) == ["DDPG Gaussian (pooled)", "DDPG + LEP (pooled)", "DDPG + LEP (lillicrap, pooled)",
                            "DDPG OU (lillicrap, pooled)"]
    curves, strata = pooled["DDPG + LEP (pooled)"]
    np.testing.assert_array_equal(curves, np.concatenate([groups["lep_h10"]["curve"], groups["lep_h25"]["curve"]]))
    assert strata.tolist() == [0, 1, 0, 1] and len(pooled["DDPG Gaussian (pooled)"][0]) == 4
    best = report.choices(groups)
    assert best["DDPG + LEP h25"] == [("lep_h25", 0)] and "DDPG + LEP h10" not in best
    rows = report.statistics(steps, pooled, 0.73)
    assert rows["DDPG + LEP (pooled)"]["vs"] == "DDPG Gaussian (pooled)"
    assert rows["DDPG + LEP (lillicrap, pooled)"]["vs"] == "DDPG OU (lillicrap, pooled)"


def test_zero_action_return_is_cached_per_task_and_env_digest(tmp_path, monkeypatch):
    monkeypatch.setenv("LEPJAX_CACHE_DIR", str(tmp_path))
    calls = []
    monkeypatch.setattr(zero_action, "compute_zero_action_return", lambda task, n, s: calls.append(task) or 0.25)
    assert zero_action.zero_action_return("reach") == 0.25 and zero_action.zero_action_return("reach") == 0.25
    assert calls == ["reach"] and zero_action.cache_path().parent == tmp_path
    cache = json.loads(zero_action.cache_path().read_text())
    assert list(cache) == [f"reach|{zero_action.ZERO_ACTION_INSTANCES}|0|{zero_action.env_digest()}"]
    zero_action.cache_path().write_text("{broken")  # a damaged cache is recomputed
    assert zero_action.zero_action_return("reach") == 0.25 and calls == ["reach", "reach"]


def test_zero_action_reach_scores_about_a_third():
    """README / paper calibration: holding the start pose (scripted "stay") scores 0.30-0.49 on reach."""
    assert 0.25 < zero_action.compute_zero_action_return("reach", instances=4) < 0.45


def _mode(fz, reward=0.5, n=100):
    return {"ee_pos": np.zeros((n, 3)), "force": np.stack([np.zeros(n), np.zeros(n), fz], -1),
            "reward": np.full(n, reward)}


def test_demo_force_axis_shows_tracking_with_spikes_marked():
    import types

    n = 100
    tracking = np.full(n, 10.0)
    tracking[20] = 312.0  # an impact spike
    params = types.SimpleNamespace(goal=np.array([0.5, 0.0, 0.1]), center=np.zeros(3), radius=0.05, force=10.0)
    curves = {"force": {"params": params, "modes": {"full": _mode(tracking), "light": _mode(np.full(n, 2.0), 0.3)}},
              "reach": {"params": params, "modes": {"full": _mode(np.zeros(n))}}}
    fig = demo.demo_figure(curves)
    ax = fig.axes[4]  # row 3, column 1: force
    top = demo.FORCE_AXIS_FACTOR * 10.0
    assert top < ax.get_ylim()[1] < 1.2 * top  # the tracking range, not the 312 N spike
    assert max(line.get_ydata().max() for line in ax.lines if line.get_label().startswith("F_z")) == pytest.approx(top)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "F_z, full" in labels and "F_z, light" in labels and "F* = 10.0 N (target)" in labels
    assert any(lbl.startswith("spike above 25 N") for lbl in labels)
    assert "312 N" in [t.get_text() for t in ax.texts]
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][:2] == ["full", "light"]  # every mode
    assert not fig.axes[5].axison  # reach: no force panel
    assert demo.spikes_above(np.arange(5.0), np.array([0, 50, 60, 0, 40.0]), 30) == [(2.0, 60.0), (4.0, 40.0)]
    F.pyplot().close(fig)
