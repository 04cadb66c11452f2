"""The continuous-learning pipeline (``lepjax.lep.pipeline``) at its ``tiny`` preset on the KUKA tasks:
every stage's outputs exist and load, the provenance chain PPO -> LEP1 -> DDPG + LEP1 -> LEP2 holds,
and the resume rule: a second run skips everything, a deleted done.json reruns that stage and the
stages that read it (only those), a changed config raises unless forced, an interrupted stage is redone.

Compilation of the MJX programs dominates (one PPO, two DDPG and three rollout programs); the first
run uses ``CPU_FAST_COMPILE`` and the persistent cache of ``conftest``; reruns in the same process
reuse the compiled programs (``pipeline._PROGRAMS``).
"""
import importlib.util
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax import envs, lep
from lepjax.lep import pipeline as P

REPO = Path(__file__).resolve().parents[1]
FAST = P.CPU_FAST_COMPILE


def _done(out, stage):
    return json.loads((Path(out) / stage / "done.json").read_text())


def _run_ids(out):
    return {s: _done(out, s)["run_id"] for s in P.STAGES}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("continual") / "run"
    cfg = P.preset("tiny")
    t0 = time.perf_counter()
    result = P.run_pipeline(cfg, out, verbose=True, compiler_options=FAST)
    print(P.stage_table(result))
    print(f"first tiny run: {time.perf_counter() - t0:.1f} s")
    return cfg, out, result


# --------------------------------------------------------------------------- cheap checks (no compile)

def test_presets_and_config_validation():
    tiny, paper = P.preset("tiny"), P.preset("paper")
    assert paper.instances == 100 and paper.lanes == 100 and not paper.fallback_unsolved and paper.solved_only
    assert paper.ppo_steps == P.PAPER_PPO_STEPS and paper.ddpg_steps == P.PAPER_DDPG_STEPS
    assert tiny.lanes == 2 and tiny.fallback_unsolved
    assert P.PipelineConfig.from_dict(tiny.to_dict()) == tiny
    with pytest.raises(ValueError, match="unknown pipeline preset"):
        P.preset("huge")
    with pytest.raises(ValueError, match="unknown config field"):
        P.preset("tiny", instance=3)
    with pytest.raises(ValueError, match="min_policies 5 exceeds"):
        P.preset("tiny", min_policies=5)
    with pytest.raises(ValueError, match="chunk_evals 3 must divide"):
        P.preset("tiny", chunk_evals=3)
    with pytest.raises(ValueError, match="must be a multiple"):  # the agents' own divisibility rules
        P.preset("tiny", ddpg_eval_every=150)
    with pytest.raises(ValueError, match="must be an int"):
        P.preset("tiny", instances=2.0)
    # stage configs hold only the fields a stage uses; the label "preset" is in none
    assert "lep_steps" in P.stage_config(tiny, "lep1") and "ppo_steps" not in P.stage_config(tiny, "lep1")
    assert all("preset" not in P.stage_config(tiny, s) for s in P.STAGES)


def test_selection_rule_solved_fallback_and_refusal():
    cfg = P.preset("tiny", instances=4, min_policies=2, fallback_unsolved=False)
    final = np.array([0.8, 0.1, 0.75, 0.5])
    use, rec = P._select(final, 0.73, cfg, "t")
    assert use.tolist() == [0, 2] and rec["n_solved"] == 2 and not rec["fallback_used"] and rec["n_used_solved"] == 2
    with pytest.raises(P.NotEnoughSolved, match="only 1 of 4 policies"):
        P._select(np.array([0.8, 0.1, 0.2, 0.5]), 0.73, cfg, "t")
    fb = P.preset("tiny", instances=4, min_policies=2, fallback_unsolved=True)
    use, rec = P._select(np.array([0.8, 0.1, 0.2, 0.5]), 0.73, fb, "t")
    assert use.tolist() == [0, 3] and rec["fallback_used"] and rec["n_solved"] == 1 and rec["n_used_solved"] == 1
    use, rec = P._select(np.array([0.1, 0.2, 0.3, 0.4]), 0.73, P.preset("tiny", instances=4, solved_only=False), "t")
    assert use.tolist() == [0, 1, 2, 3] and rec["n_solved"] == 0


# --------------------------------------------------------------------------- the tiny run

