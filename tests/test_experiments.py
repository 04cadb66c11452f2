"""``lepjax.experiments``: a figure runs end to end, resumes to the uninterrupted result, and is
re-plotted from its saved data; the CLI front end. Tiny KUKA runs (MJX compiles dominate)."""
import json

import numpy as np
import pytest

from lepjax import experiments
from lepjax.cli import main as cli_main
from lepjax.experiments import compare
from lepjax.experiments.results import _kuka_row, _speed_verdict, write_results

ONLY_GAUSS = dict(lep_h=(), ppo=False)  # one group: the resume test needs no LEP or PPO


def _groups_equal(a, b):
    ga, gb = compare.load_groups(a), compare.load_groups(b)
    assert ga.keys() == gb.keys() and ga
    for name in ga:
        np.testing.assert_array_equal(ga[name]["curve"], gb[name]["curve"])
    pa = np.load(a / "groups" / "ddpg_gaussian_params.npz")
    pb = np.load(b / "groups" / "ddpg_gaussian_params.npz")
    for k in pa.files:
        np.testing.assert_array_equal(pa[k], pb[k])


def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path):
    cfg = compare.preset("fig3", "tiny", **ONLY_GAUSS)
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert compare.run(cfg, full, verbose=False)["finished"]
    # interrupted after one of its two chunks: the checkpoint is there, the group is not
    status = compare.run(cfg, cut, max_chunks=1, verbose=False)
    assert not status["finished"]
    assert (cut / "ckpt" / "ddpg_gaussian.npz").exists() and not (cut / "groups" / "ddpg_gaussian.npz").exists()
    assert json.loads((cut / "ckpt" / "ddpg_gaussian.json").read_text())["chunks_done"] == 1
    assert compare.run(cfg, cut, verbose=False)["finished"]
    _groups_equal(full, cut)
    assert not (cut / "ckpt" / "ddpg_gaussian.npz").exists()  # removed once the group is done
    meta = json.loads((cut / "config.json").read_text())
    assert meta["config"]["fig"] == "fig3" and meta["git_commit"] and meta["seeds"]["seed"] == 0
    # a run directory holds one config
    with pytest.raises(ValueError, match="another config"):
        compare.run(compare.preset("fig3", "tiny", **ONLY_GAUSS, seed=1), cut, verbose=False)


def test_noise_groups_in_one_program_equal_each_group_alone(tmp_path):
    """run(merge=True) trains the Gaussian and OU groups as one switch program; every lane's curve and
    final params are those of its group trained alone (merge=False), up to float rounding (XLA's
    kernels depend on the lane count: about 1e-7 here; long runs drift apart)."""
    cfg = compare.preset("fig3", "tiny", lep_h=(), ppo=False, gaussian=(0.2,), ou=(0.3,))
    assert compare.families(cfg, cfg.groups(), merge=True) == [("ddpg_gaussian", "ddpg_ou")]
    assert compare.families(cfg, cfg.groups()) == [("ddpg_gaussian",), ("ddpg_ou",)]
    merged, alone = tmp_path / "merged", tmp_path / "alone"
    assert compare.run(cfg, merged, verbose=False, merge=True)["finished"]
    assert compare.run(cfg, alone, verbose=False)["finished"]
    ga, gb = compare.load_groups(merged), compare.load_groups(alone)
    assert sorted(ga) == sorted(gb) == ["ddpg_gaussian", "ddpg_ou"]
    assert str(ga["ddpg_ou"]["program"]) == "ddpg_gaussian+ddpg_ou" and str(gb["ddpg_ou"]["program"]) == "ddpg_ou"
    for g in ga:
        np.testing.assert_allclose(ga[g]["curve"], gb[g]["curve"], rtol=1e-6, atol=1e-7)
        for k in ("lane_value", "lane_instance", "lane_seed", "values"):
            np.testing.assert_array_equal(ga[g][k], gb[g][k])
        pa, pb = np.load(merged / "groups" / f"{g}_params.npz"), np.load(alone / "groups" / f"{g}_params.npz")
        assert pa.files == pb.files
        for k in pa.files:
            if pa[k].dtype.kind in "fc":
                np.testing.assert_allclose(pa[k], pb[k], rtol=1e-5, atol=1e-6)
            else:  # the tree structure, counts
                np.testing.assert_array_equal(pa[k], pb[k])
    assert not np.array_equal(ga["ddpg_gaussian"]["curve"], ga["ddpg_ou"]["curve"])
    assert json.loads((merged / "config.json").read_text())["programs"] == ["ddpg_gaussian+ddpg_ou"]


