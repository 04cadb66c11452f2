"""The campaign's plans (issue 14): the units and lanes of every preset, configs and their ``--set``,
the LEP fallback per stage, a results folder's split into units kept through refits of the cost
model, and the cost model against the committed paper units measured on a GPU."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from lepjax.experiments import campaign, configs, costs
from lepjax.experiments import lanes as LN
from lepjax.runtime import records

REPO = Path(__file__).resolve().parents[1]


def test_paper_plan_units_and_lanes():
    cfg = configs.preset("paper")
    units = campaign.plan(cfg)
    names = [u.name for u in units]
    assert names[:5] == ["ppo", "lep1", "lep1_ddpg", "lep2", "lep2_ddpg"]  # the pipeline's chain first
    assert {"noise.0", "noise.1"} <= set(names)
    lanes = [ln for u in units for ln in u.lanes]
    fig = [ln for ln in lanes if not ln.is_pipeline]
    assert len(fig) == len(set(fig)) == (6 + 6 + 18 + 50) * (5 + 5 + 4 + 1)  # one run per instance and setting
    assert sum(ln.is_pipeline for ln in lanes) == 300  # 100 PPO reach + 100 force + 100 circle policies
    by = {u.name: u for u in units}
    assert by["lep1"].deps == ("ppo",) and by["lep1_ddpg"].deps == ("lep1",) and by["lep2"].deps == ("lep1_ddpg",)
    assert all(u.est_s <= configs.UNIT_MINUTES * 60 for u in units)
    for u in units:  # memory: every DDPG unit's replay fits the unit budget
        if u.kind == "train" and u.program != "ppo":
            assert len(u.lanes) * costs.bytes_per_lane(cfg, cfg.total_steps) <= cfg.unit_memory_gib * 2**30


def test_paper3_plan_contains_paper_units_unchanged():
    paper = {u.name: u.digest for u in campaign.plan(configs.preset("paper"))}
    p3 = campaign.plan(configs.preset("paper3"))
    assert {u.name: u.digest for u in p3 if u.name in paper} == paper
    lanes = [ln for u in p3 for ln in u.lanes if not ln.is_pipeline]
    assert len(lanes) == len(set(lanes))
    assert {ln.seed for ln in lanes} == {0, 1, 2}
    assert {ln.method for ln in lanes} == {"gaussian", "ou", "pink", "gsde", "param_noise", "lep", "ppo"}
    assert {ln.agent for ln in lanes} == {"baselines", "lillicrap"}
    # every figure lane of paper3 is in exactly one unit
    assert len(lanes) == len(LN.figure_lanes(configs.preset("paper3")))


def test_lane_keys_and_instances_do_not_depend_on_config_sizes():
    small, big = configs.preset("paper", instances=(2, 2, 2, 2)), configs.preset("paper3")
    ln = [LN.Lane("fig4", "force", "ou", 0.2, 1, 0), LN.Lane("pipe", "reach", "ppo", 0.0, 1, 0)]
    import jax

    ka, kb = (jax.random.key_data(LN.lane_keys(c, ln)) for c in (small, big))
    np.testing.assert_array_equal(np.asarray(ka), np.asarray(kb))
    ia, ib = LN.instance_params(small, ln), LN.instance_params(big, ln)
    np.testing.assert_array_equal(np.asarray(ia.goal), np.asarray(ib.goal))
    other = LN.lane_keys(small, [LN.Lane("fig4", "force", "ppo", 0.0, 1, 0), LN.Lane("fig4", "force", "ou", 0.2, 2, 0)])
    kd = np.asarray(jax.random.key_data(other))
    np.testing.assert_array_equal(kd[0], np.asarray(ka)[0])  # same instance and seed: same key, any method
    assert not np.array_equal(kd[1], kd[0])


def test_config_validation_and_set_parsing():
    with pytest.raises(ValueError, match="unknown preset"):
        configs.preset("huge")
    with pytest.raises(ValueError, match="multiple of a DDPG cycle"):
        configs.preset("paper", eval_every=1000)
    with pytest.raises(ValueError, match="instances must be a sequence of >= 4"):
        configs.preset("paper", instances=(1, 2))
    cfg = configs.with_overrides(configs.preset("tiny"), ["seeds=2", "gaussian=0.1,0.3", "ppo=false", "figures=fig3,fig6"])
    assert (cfg.seeds, cfg.gaussian, cfg.ppo, cfg.figures) == (2, (0.1, 0.3), False, ("fig3", "fig6"))
    with pytest.raises(ValueError, match="unknown field 'sedes'"):
        configs.with_overrides(cfg, ["sedes=2"])
    with pytest.raises(ValueError, match="seeds=two"):
        configs.with_overrides(cfg, ["seeds=two"])


def test_param_noise_units_name_when_the_acting_copies_are_drawn():
    """Only param-noise units carry the perturbation rule (so a unit trained under another rule is not
    taken for one of them), and it follows the envs per lane."""
    from lepjax.experiments import units as U
    paper3 = configs.preset("paper3")
    assert paper3.ddpg_num_envs > 1
    for cfg, rule in ((paper3, "cycle start"), (dataclasses.replace(paper3, ddpg_num_envs=1), "episode start")):
        specs = {u.program: U.spec(cfg, u) for u in campaign.plan(cfg) if u.kind == "train"}
        assert specs["param_noise"]["param_noise_perturb"] == rule
        assert all("param_noise_perturb" not in sp for program, sp in specs.items() if program != "param_noise")


def test_lillicrap_set_changes_only_the_lillicrap_lanes(tmp_path):
    """``--set lillicrap_set=tau=...,hidden=AxB`` reaches the Lillicrap units' trainer and
    hyperparameters and their digests; every other unit keeps its digest; a bad item is one line."""
    from lepjax.experiments import units as U
    base = configs.preset("tiny", figures=("fig3",), lillicrap=True)
    cfg = configs.with_overrides(base, ["lillicrap_set=tau=0.05,hidden=8x8"])
    assert cfg.lillicrap_changes() == ({"hidden": (8, 8)}, {"tau": 0.05})
    before, after = ({u.name: u for u in campaign.plan(c)} for c in (base, cfg))
    lil = [n for n, u in after.items() if u.agent_preset == "lillicrap" and u.program == "noise"]
    assert lil and all(before[n].digest != after[n].digest for n in lil)
    assert all(before[n].digest == u.digest for n, u in after.items() if u.agent_preset != "lillicrap")
    tp = U.prepare_train(cfg, after[lil[0]], tmp_path, shapes_only=True)
    assert tp.acfg.hidden == (8, 8) and np.allclose(np.asarray(tp.args[2].tau), 0.05)
    noise = next(u for u in after.values() if u.program == "noise" and u.agent_preset == "baselines")
    tp = U.prepare_train(cfg, noise, tmp_path, shapes_only=True)
    assert tp.acfg.hidden == (64, 64) and np.allclose(np.asarray(tp.args[2].tau), 0.01)
    for bad, match in (("tau", "expected FIELD=VALUE"), ("hidden=8y8", "not a valid hidden"),
                       ("tau=2", "tau must lie in")):
        with pytest.raises(ValueError, match=f"lillicrap_set.*{match}"):
            configs.with_overrides(base, [f"lillicrap_set={bad}"])


def test_lep_fallback_is_per_stage_and_leaves_the_other_stages_digests():
    """``fallback_unsolved`` names the LEP stages that may train on the best unsolved policies; turning
    it on for lep2 keeps the digests of lep1 and of the units before it (done units stay valid)."""
    from lepjax.experiments import lep_units

    paper = configs.preset("paper")
    late = configs.with_overrides(paper, ["fallback_unsolved=lep2"])
    assert (paper.fallback_unsolved, late.fallback_unsolved) == ((), ("lep2",))
    assert configs.preset("tiny").fallback_unsolved == ("lep1", "lep2")
    assert campaign.config_from_dict({**paper.to_dict(), "fallback_unsolved": True}).fallback_unsolved == ("lep1", "lep2")
    before, after = ({u.name: u.digest for u in campaign.plan(c)} for c in (paper, late))
    changed = {n for n in before if before[n] != after[n]}
    assert changed == {"lep2", "lep2_ddpg"}
    with pytest.raises(ValueError, match="unknown fallback_unsolved stage 'lep3'"):
        configs.with_overrides(paper, ["fallback_unsolved=lep3"])
    final = np.array([0.5, 0.7, 0.6, 0.1])  # none at the threshold 0.9
    small = dataclasses.replace(late, min_policies=2, pipe_instances=4)
    use, rec = lep_units._select(final, 0.9, small, "lep2", "lep2 (circle)")
    assert use.tolist() == [1, 2] and rec["fallback_used"] and rec["n_solved"] == 0
    with pytest.raises(ValueError, match=r"lep1 \(reach\): only 0 of 4 .*--set fallback_unsolved=lep1,lep2"):
        lep_units._select(final, 0.9, small, "lep1", "lep1 (reach)")


def test_the_cost_model_matches_the_paper_units_measured_on_a_gpu():
    """Every committed unit of experiments/results/paper made with a config that folder records,
    and each one trained on a GPU within 15 % of the plan's estimate (train units: their train seconds
    against the estimate without compilation, which a unit compiled ahead does not wait for, and their
    compile seconds within the model's), so the budget a device call gives a worker starts only units
    that fit (a unit trained elsewhere, e.g. lep2 on a CPU, is not timed, nor one that shared its GPU
    with another unit, ``records.side_by_side``: the model is for a unit alone)."""
    results_dir = REPO / "experiments" / "results" / "paper"
    root = results_dir / "units"
    by_name = {}  # every unit of the configs that folder records (paper3's plan holds paper's units)
    for cfg in reversed(campaign.recorded_configs(results_dir)):
        by_name.update({u.name: (cfg, u) for u in campaign.plan(cfg)})
    done = [d.name for d in sorted(root.iterdir()) if (d / "record.json").exists()]
    on_gpu = [n for n in done if "H100" in records.read_record(root, n)["device"]
              or "H200" in records.read_record(root, n)["device"]]
    assert {"ppo", "lep1", "lep1_ddpg", "noise.0", "lep2_ddpg", "noise.1"} <= set(on_gpu)  # from the GPU runs
    beside = records.side_by_side({n: records.read_record(root, n) for n in done})
    assert beside["more_noise.0"] == ["more_noise.1"] and not beside["more_noise.2"]  # H100, 2026-12-22
    for name in done:
        rec = records.read_record(root, name)
        assert name in by_name and rec["digest"] == by_name[name][1].digest, f"{name}: made with another config"
        if name not in on_gpu or beside.get(name):
            continue
        cfg, u = by_name[name]
        if rec["kind"] == "lep":  # its LEPs in one program, or (recorded before) one program per h
            est = costs.lep_estimate_s(cfg, together=rec["counts"].get("lep_fit") == "together")
            assert abs(est - rec["wall_s"]) <= 0.15 * rec["wall_s"], (name, est, rec["wall_s"])
            continue
        t = rec["counts"]["timings"]
        est = costs.estimate_s(cfg, u.kind, u.program, len(u.lanes), cfg.total_steps, compile_included=False,
                               agent=u.lanes[0].agent)
        assert abs(est - t["train_s"]) <= 0.15 * t["train_s"], (name, est, t["train_s"])
        model = costs.compile_s(u.program)
        assert t["compile_s"] <= 1.15 * model, (name, t["compile_s"], model)


def _refit(monkeypatch, factor: float) -> None:
    """The cost model with every DDPG and PPO rate ``factor`` times as slow (a refit)."""
    g = dict(costs.GPU_COST)
    for k in ("env_floor_s", "env_s_per_ctrl", "grad_s", "grad_s_per_lane", "ppo_grad_s"):
        g[k] *= factor
    monkeypatch.setattr(costs, "GPU_COST", g)


def test_a_results_folder_keeps_its_units_through_a_refit_of_the_cost_model(tmp_path, monkeypatch):
    """The split into units is recorded (``unit_parts``) the first time a campaign runs, and read back
    after the cost model changed, so done units keep their names, lanes and digests; ``paper3`` in the
    same folder takes ``paper``'s split for the pools they share. A fresh folder follows the model."""
    paper = configs.preset("paper")
    campaign.note_config(tmp_path, campaign.frozen(tmp_path, paper))
    split = {u.name: (len(u.lanes), u.digest) for u in campaign.plan(campaign.resolve_config(tmp_path, "paper"))}
    _refit(monkeypatch, 2.0)
    fresh = campaign.plan(campaign.frozen(tmp_path / "new", paper))
    assert len([u for u in fresh if u.name.startswith("noise")]) > len([n for n in split if n.startswith("noise")])
    again = {u.name: (len(u.lanes), u.digest) for u in campaign.plan(campaign.resolve_config(tmp_path, "paper"))}
    assert again == split
    p3 = {u.name: (len(u.lanes), u.digest) for u in campaign.plan(campaign.resolve_config(tmp_path, "paper3"))}
    assert {n: p3[n] for n in split} == split
    recorded = campaign.resolve_config(tmp_path, "paper").unit_parts
    assert f"noise:{paper.total_steps}:baselines={sum(n.startswith('noise') for n in split)}" in recorded