def test_every_stage_writes_loadable_outputs(first_run):
    cfg, out, result = first_run
    assert all(result.status[s] == "ran" for s in P.STAGES)
    for s in P.STAGES:
        done = _done(out, s)
        assert done["format"] == P.FORMAT and done["stage"] == s
        assert done["config"] == P._jsonable(P.stage_config(cfg, s))
        assert set(done["inputs"]) == set(P.INPUTS[s])
        assert done["timings"]["total_s"] > 0 and "git_commit" in done["metadata"]
        assert "done.json" not in done["outputs"] and done["outputs"]
        for name in done["outputs"]:
            assert (out / s / name).is_file()
    # training stages: stacked policies that act, curves on the agents' grid, solved counts
    obs0 = jnp.asarray(np.load(out / "traj_reach" / "dataset.npz")["states"][0, 0])  # a real observation
    for s, n_evals in (("ppo_reach", cfg.ppo_config().n_evals), ("ddpg_lep1_force", cfg.ddpg_config("gaussian").n_evals),
                       ("ddpg_lep1_circle", cfg.ddpg_config("gaussian").n_evals)):
        pol = P.load_policies(out, s, cfg)
        assert pol.curves["curve"].shape == (cfg.lanes, n_evals)
        assert np.all(np.isfinite(pol.curves["curve"]))
        a = pol.act(jax.tree.map(lambda x: x[0], pol.params), obs0)
        assert a.shape == (7,) and bool(jnp.all(jnp.abs(a) <= 1.0))
        c = _done(out, s)["counts"]
        assert c["lanes"] == cfg.lanes and c["solved"] == int(pol.curves["solved"].sum())
        assert c["env_steps_per_lane"] == (cfg.ppo_steps if s == "ppo_reach" else cfg.ddpg_steps)
    # datasets: the counted policies x rollout_episodes noise-free episodes
    d1 = lep.load(out / "traj_reach" / "dataset.npz")
    c1 = _done(out, "traj_reach")["counts"]
    assert d1.count == c1["reach_used"] * cfg.rollout_episodes and d1.horizon == envs.make("reach").episode_length
    d2 = lep.load(out / "traj_force_circle" / "dataset.npz")
    c2 = _done(out, "traj_force_circle")["counts"]
    assert d2.count == (c2["force_used"] + c2["circle_used"]) * cfg.rollout_episodes
    assert d2.horizon == envs.make("circle").episode_length  # padded to the longer (circle) episodes
    # LEPs load against the envs they serve: LEP1 for tasks 1-3, LEP2 for task 4
    m1 = lep.load_lep(out / "lep1" / "lep.npz", env=envs.make("force"))
    lep.check_compatible(m1, envs.make("circle"))
    m2 = lep.load_lep(out / "lep2" / "lep.npz", env=envs.make("circle_force"))
    assert m2.config.h == cfg.lep_h and m2.config.hidden == cfg.lep_hidden
    assert _done(out, "lep2")["counts"]["ready_for"] == "circle_force"
    for s in ("lep1", "lep2"):  # validation NLLs recorded, with the state-independent reference
        c = _done(out, s)["counts"]
        assert all(np.isfinite(c[k]) for k in ("val_nll_init", "final_val_nll", "val_nll_marginal_gaussian"))
    hist = np.load(out / "lep2" / "history.npz")
    assert hist["step"][-1] == cfg.lep_steps and np.all(np.isfinite(hist["val_nll"]))
    assert P.stage_table(result).count("\n") == len(P.STAGES) + 2
    assert json.loads((out / "pipeline.json").read_text())["status"]["lep2"] == "ran"


def test_provenance_chain(first_run):
    cfg, out, _ = first_run
    ids = _run_ids(out)
    m1 = lep.load_lep(out / "lep1" / "lep.npz")
    (src1,) = m1.metadata["data"]["sources"]
    assert src1["source"] == "ppo:reach" and src1["env"] == "reach" and src1["noise_free"]
    assert src1["policy_stage_run_id"] == ids["ppo_reach"]
    assert m1.metadata["data"]["pipeline"]["dataset_run_id"] == ids["traj_reach"]
    sel = src1["selection"]  # how many solved is recorded, whatever was used
    curves = np.load(out / "ppo_reach" / "curves.npz")
    assert sel["n_solved"] == int(curves["solved"].sum()) and sel["n_policies"] == cfg.lanes
    assert sel["fallback_used"] == (sel["n_solved"] < cfg.min_policies)
    assert len(src1["instances"]) == len(src1["seeds"]) == sel["n_used"]
    m2 = lep.load_lep(out / "lep2" / "lep.npz")
    srcs = m2.metadata["data"]["sources"]
    assert [s["source"] for s in srcs] == ["ddpg+lep1:force", "ddpg+lep1:circle"]
    assert [s["env"] for s in srcs] == ["force", "circle"]
    for s, stage in zip(srcs, ("ddpg_lep1_force", "ddpg_lep1_circle")):
        assert s["policy_stage_run_id"] == ids[stage]
        assert s["exploration"]["lep_run_id"] == ids["lep1"] and s["exploration"]["lep_sources"] == ["ppo:reach"]
    assert m2.metadata["data"]["pipeline"]["dataset_run_id"] == ids["traj_force_circle"]
    assert m2.metadata["data"]["training"]["n_train"] + m2.metadata["data"]["training"]["n_held_out"] == \
        m2.metadata["data"]["count"]
    assert _done(out, "lep2")["inputs"] == {"traj_force_circle": ids["traj_force_circle"]}


