"""``lepjax.experiments``: a figure runs end to end, resumes to the uninterrupted result, and is
re-plotted from its saved data; the CLI front end. Tiny KUKA runs (MJX compiles dominate)."""
import json

import numpy as np
import pytest

from lepjax import experiments
from lepjax.cli import main as cli_main
from lepjax.experiments import bench, compare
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
    prog = json.loads((cut / "timings.json").read_text())["programs"]["ddpg_gaussian"]
    assert prog["calls"] == 2 and prog["status"] == "done" and prog["train_s"] > 0
    assert not (cut / "ckpt" / "ddpg_gaussian.npz").exists()  # removed once the group is done
    meta = json.loads((cut / "config.json").read_text())
    assert meta["config"]["fig"] == "fig3" and meta["git_commit"] and meta["seeds"]["seed"] == 0
    # a run directory holds one config
    with pytest.raises(ValueError, match="another config"):
        compare.run(compare.preset("fig3", "tiny", **ONLY_GAUSS, seed=1), cut, verbose=False)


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
    # timings: every program's compile wait, training seconds, rate and peak memory, the call's wall
    # time, the pipeline's stages; ``lepjax bench runs`` prints and stores them
    tim = json.loads((d / "timings.json").read_text())
    assert set(tim["programs"]) == {"ddpg_gaussian", "lep_h10", "ppo"} and len(tim["calls"]) == 1
    call = tim["calls"][0]
    assert call["fig"] == "fig3" and call["finished"] and call["wall_s"] > 0
    for name, prog in tim["programs"].items():
        assert prog["status"] == "done" and prog["calls"] == 1 and prog["groups"] == [name]
        assert prog["train_s"] > 0 and prog["compile_wait_s"] >= 0 and prog["host_peak_rss_bytes"] > 0
        assert prog["env_steps_per_s"] == pytest.approx(prog["lanes"] * prog["env_steps_per_lane"] / prog["train_s"])
        assert prog["train_s"] < call["wall_s"]
        assert float(np.load(d / "groups" / f"{name}.npz")["seconds"]) == pytest.approx(prog["train_s"])
    rows = bench.run_times(tmp_path)
    kinds = [(r["experiment"], r["kind"]) for r in rows]
    assert ("fig3", "figure") in kinds and kinds.count(("fig3", "program")) == 3
    stages = [r for r in rows if r["kind"] == "stage"]
    assert [r["name"] for r in stages] == ["ppo_reach", "traj_reach", "lep1"]
    assert all(r["wall_s"] > 0 and r["host_peak_rss_bytes"] > 0 for r in stages) and stages[0]["env_steps_per_s"] > 0
    assert cli_main(["bench", "runs", "--runs", str(tmp_path), "--json", str(tmp_path / "bench.json")]) == 0
    assert json.loads((tmp_path / "bench.json").read_text())["runs"] == json.loads(json.dumps(rows))
    with pytest.raises(ValueError, match="no stored run"):
        bench.run_times(tmp_path / "fig3" / "groups")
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