def test_unit_parts_are_checked_and_a_recorded_split_over_memory_is_one_line():
    paper = configs.preset("paper")
    assert configs.with_overrides(paper, ["unit_parts=noise:1024000:baselines=3"]).unit_parts == (
        "noise:1024000:baselines=3",)
    for bad in ("noise", "noise=0", "noise=two"):
        with pytest.raises(ValueError, match=f"unit_parts item '{bad}': expected POOL=K"):
            configs.with_overrides(paper, [f"unit_parts={bad}"])
    tight = dataclasses.replace(paper, unit_parts=("noise:1024000:baselines=1",), unit_lanes=100)
    with pytest.raises(ValueError, match=r"unit_parts noise:1024000:baselines=1 gives units of 800 lanes, over the "
                                         r"100 that unit_memory_gib / unit_lanes allow; a results folder keeps the split"):
        campaign.plan(tight)
    three = campaign.plan(dataclasses.replace(paper, unit_parts=("noise:1024000:baselines=3",)))
    assert [len(u.lanes) for u in three if u.name.startswith("noise")] == [267, 267, 266]


def test_replan_recuts_only_the_pools_none_of_whose_units_has_run(tmp_path, capsys):
    """A refit of the cost model leaves a folder's split alone (``frozen``); ``replan`` cuts again the
    pools with no unit done or running, records that for every config holding the pool, and keeps
    the names and digests of the units of a pool with a done unit."""
    from lepjax import cli

    cfg = configs.preset("tiny")
    campaign.note_config(tmp_path, campaign.frozen(tmp_path, cfg))
    doc = records.read_json(tmp_path / "campaign.json")
    parts = dict(p.rsplit("=", 1) for p in doc["configs"]["tiny"]["unit_parts"])
    noise, ppo = next(k for k in parts if k.startswith("noise:")), next(k for k in parts if k.startswith("ppo:"))
    assert parts[noise] == parts[ppo] == "1"
    # as an older cost model would have cut them; a second config records the noise pool too
    parts.update({noise: "2", ppo: "2"})
    doc["configs"]["tiny"]["unit_parts"] = [f"{k}={v}" for k, v in parts.items()]
    doc["configs"]["other"] = {**doc["configs"]["tiny"], "unit_parts": [f"{noise}=2"]}
    records.write_json(tmp_path / "campaign.json", doc)
    old = {u.name: u for u in campaign.plan(campaign.resolve_config(tmp_path, "tiny"))}
    assert {"noise.0", "noise.1", "ppo.0", "ppo.1"} <= set(old)
    (tmp_path / "units" / "ppo.1").mkdir(parents=True)  # a done unit of the ppo pool
    records.write_json(tmp_path / "units" / "ppo.1" / records.RECORD, {"name": "ppo.1", "digest": old["ppo.1"].digest})

    assert campaign.replan(tmp_path, campaign.resolve_config(tmp_path, "tiny")) == {noise: (2, 1)}
    doc = records.read_json(tmp_path / "campaign.json")
    assert f"{noise}=1" in doc["configs"]["tiny"]["unit_parts"] and f"{ppo}=2" in doc["configs"]["tiny"]["unit_parts"]
    assert doc["configs"]["other"]["unit_parts"] == [f"{noise}=1"]
    new = {u.name: u for u in campaign.plan(campaign.resolve_config(tmp_path, "tiny"))}
    assert "noise" in new and "noise.0" not in new
    assert new["ppo.0"].digest == old["ppo.0"].digest and new["ppo.1"].digest == old["ppo.1"].digest
    assert len(new["noise"].lanes) == len(old["noise.0"].lanes) + len(old["noise.1"].lanes)

    assert cli.main(["campaign", "replan", str(tmp_path), "--preset", "tiny"]) == 0
    assert "re-cut nothing" in capsys.readouterr().out
    with pytest.raises(ValueError, match="holds no campaign"):
        campaign.replan(tmp_path / "none", cfg)


