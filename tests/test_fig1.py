"""Paper Fig. 1 (point mass, Sec. II-A; lepjax.experiments.fig1_pointmass): the analytic claim (the state-only
mixture of many policies' headings is near uniform; weighting by the history's likelihood focuses it),
the heading-density conversions of the learned Gaussians, the tiny preset end to end (files, plot from the
saved data alone, the learned LSTM focusing where the state-only model cannot), and the resume rule."""
import json
import math
import shutil
import time

import numpy as np
import pytest

from lepjax.analysis.circular import circular_variance, circular_variance_from_density, entropy_from_density
from lepjax.experiments import fig1_pointmass as f1

LOG_2PI = math.log(2 * math.pi)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("fig1") / "run"
    summary = f1.run(run_dir, "tiny", verbose=False)
    return run_dir, summary


def test_analytic_state_only_is_near_uniform_and_history_focuses_it(tiny):
    run_dir, s = tiny
    d = f1.load_data(run_dir)
    var, ent = np.asarray(s["analytic_var"]), np.asarray(s["analytic_ent"])
    ks = s["history_lengths"]
    assert ks[0] == 0 and ks[-1] >= 3
    # Query states lie in |x|, |y| <= 0.25 of the [-1, 1]^2 arena: there the equally weighted mixture's
    # circular variance is 0.76-0.98 (QUERY_BOX's comment; 1 = uniform); entropy near log(2 pi).
    assert var[0] > 0.75 and np.all(d["analytic_var"][:, 0] > 0.6)
    assert ent[0] > LOG_2PI - 0.1
    # Conditioning on the history focuses it: decreasing over the first steps, then a floor near the
    # policies' own noise (1 - exp(-sigma^2 / 2) = 0.044), far below the state-only value from k >= 1.
    assert var[0] > var[1] > var[2] > var[3]
    for i, k in enumerate(ks):
        if k >= 3:
            assert var[i] < 0.2 * var[0] and var[i] < 0.15, (k, var[i])
            assert ent[i] < ent[0] - 1.0, (k, ent[i])
            assert np.mean(d["analytic_var"][:, i] < d["analytic_var"][:, 0] - 0.3) > 0.9
    assert np.all(np.diff(ent) < 1e-6), ent  # entropy non-increasing in k
    assert np.all(np.diff(s["analytic_ess"]) < 0) and s["analytic_ess"][0] == pytest.approx(s["config"]["n_pairs"])
    assert var[-1] >= 1 - math.exp(-0.5 * s["config"]["action_noise_std"] ** 2) - 1e-6  # not below the noise floor
    # The "visiting" variant (path kernel at the window start) shows the same picture.
    vv = np.asarray(s["visit_var"])
    assert vv[0] > 0.7 and np.all(vv[1:] < 0.3) and vv[-1] < vv[1]


def test_analytic_weights_match_a_direct_computation(tiny):
    """Query 0's weights at the longest history, recomputed policy by policy from the saved arrays."""
    run_dir, s = tiny
    d = f1.load_data(run_dir)
    sigma = s["config"]["action_noise_std"]
    hist = d["query_hist"][0].astype(float)
    logw = []
    for g in d["policy_goals"].astype(float):
        ll = 0.0
        for j in range(hist.shape[0] - 1):
            step = hist[j + 1] - hist[j]
            obs = math.atan2(step[1], step[0])
            phi = math.atan2(g[1] - hist[j, 1], g[0] - hist[j, 0])
            dlt = (obs - phi + math.pi) % (2 * math.pi) - math.pi
            ll += -0.5 * (dlt / sigma) ** 2
        logw.append(ll)
    w = np.exp(np.asarray(logw) - max(logw))
    np.testing.assert_allclose(d["w_q0_kmax"], w / w.sum(), atol=2e-4)


def test_heading_densities_of_gaussians_match_sampling():
    rng = np.random.default_rng(0)
    grid = f1.heading_grid(720)
    step = 2 * np.pi / grid.size
    for mean, std in (((0.9, 0.1), (0.2, 0.3)), ((-0.5, -0.6), (0.05, 0.4)), ((0.1, 0.0), (1.0, 1.0))):
        dens = f1.learned_heading_density("direction", np.array(mean), np.log(np.array(std)), grid)
        assert dens.sum() * step == pytest.approx(1.0, abs=1e-6)
        x = np.asarray(mean) + np.asarray(std) * rng.normal(size=(200_000, 2))
        a = np.arctan2(x[:, 1], x[:, 0])
        assert float(circular_variance_from_density(dens, grid)) == pytest.approx(circular_variance(a), abs=4e-3)
    # "heading": theta = pi * a read modulo 2 pi, a wrapped normal with circular variance 1 - exp(-(pi s)^2 / 2)
    for mu, s in ((0.95, 0.1), (-0.3, 0.4), (0.0, 3.0)):
        dens = f1.learned_heading_density("heading", np.array([mu]), np.log(np.array([s])), grid)
        assert dens.sum() * step == pytest.approx(1.0, abs=1e-6)
        assert float(circular_variance_from_density(dens, grid)) == pytest.approx(
            1 - math.exp(-0.5 * (math.pi * s) ** 2), abs=1e-5)
    # a unit heading noise is a narrow density with the wrapped normal's entropy ~ 0.5 log(2 pi e sigma^2)
    wn = f1.wrapped_normal_density(grid, 3.0, 0.3)
    assert float(entropy_from_density(wn, grid)) == pytest.approx(0.5 * math.log(2 * math.pi * math.e * 0.09), abs=1e-4)