def test_lep_groups_in_one_program_equal_each_group_alone(tmp_path):
    """run(merge=True) also trains the DDPG + LEP groups of several h as one switch program (every
    lane carries each LEP, and samples its own group's); each lane matches its group run alone, up to
    float rounding. Both runs share one pipeline directory, so the pipeline is trained once. The LSTM
    steps fuse differently among 2 branches, so rounding grows faster than for the action-noise groups:
    measured 6e-8 at the first evaluation (200 steps), 1e-6 at the second, 3e-5 in the weights. A
    wrong branch, model or observation would differ by orders of magnitude more."""
    cfg = compare.preset("fig3", "tiny", gaussian=(), ou=(), ppo=False, lep_h=(10, 5))
    assert compare.families(cfg, cfg.groups(), merge=True) == [("lep_h10", "lep_h5")]
    pipe, merged, alone = tmp_path / "pipe", tmp_path / "merged", tmp_path / "alone"
    assert compare.run(cfg, merged, verbose=False, merge=True, pipeline_dir=pipe)["finished"]
    assert compare.run(cfg, alone, verbose=False, pipeline_dir=pipe)["finished"]
    ga, gb = compare.load_groups(merged), compare.load_groups(alone)
    assert sorted(ga) == sorted(gb) == ["lep_h10", "lep_h5"]
    assert str(ga["lep_h5"]["program"]) == "lep_h10+lep_h5"
    for g in ga:
        np.testing.assert_allclose(ga[g]["curve"][:, 0], gb[g]["curve"][:, 0], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(ga[g]["curve"], gb[g]["curve"], rtol=1e-4, atol=1e-5)
        pa, pb = np.load(merged / "groups" / f"{g}_params.npz"), np.load(alone / "groups" / f"{g}_params.npz")
        for k in pa.files:
            if pa[k].dtype.kind in "fc":
                np.testing.assert_allclose(pa[k], pb[k], rtol=1e-3, atol=3e-4)
    pa, pb = np.load(merged / "groups" / "lep_h10_params.npz"), np.load(merged / "groups" / "lep_h5_params.npz")
    assert any(pa[k].dtype.kind == "f" and not np.array_equal(pa[k], pb[k]) for k in pa.files)  # other LEPs
    meta = json.loads((merged / "config.json").read_text())
    assert meta["programs"] == ["lep_h10+lep_h5"] and meta["leps"]["lep_h5"]["path"].startswith(str(pipe))
    with pytest.raises(ValueError, match="share a program"):
        compare._prepare(cfg, ("lep_h10", "lep_h5"))  # no models


def test_reproduce_fig3_tiny_writes_figure_table_and_replots(tmp_path):
    r = experiments.reproduce("fig3", "tiny", tmp_path, verbose=False)
    d = tmp_path / "fig3"
    assert r["finished"] and set(r["groups"]) == {"ddpg_gaussian", "lep_h10", "ppo"}
    for name in ("fig3.png", "fig3_table.md", "fig3_stats.json"):
        assert (d / name).stat().st_size > 0
    stats = json.loads((d / "fig3_stats.json").read_text())
    assert {"DDPG Gaussian sigma=0.2", "DDPG + LEP h10", "PPO"} <= set(stats)
    lep = stats["DDPG + LEP h10"]
    assert lep["vs"] == "DDPG Gaussian sigma=0.2" and "speedup_rmst" in lep
    for row in stats.values():
        assert 0.0 <= row["fraction_solved"] <= 1.0 and np.isfinite(row["final_mean"])
    # the pipeline's LEP1 is the one recorded and used
    meta = json.loads((d / "config.json").read_text())
    shared = experiments.pipeline_dir(tmp_path, compare.preset("fig3", "tiny"))
    assert meta["leps"]["lep_h10"]["path"] == str(shared / "lep1" / "lep.npz") and not (d / "pipeline").exists()
    # fig4 with the same pipeline config shares that pipeline: its LEP1 is found, nothing is trained again
    cfg4 = compare.preset("fig4", "tiny")
    assert experiments.pipeline_dir(tmp_path, cfg4) == shared
    assert experiments.pipeline_dir(tmp_path, compare.preset("fig4", "tiny", pipeline_overrides=(("seed", 1),))) != shared
    done = (shared / "lep1" / "done.json").stat().st_mtime_ns
    _, rec = compare.lep_model(cfg4, tmp_path / "fig4", 10, verbose=False, pipeline_dir=shared)
    assert rec["path"] == str(shared / "lep1" / "lep.npz") and (shared / "lep1" / "done.json").stat().st_mtime_ns == done
    # RESULTS.md from the stored data: fig3 has numbers and verdicts, the figures not run say so
    text = write_results(tmp_path, tmp_path / "RESULTS.md")
    fig3_row = next(line for line in text.splitlines() if line.startswith("| fig3 "))
    assert ("speed-up > 2x:" in fig3_row or "inconclusive: no run" in fig3_row) and "| tiny |" in fig3_row
    assert "| fig4 | " in text and "not run" in text.split("| fig4 | ")[1].splitlines()[0]
    # plot again from the saved data alone (CLI)
    (d / "fig3.png").unlink()
    assert cli_main(["plot", "fig3", "--out", str(tmp_path)]) == 0
    assert (d / "fig3.png").stat().st_size > 0


def test_bad_input_is_refused_clearly(capsys):
    with pytest.raises(ValueError, match="unknown figure 'fig2'"):
        experiments.config("fig2", "quick")
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        experiments.config("fig3", "huge")
    with pytest.raises(ValueError, match="sigmas must be > 0"):
        compare.preset("fig3", "tiny", gaussian=(-0.1,))
    with pytest.raises(ValueError, match="eval_every"):
        compare.preset("fig3", "tiny", eval_every=150)  # not a multiple of DDPG's 100-step cycle... or PPO's
    assert cli_main(["reproduce", "fig9"]) == 2
    assert "unknown figure 'fig9'" in capsys.readouterr().err


def test_cli_overrides_are_parsed_by_field_type(capsys):
    ov = experiments.parse_overrides("fig4", ["ddpg_num_envs=8", "ddpg_train_steps=100", "gaussian=0.1,0.2",
                                              "pink=", "lep_h=10,25", "ppo=false", "pipeline_preset=quick"])
    assert ov == {"ddpg_num_envs": 8, "ddpg_train_steps": 100, "gaussian": (0.1, 0.2), "pink": (), "lep_h": (10, 25),
                  "ppo": False, "pipeline_preset": "quick"}
    assert type(ov["lep_h"][0]) is int and type(ov["gaussian"][0]) is float
    cfg = experiments.config("fig4", "paper", **ov)
    assert cfg.agent_config("ddpg_gaussian").num_envs == 8 and cfg.groups() == ["ddpg_gaussian", "ddpg_ou",
                                                                                 "lep_h10", "lep_h25"]
    with pytest.raises(ValueError, match="unknown config field 'ddpg_envs'"):
        experiments.parse_overrides("fig4", ["ddpg_envs=8"])
    with pytest.raises(ValueError, match="not FIELD=VALUE"):
        experiments.parse_overrides("fig4", ["ddpg_num_envs"])
    with pytest.raises(ValueError, match=r"'seeds=three'.*int"):
        experiments.parse_overrides("fig4", ["seeds=three"])
    with pytest.raises(ValueError, match="expected true/false"):
        experiments.parse_overrides("fig4", ["ppo=maybe"])
    # the pipeline that makes the LEP, and PPO's envs per lane
    ov = experiments.parse_overrides("fig4", ["pipeline.ddpg_num_envs=8", "pipeline.ppo_num_envs=8",
                                              "pipeline.ppo_n_steps=256", "ppo_num_envs=8", "ppo_n_steps=256"])
    assert ov["pipeline_overrides"] == (("ddpg_num_envs", 8), ("ppo_n_steps", 256), ("ppo_num_envs", 8))
    cfg = experiments.config("fig4", "paper", **ov)
    pcfg = cfg.pipeline_config()
    assert (pcfg.ddpg_num_envs, pcfg.ppo_config().num_envs, pcfg.ppo_config().batch_size) == (8, 8, 2048)
    assert cfg.agent_config("ppo").batch_size == 2048 and cfg.agent_config("ppo").num_envs == 8
    assert json.loads(json.dumps(cfg.to_dict()))["pipeline_overrides"][0] == ["ddpg_num_envs", 8]
    with pytest.raises(ValueError, match="unknown pipeline field 'ddpg_envs'"):
        experiments.parse_overrides("fig4", ["pipeline.ddpg_envs=8"])
    with pytest.raises(ValueError, match="unknown config field"):  # a bad pipeline value, from the pipeline
        compare.preset("fig4", "paper", pipeline_overrides=(("ddpg_envs", 8),))
    assert cli_main(["reproduce", "fig3", "--preset", "tiny", "--set", "instances=x"]) == 2
    assert "'instances=x'" in capsys.readouterr().err


def test_presets_follow_the_paper():
    for fig, n in compare.PAPER_INSTANCES.items():
        cfg = experiments.config(fig, "paper")
        assert cfg.instances == n and cfg.seeds >= 3
        assert cfg.gaussian == compare.SIGMA_GRID and cfg.ou == compare.SIGMA_GRID and cfg.lep_h == compare.H_GRID
    assert experiments.run_dir("fig7", "x") == experiments.run_dir("fig6", "x")  # fig7 pools fig6's runs


def test_results_verdicts_follow_the_confidence_intervals():
    assert _speed_verdict({"estimate": 3.0, "lo": 2.2, "hi": 4.0}, 2.0) == "reproduced"
    assert _speed_verdict({"estimate": 1.2, "lo": 0.9, "hi": 1.5}, 2.0) == "not reproduced"
    assert _speed_verdict({"estimate": 2.1, "lo": 1.5, "hi": 3.0}, 2.0) == "inconclusive"
    row = lambda solved, cross, iqr: {"fraction_solved": solved, "mean_curve_crossing": cross, "final_iqr": iqr,
                                      "final_iqm": {"estimate": 0.8}}
    stats = {"DDPG Gaussian sigma=0.2": row(0.5, 4e5, 0.2),
             "DDPG + LEP h25": {**row(1.0, 2e5, 0.05), "vs": "DDPG Gaussian sigma=0.2",
                                "speedup_rmst": {"estimate": 1.0, "lo": 0.8, "hi": 1.3}},
             "PPO": row(0.0, float("inf"), 0.3)}
    _, v = _kuka_row("fig6", stats)
    assert "speed-up > 1.5x: not reproduced" in v and "PPO fails: reproduced" in v
    assert "tighter final distribution: reproduced" in v
    _, v = _kuka_row("fig5", stats)
    assert "parity: reproduced" in v
    nothing = {k: {**r, "fraction_solved": 0.0} for k, r in stats.items()}
    assert _kuka_row("fig4", nothing)[1].startswith("inconclusive")


def test_groups_compiled_ahead_are_not_compiled_again(tmp_path):
    """``compare._precompile`` fills the programs' jit caches: the run then neither compiles a large
    program nor loads one from the persistent cache."""
    import jax

    from lepjax._config import CACHE_EVENTS

    cfg = compare.preset("fig3", "tiny", **ONLY_GAUSS)
    prepared = compare._prepare(cfg, "ddpg_gaussian")
    compare._precompile(cfg, [prepared])
    assert prepared.compiled.result() is True
    long_compiles = []

    def listen(event, duration, **_):
        if event == "/jax/core/compile/backend_compile_duration" and duration > 1.0:
            long_compiles.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    hits = CACHE_EVENTS["hits"]
    try:
        assert compare.run_group(cfg, tmp_path, "ddpg_gaussian", verbose=False, prepared=prepared)
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert long_compiles == [] and CACHE_EVENTS["hits"] == hits


def test_lane_blocks_are_few_equal_and_cover_every_lane():
    assert compare.lane_blocks(5, 0) == [(0, 5)] and compare.lane_blocks(5, 5) == [(0, 5)]
    assert compare.lane_blocks(750, 300) == [(0, 250), (250, 500), (500, 750)]  # fig6 paper: 3 x 250
    assert compare.lane_blocks(3, 2) == [(0, 2), (2, 3)]
    for n, m in ((2250, 300), (91, 10), (7, 3)):
        blocks = compare.lane_blocks(n, m)
        size = blocks[0][1] - blocks[0][0]
        assert size <= m and len(blocks) == -(-n // m) and blocks[-1][1] == n
        assert all(b0[1] == b1[0] for b0, b1 in zip(blocks, blocks[1:]))
    assert compare.preset("fig6", "paper").max_lanes == compare.PAPER_MAX_LANES
    with pytest.raises(ValueError, match="max_lanes must be an int >= 0.*-1"):
        compare.preset("fig3", "tiny", max_lanes=-1)


def test_group_in_lane_blocks_equals_one_program_and_resumes(tmp_path):
    """max_lanes = 2 runs a 3-lane group as 2 blocks of 2 (the second padded with a copy of its first
    lane), one after the other, each resumable; every lane's curve and params are those of the one
    3-lane program up to float rounding (XLA's kernels depend on the lane count)."""
    kw = dict(lep_h=(), ppo=False, gaussian=(0.1, 0.2, 0.3), ou=())
    whole, blocked = tmp_path / "whole", tmp_path / "blocked"
    assert compare.run(compare.preset("fig3", "tiny", **kw), whole, verbose=False)["finished"]
    cfg = compare.preset("fig3", "tiny", max_lanes=2, **kw)
    # cut after 3 chunks: block 0 finished (2 chunks), block 1 after its first chunk
    assert not compare.run(cfg, blocked, max_chunks=3, verbose=False)["finished"]
    ck = blocked / "ckpt"
    assert (ck / "ddpg_gaussian.block0.done.npz").exists() and not (ck / "ddpg_gaussian.block0.npz").exists()
    assert json.loads((ck / "ddpg_gaussian.block1.json").read_text())["chunks_done"] == 1
    assert not (blocked / "groups" / "ddpg_gaussian.npz").exists()
    assert compare.run(cfg, blocked, verbose=False)["finished"]
    assert not list(ck.glob("ddpg_gaussian*"))
    ga, gb = compare.load_groups(whole)["ddpg_gaussian"], compare.load_groups(blocked)["ddpg_gaussian"]
    assert ga["curve"].shape == gb["curve"].shape == (3, 2)
    np.testing.assert_allclose(gb["curve"], ga["curve"], rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(gb["blocks"], [[0, 2], [2, 3]])
    for k in ("lane_value", "lane_instance", "lane_seed"):
        np.testing.assert_array_equal(ga[k], gb[k])
    pa, pb = np.load(whole / "groups" / "ddpg_gaussian_params.npz"), np.load(blocked / "groups" / "ddpg_gaussian_params.npz")
    assert pa.files == pb.files
    for k in pa.files:
        if pa[k].dtype.kind in "fc":
            np.testing.assert_allclose(pb[k], pa[k], rtol=1e-5, atol=1e-6)
        else:
            np.testing.assert_array_equal(pb[k], pa[k])
    assert not np.array_equal(gb["curve"][0], gb["curve"][2])  # the lanes differ (sigma)


def test_a_program_too_big_for_the_device_is_refused_before_it_starts(tmp_path, monkeypatch):
    monkeypatch.setattr(compare, "_device_memory_limit", lambda: 2**14)  # a 16 KiB device (the tiny state is larger)
    cfg = compare.preset("fig3", "tiny", **ONLY_GAUSS)
    with pytest.raises(ValueError, match=r"ddpg_gaussian \(1 lanes.*GiB device limit; set max_lanes <= 1"):
        compare.run_group(cfg, tmp_path, "ddpg_gaussian", verbose=False)
    assert not (tmp_path / "ckpt").exists()