def test_paper3_units_fit_the_unit_budget_lillicrap_included():
    """The ``lillicrap`` preset's 400-300 gradient step costs per lane (``costs.GPU_COST``): its pools
    are cut into units that fit ``UNIT_MINUTES`` as the others are, and the model gives the train
    chunks measured on the H100 at 240 lanes (experiments/results/gpu/gemm_flags_h100_2026-12-22) and
    at 80 (campaign_h100_2026-12-22_s24), each within 5 %."""
    import json
    import re

    cfg = configs.preset("paper3")
    units = campaign.plan(cfg)
    assert all(u.est_s <= configs.UNIT_MINUTES * 60 for u in units), [(u.name, u.est_s) for u in units]
    lil = [u for u in units if u.name.startswith("lillicrap_noise")]
    assert len(lil) > 1 and sum(len(u.lanes) for u in lil) == 240
    gpu = REPO / "experiments/results/gpu"
    rows = [json.loads(x) for x in (gpu / "gemm_flags_h100_2026-12-22/lil_cublas.jsonl")
            .read_text().splitlines() if x.startswith("{")]
    measured = {240: next(r["seconds"] for r in rows if str(r.get("run", "")).startswith("chunk"))}
    probe = (gpu / "campaign_h100_2026-12-22_s24/lillicrap_noise_probe.txt").read_text()
    assert "(80 lanes)" in probe
    measured[80] = float(re.findall(r"([0-9.]+)s/chunk", probe)[-1])  # tqdm's running mean, 7 chunks
    n_chunks = cfg.total_steps // cfg.eval_every
    for lanes, chunk_s in measured.items():
        est = costs.estimate_s(cfg, "train", "noise", lanes, cfg.total_steps, compile_included=False,
                               agent="lillicrap")
        assert abs(est / n_chunks - chunk_s) <= 0.05 * chunk_s, (lanes, est / n_chunks, chunk_s)