def test_tiny_preset_end_to_end_learned_models(tiny):
    run_dir, s = tiny
    for name in ("config.json", "fig1_data.npz", "fig1_table.md"):
        assert (run_dir / name).stat().st_size > 0
    meta = json.loads((run_dir / "config.json").read_text())
    assert meta["config"]["preset"] == "tiny" and "git_commit" in meta and meta["seeds"]["seed"] == 0
    assert "| k |" in (run_dir / "fig1_table.md").read_text()
    lv, le = np.asarray(s["lstm_var"]), np.asarray(s["lstm_ent"])
    sv, se = s["state_only_var"][0], s["state_only_ent"][0]
    for v in (lv, [sv]):
        assert np.all(np.isfinite(v)) and np.all((np.asarray(v) >= 0) & (np.asarray(v) <= 1))
    assert np.all(np.isfinite(le)) and np.all(le <= LOG_2PI + 1e-6) and se <= LOG_2PI + 1e-6
    # The state-only LEP (h = 1) is near uniform at the query states, like the analytic state-only mixture;
    # the LSTM read after >= 3 history states is focused (tiny preset: 0.05 vs 0.93).
    assert sv > 0.7 and se > LOG_2PI - 0.2
    ks = s["history_lengths"]
    for i, k in enumerate(ks):
        if k >= 3:
            assert lv[i] < 0.3 * sv and le[i] < se - 1.0, (k, lv[i], sv)
    assert s["val_nll"]["lstm"] < s["val_nll"]["state_only"] - 0.3
    assert s["val_nll"]["lstm"] < s["val_nll_init"]["lstm"]


def test_plot_from_saved_data_alone(tiny, tmp_path):
    run_dir, _ = tiny
    only = tmp_path / "only_data"
    only.mkdir()
    shutil.copy(run_dir / "fig1_data.npz", only / "fig1_data.npz")
    paths = f1.plot(only)
    assert [p.name for p in paths] == ["fig1.png"]
    data = paths[0].read_bytes()
    assert len(data) > 10_000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_resume_same_config_skips_other_config_raises_force_recomputes(tiny, tmp_path):
    run_dir, first = tiny
    before = (run_dir / "fig1_data.npz").stat().st_mtime_ns
    t0 = time.perf_counter()
    again = f1.run(run_dir, "tiny", verbose=False)
    assert time.perf_counter() - t0 < 2.0
    assert again["resumed"] is True and first["resumed"] is False
    assert again["lstm_var"] == first["lstm_var"] and again["analytic_var"] == first["analytic_var"]
    assert (run_dir / "fig1_data.npz").stat().st_mtime_ns == before
    with pytest.raises(f1.ConfigMismatch):
        f1.run(run_dir, "tiny", overrides={"seed": 1}, verbose=False)
    assert (run_dir / "fig1_data.npz").stat().st_mtime_ns == before
    other = tmp_path / "copy"
    shutil.copytree(run_dir, other)
    redo = f1.run(other, "tiny", overrides={"seed": 1}, verbose=False, force=True)
    assert redo["resumed"] is False and redo["config"]["seed"] == 1
    assert redo["analytic_var"] != first["analytic_var"]
    assert f1.run(other, "tiny", overrides={"seed": 1}, verbose=False)["resumed"] is True


def test_config_validation():
    with pytest.raises(ValueError, match="unknown config key"):
        f1.make_config("tiny", {"n_pair": 3})
    with pytest.raises(ValueError, match="lep_h"):
        f1.make_config("tiny", {"history_lengths": [0, 1, 8]})
    with pytest.raises(ValueError, match="history_lengths"):
        f1.make_config("tiny", {"history_lengths": [1, 2]})
    with pytest.raises(ValueError, match="action_repr"):
        f1.make_config("tiny", {"action_repr": "angle"})
    assert set(f1.PRESETS) >= {"tiny", "quick", "paper"}