def test_resume_rules(first_run, monkeypatch, capsys):
    cfg, out, _ = first_run
    ids0 = _run_ids(out)
    n_programs = len(P._PROGRAMS)

    # 1. a second run skips every stage: no training, no new program, done.json files untouched
    mtimes = {s: (out / s / "done.json").stat().st_mtime_ns for s in P.STAGES}
    assert all(r is None for r in P.plan(cfg, out).values())
    r2 = P.run_pipeline(cfg, out, verbose=False, compiler_options=FAST)
    assert all(r2.status[s] == "skipped" for s in P.STAGES), r2.status
    assert _run_ids(out) == ids0 and len(P._PROGRAMS) == n_programs and r2.seconds < 30
    assert {s: (out / s / "done.json").stat().st_mtime_ns for s in P.STAGES} == mtimes
    # ... also for a done.json written before a field existed (LATER_FIELDS: it had the default)
    done_path = out / "ddpg_lep1_force" / "done.json"
    rec = json.loads(done_path.read_text())
    assert rec["config"].pop("ddpg_num_envs") == 1
    done_path.write_text(json.dumps(rec))
    assert all(r is None for r in P.plan(cfg, out).values())
    with pytest.raises(P.StageConfigError, match=r"'ddpg_lep1_force'.*ddpg_num_envs"):
        P.plan(P.preset("tiny", ddpg_num_envs=2), out)

    # 2. a deleted done.json reruns that stage and every stage downstream of it, and nothing else
    (out / "ddpg_lep1_circle" / "done.json").unlink()
    downstream = {"ddpg_lep1_circle", "traj_force_circle", "lep2"}
    assert {s for s, r in P.plan(cfg, out).items() if r is not None} == downstream
    r3 = P.run_pipeline(cfg, out, verbose=False, compiler_options=FAST)
    assert {s for s in P.STAGES if r3.status[s] == "ran"} == downstream
    ids1 = _run_ids(out)
    assert all(ids1[s] == ids0[s] for s in set(P.STAGES) - downstream)
    assert all(ids1[s] != ids0[s] for s in downstream)
    assert len(P._PROGRAMS) == n_programs  # the rerun reused the compiled programs
    assert _done(out, "traj_force_circle")["inputs"]["ddpg_lep1_circle"] == ids1["ddpg_lep1_circle"]

    # 3. a changed config raises (nothing touched) ...
    cfg2 = P.preset("tiny", lep_steps=60)
    with pytest.raises(P.StageConfigError, match=r"'lep1'.*lep_steps"):
        P.run_pipeline(cfg2, out, verbose=False, compiler_options=FAST)
    assert _run_ids(out) == ids1
    # ... and with force that stage and everything after it rerun
    want = {"lep1", "ddpg_lep1_force", "ddpg_lep1_circle", "traj_force_circle", "lep2"}
    assert {s for s, r in P.plan(cfg2, out, force=True).items() if r is not None} == want
    r4 = P.run_pipeline(cfg2, out, verbose=False, force=True, compiler_options=FAST)
    assert {s for s in P.STAGES if r4.status[s] == "ran"} == want
    assert r4.reasons["lep1"] == "config changed (force)"
    assert np.load(out / "lep2" / "history.npz")["step"][-1] == 60
    ids2 = _run_ids(out)

    # 4. an interrupted stage (no done.json written) is redone on the next run, its debris cleared
    def broken(ctx, config):
        (ctx.dir / "partial.npz").write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setitem(P.RUNNERS, "lep2", broken)
    with pytest.raises(KeyboardInterrupt):
        P.run_pipeline(cfg2, out, verbose=False, redo=("lep2",), compiler_options=FAST)
    assert not (out / "lep2" / "done.json").exists() and (out / "lep2" / "partial.npz").exists()
    monkeypatch.undo()
    r5 = P.run_pipeline(cfg2, out, verbose=False, compiler_options=FAST)
    assert {s for s in P.STAGES if r5.status[s] == "ran"} == {"lep2"} and r5.reasons["lep2"] == "no done.json"
    assert not (out / "lep2" / "partial.npz").exists()
    assert all(_run_ids(out)[s] == ids2[s] for s in P.STAGES if s != "lep2")

    # 5. the CLI on the finished folder: every stage skipped, the table printed and saved
    spec = importlib.util.spec_from_file_location("continual_cli", REPO / "experiments" / "continual.py")
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    capsys.readouterr()
    assert cli.main(["--preset", "tiny", "--out", str(out), "--set", "lep_steps=60", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skipped") == len(P.STAGES) and "lep2" in printed and "val NLL" in printed
    assert (out / "stage_table.txt").read_text().count("skipped") == len(P.STAGES)