def test_status_table_gives_the_estimated_minutes_left_beside_the_total():
    """``lepjax campaign status``'s last line: units done, and the estimated H100 minutes in all and of
    the units not done (the committed paper folder under ``paper3``: some done, some not)."""
    root = "experiments/results/paper"
    rows = campaign.status(root, campaign.resolve_config(root, "paper3"))
    states = {r["state"] for r in rows}
    assert "done" in states and states - {"done"}, states
    total = sum(r["est_s"] for r in rows) / 60
    left = sum(r["est_s"] for r in rows if r["state"] != "done") / 60
    assert 0 < left < total
    last = campaign.status_table(rows).strip().splitlines()[-1]
    done = sum(r["state"] == "done" for r in rows)
    assert last == (f"{done} of {len(rows)} units done; estimated {total:.0f} H100 minutes in all, "
                    f"{left:.0f} of them left")


def test_the_cost_breakdown_sums_to_each_estimate_and_prices_the_levers(tmp_path, capsys):
    """``costs.unit_breakdown_s``: every unit of the committed paper3 plan split into ``COST_PARTS`` that
    sum to its estimate, each part where it belongs (an LEP unit all "lep", PPO no gradient steps of
    DDPG's, DDPG + LEP its LSTM, the Lillicrap lanes their own rates); 64 envs per lane at the same
    gradient ratio divide the env steps' floor by 4 and leave the gradient steps; ``lepjax campaign
    status``'s line adds up to the table's total."""
    from lepjax.experiments.campaign_cli import cost_parts_line

    root = "experiments/results/paper"
    cfg = campaign.resolve_config(root, "paper3", ["fallback_unsolved=lep2"])
    g = costs.GPU_COST
    for u in campaign.plan(cfg):
        b = costs.unit_breakdown_s(cfg, u)
        assert tuple(b) == costs.COST_PARTS and min(b.values()) >= 0, (u.name, b)
        assert sum(b.values()) == pytest.approx(u.est_s, rel=1e-12), u.name
        nonzero = {k for k, v in b.items() if v > 0}
        if u.kind == "lep":
            assert nonzero == {"lep"}, u.name
        elif u.program == "ppo":
            assert nonzero == {"compile", "env_floor", "env_per_env", "eval", "ppo_update"}, u.name
        else:
            assert {"grad_floor", "grad_per_lane"} <= nonzero and "ppo_update" not in nonzero, u.name
            assert ("lstm" in nonzero) == (u.program == "lep"), u.name
            key = "lillicrap_grad_s" if u.agent_preset == "lillicrap" else "grad_s"
            n_grad = cfg.total_steps / (100 * cfg.ddpg_num_envs) * cfg.ddpg_train_steps
            assert b["grad_per_lane"] == pytest.approx(n_grad * len(u.lanes) * g[key + "_per_lane"]), u.name
    base = configs.preset("paper")
    wide = configs.with_overrides(base, ["ddpg_num_envs=64", "ddpg_train_steps=800"])
    b16, b64 = (costs.breakdown_s(c, "train", "noise", 364, c.total_steps) for c in (base, wide))
    assert b64["env_floor"] == pytest.approx(b16["env_floor"] / 4)
    assert b64["env_per_env"] == pytest.approx(b16["env_per_env"])  # the same env steps, 4x as wide
    assert (b64["grad_floor"], b64["grad_per_lane"]) == pytest.approx((b16["grad_floor"], b16["grad_per_lane"]))
    rows = campaign.status(root, cfg)
    line = cost_parts_line(cfg, rows)
    head = "estimated H100 minutes by part (in all / left): "
    assert line.startswith(head)
    pairs = [part.rsplit(" ", 3)[1::2] for part in line[len(head):].split(", ")]
    in_all, left = (sum(float(p[i]) for p in pairs) for i in (0, 1))
    assert in_all == pytest.approx(sum(r["est_s"] for r in rows) / 60, abs=0.05 * len(pairs))
    assert left == pytest.approx(sum(r["est_s"] for r in rows if r["state"] != "done") / 60, abs=0.05 * len(pairs))
    assert 0 < left < in_all
    from lepjax import cli

    assert cli.main(["campaign", "plan", str(tmp_path / "fresh"), "--preset", "tiny"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith(head)


@pytest.mark.slow  # two tiny DDPG train chunks traced: about 1 min of CPU
def test_units_alike_in_lanes_and_tasks_lower_to_one_program(tmp_path):
    """Two train units with as many lanes of one method and the same tasks (here: ``tiny`` fig 3's
    ``noise`` and, with 2 seeds, ``more_noise``: seed 0 and seed 1) lower to the same init and
    train-chunk programs: keys,
    task instances and hyperparameters are arguments, not constants, so the compilation cache serves a
    unit from another's compilation (docs/campaign.md). Each is lowered from cleared tracing caches: the
    first lowering in a process numbers XLA's helper functions differently from later ones."""
    import jax

    from lepjax.experiments import units as U

    cfg = configs.preset("tiny", figures=("fig3",), seeds=2)
    a, b = [u for u in campaign.plan(cfg) if u.program == "noise"]
    assert [ln.task for ln in a.lanes] == [ln.task for ln in b.lanes] and a.lanes != b.lanes

    def programs(unit):
        jax.clear_caches()
        tp = U.prepare_train(cfg, unit, tmp_path, shapes_only=True)
        return [lower().as_text() for _, lower in tp.lower_specs()]

    first, second = programs(a), programs(b)
    assert len(first) == 2 and first == second


def test_units_side_by_side_are_found_and_counted_once_in_device_time():
    """``records.side_by_side``: units of one worker whose runs overlap; not units of two workers,
    nor runs that only touch; ``collect.device_seconds`` counts overlapping runs of a worker once and
    a row without times by its wall seconds; the cost table says both totals."""
    from lepjax.experiments import collect

    rec = lambda w, a, b: {"worker": w, "start_unix_s": a, "end_unix_s": b, "wall_s": b - a}  # noqa: E731
    recs = {"a": rec("w1", 0, 100), "b": rec("w1", 50, 120), "c": rec("w1", 120, 150),
            "d": rec("w2", 10, 90), "e": {"worker": "w1", "wall_s": 7.0}}
    assert records.side_by_side(recs) == {"a": ["b"], "b": ["a"], "c": [], "d": []}
    rows = [{"unit": n, "kind": "train:noise", "lanes": 1, "env_steps_per_lane": 1, "wall_s": r["wall_s"],
             "compile_s": 0, "train_s": 0, "env_steps_per_s": 1, "est_s": 1, "device_peak_bytes": 0,
             "device": "gpu", "beside": records.side_by_side(recs).get(n, []),
             "span": (r.get("worker"), r.get("start_unix_s"), r.get("end_unix_s"))} for n, r in recs.items()]
    assert collect.device_seconds(rows) == 150 + 80 + 7.0  # w1: 0-150 once; w2: 80; e by its wall
    table = collect.cost_table(rows)
    assert "| a | train:noise |" in table and table.rstrip().endswith(
        f"5 units, {(100 + 70 + 30 + 80 + 7) / 60:.1f} minutes of wall time in all "
        f"({237 / 60:.1f} device minutes: units side by side counted once)")
