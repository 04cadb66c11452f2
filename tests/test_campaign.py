"""The campaign (issue 14) end to end: units that run start to finish and leave nothing behind when cut, resumption across calls with the numbers of one uninterrupted run, two workers
sharing one results folder (plans, configs and the cost model: test_campaign_plan.py; claims:
test_claims.py).

The end-to-end runs use the ``tiny`` preset on fig 3 alone (one task: four small units), which
compile in a few minutes on a 2-core CPU and then come from the persistent compilation cache."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lepjax.experiments import campaign, collect, configs, lep_units, pilots
from lepjax.runtime import records

REPO = Path(__file__).resolve().parents[1]
TINY3 = configs.preset("tiny", figures=("fig3",))


def test_a_failed_unit_stops_the_run_unless_keep_going(tmp_path, monkeypatch):
    """By default a failed unit stops the run; with ``stop_on_error=False`` (``--keep-going``) the
    units that do not need it still run, the failure is recorded, and the CLI exits with one line
    naming it."""
    import types

    from lepjax import cli

    def fake_run(config, unit, units_root, **kw):
        if unit.name == "fig3-lep1":
            raise ValueError("fig3-lep1 (reach): only 0 of 2 policies reached the threshold")
        records.write_json(Path(units_root) / unit.name / "record.json", {"unit": unit.name, "wall_s": 0.0})
        return {"wall_s": 0.0}

    monkeypatch.setattr(campaign.U, "prepare_train", lambda *a, **k: types.SimpleNamespace(init=types.SimpleNamespace(n_devices=2)))
    monkeypatch.setattr(campaign.U, "run", fake_run)
    with pytest.raises(ValueError, match="only 0 of 2"):
        campaign.run(tmp_path / "a", TINY3, verbose=False, parallel=1)
    assert sorted(p.name for p in (tmp_path / "a" / "units").iterdir()) == ["fig3-ppo"]
    out = campaign.run(tmp_path / "b", TINY3, verbose=False, parallel=1, stop_on_error=False)
    assert out["ran"] == ["fig3-ppo", "fig3-noise"] and out["failed"] == ["fig3-lep1"] and not out["done"]
    assert "only 0 of 2" in json.loads((tmp_path / "b" / "failed" / "fig3-lep1.json").read_text())["error"]
    monkeypatch.setattr(collect, "plot", lambda *a, **k: {})
    rc = cli.main(["campaign", "run", str(tmp_path / "c"), "--preset", "tiny", "--set", "figures=fig3", "--keep-going"])
    assert rc != 0 and sorted(p.name for p in (tmp_path / "c" / "units").iterdir()) == ["fig3-noise", "fig3-ppo"]


def test_unit_dir_is_all_or_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with records.unit_dir(tmp_path, "u", {"x": 1}) as d:
            (d / "curves.npz").write_bytes(b"half")
            raise RuntimeError("killed")
    assert not (tmp_path / "u").exists() and not list(tmp_path.iterdir())
    with records.unit_dir(tmp_path, "u", {"x": 1}) as d:
        (d / "a.txt").write_text("ok")
    assert records.is_done(tmp_path, "u") and records.read_record(tmp_path, "u") == {"x": 1}
    (tmp_path / "u" / "record.json").write_text('{"x": ')
    with pytest.raises(records.BadFile, match=r"u.*record.json is truncated or corrupt.*delete"):
        records.read_record(tmp_path, "u")


def _tables(results):
    return {p.name: p.read_text().split("\n", 1)[1] for p in sorted(Path(results).glob("fig*/fig*_table.md"))}


PROVENANCE = {"record.json", "config.json", "campaign.json"}  # wall seconds, time, commit, device: differ


def _result_files(results) -> dict:
    """Every file a campaign writes (units, figures, tables, statistics) but its provenance records."""
    root = Path(results)
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in PROVENANCE and "claims" not in p.relative_to(root).parts}


def _curves(results):
    return {p.parent.name: records.load_npz(p)["curve"] for p in sorted(Path(results).glob("units/*/curves.npz"))}


@pytest.fixture(scope="module")
def one_call(tmp_path_factory):
    """The tiny fig-3 campaign run through in one call, one unit after the other."""
    d = tmp_path_factory.mktemp("campaign") / "one"
    out = campaign.run(d, TINY3, verbose=False, parallel=1)
    collect.plot(d, TINY3)
    return d, out


def test_campaign_runs_to_the_end_and_plots(one_call):
    d, out = one_call
    assert out["done"] and out["ran"] == [u.name for u in campaign.plan(TINY3)] and not out["failed"]
    rows = campaign.status(d, TINY3)
    assert all(r["state"] == "done" for r in rows)
    rec = records.read_record(d / "units", "fig3-lep1")
    assert rec["counts"]["selection"]["reach"]["fallback_used"] and set(rec["counts"]["leps"]) == {"10"}
    assert (d / "units" / "fig3-lep1" / "lep_h10.npz").exists()
    from lepjax.runtime.programs import compiler_options  # the record says how its programs were compiled

    opts = compiler_options("cpu", TINY3.cpu_fast_compile)
    assert records.read_record(d / "units", "fig3-noise")["compiler_options"] == (opts or {})
    assert (d / "fig3" / "fig3.png").exists()
    table = (d / "fig3" / "fig3_table.md").read_text()
    assert "DDPG + LEP h10" in table and "Exploration" in table and "LEP held-out NLL" in table
    again = campaign.run(d, TINY3, verbose=False)  # nothing left to do
    assert again["ran"] == [] and again["done"]


def test_an_lep_unit_trains_its_leps_in_one_program_as_one_by_one(one_call, tmp_path, monkeypatch):
    """The LEP unit of h = 6 and 10 (the tiny fig-3 campaign's policies), its LEPs trained as lanes of
    one program (as on a GPU) and one program per h (as on a CPU): the same LEPs up to float rounding,
    and the record says which."""
    import shutil

    import jax

    from lepjax import lep

    cfg = configs.with_overrides(TINY3, ["lep_h=6"])
    by_name = {u.name: u for u in campaign.plan(cfg)}
    leps = {}
    for together in (False, True):
        monkeypatch.setattr(lep_units, "lep_fit_together", lambda together=together: together)
        root = tmp_path / str(together)
        shutil.copytree(one_call[0] / "units" / "fig3-ppo", root / "fig3-ppo")
        rec = campaign.U.run(cfg, by_name["fig3-lep1"], root, sources=[by_name["fig3-ppo"]])
        assert rec["counts"]["lep_fit"] == ("together" if together else "one_by_one")
        assert set(rec["counts"]["leps"]) == {"6", "10"}
        leps[together] = {h: lep.load_lep(root / "fig3-lep1" / f"lep_h{h}.npz").params for h in (6, 10)}
    for h in (6, 10):
        a, b = jax.tree.leaves(leps[False][h]), jax.tree.leaves(leps[True][h])
        assert len(a) == len(b) == 7  # norm mean, std; lstm w_x, w_h, b; head w, b
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-5, err_msg=f"h {h}")


def test_plot_says_which_units_a_figure_waits_for_and_partial_draws_it(one_call, tmp_path, capsys):
    """The tiny fig-3 campaign without its noise unit: ``plot all`` draws nothing and names the unit and
    the runs still to train; ``--partial`` draws fig 3 from the runs there are, marked PARTIAL."""
    import shutil

    from lepjax import cli, experiments

    d = tmp_path / "partial"
    (d / "units").mkdir(parents=True)
    shutil.copy(one_call[0] / "campaign.json", d / "campaign.json")
    for u in campaign.plan(TINY3):
        if u.name != "fig3-noise":
            shutil.copytree(one_call[0] / "units" / u.name, d / "units" / u.name)
    n_noise = sum(len(u.lanes) for u in campaign.plan(TINY3) if u.name == "fig3-noise")
    want = collect.expected_runs(TINY3, "fig3")
    assert experiments.waiting("all", d) == [f"fig3 (tiny): {want - n_noise} of {want} runs trained; units fig3-noise "
                                             "still to run"]
    assert cli.main(["plot", "all", "--out", str(d)]) == 0
    out = capsys.readouterr().out
    assert "rewritten in" in out and ": none" in out and "not drawn, fig3 (tiny)" in out and "fig3-noise" in out
    assert not (d / "fig3").exists()
    assert cli.main(["plot", "fig3", "--out", str(d)]) == 2
    assert "units fig3-noise still to run (--partial draws them)" in capsys.readouterr().err
    assert cli.main(["plot", "all", "--out", str(d), "--partial"]) == 0
    assert "rewritten in" in capsys.readouterr().out
    table = (d / "fig3" / "fig3_table.md").read_text()
    assert "PARTIAL" in table.splitlines()[0] and "| PPO" in table and "| DDPG + LEP" in table and "| DDPG Gaussian" not in table
    assert experiments.waiting("all", one_call[0]) == []
    # the noise unit's lane trained as a pilot completes the figure: the table of one call, but its first line
    assert _pilot_script().main([str(d), "--unit", "fig3-noise", "--fig", "fig3"]) == 0
    assert experiments.waiting("all", d) == []
    assert cli.main(["plot", "all", "--out", str(d)]) == 0
    head, body = (d / "fig3" / "fig3_table.md").read_text().split("\n", 1)
    assert "PARTIAL" not in head and head.endswith("; 1 of the runs trained as pilots (experiments/pilot_lanes.py)")
    assert body == _tables(one_call[0])["fig3_table.md"]
    assert json.loads((d / "fig3" / "config.json").read_text())["runs_from_pilots"] == 1


def test_two_calls_give_the_numbers_of_one(one_call, tmp_path):
    d1, _ = one_call
    d2 = tmp_path / "two"
    first = campaign.run(d2, TINY3, max_units=2, verbose=False, parallel=1)
    assert len(first["ran"]) == 2 and not first["done"]
    assert [r["state"] for r in campaign.status(d2, TINY3)] == ["done", "done", "ready", "ready"]
    second = campaign.run(d2, TINY3, verbose=False, parallel=1)
    assert second["done"] and len(second["ran"]) == 2
    collect.plot(d2, TINY3)
    c1, c2 = _curves(d1), _curves(d2)
    assert c1.keys() == c2.keys()
    for k in c1:
        np.testing.assert_array_equal(c1[k], c2[k])
    assert _tables(d1) == _tables(d2)
    f1, f2 = _result_files(d1), _result_files(d2)  # the results regenerate byte for byte
    assert f1.keys() == f2.keys() and any(k.endswith(".png") for k in f1) and any(k.endswith(".npz") for k in f1)
    assert [k for k in f1 if f1[k] != f2[k]] == []


def test_units_trained_side_by_side_give_the_files_of_one_by_one(one_call, tmp_path, monkeypatch):
    import threading

    both_in = threading.Barrier(2, timeout=300)  # ppo and noise (both ready at the start) must run at once
    real_run = campaign.U.run

    def run_unit(config, unit, *args, **kw):
        if unit.name in ("fig3-ppo", "fig3-noise"):
            both_in.wait()
        return real_run(config, unit, *args, **kw)

    monkeypatch.setattr(campaign.U, "run", run_unit)
    out = campaign.run(tmp_path, TINY3, verbose=False, parallel=2)
    assert out["done"] and out["parallel"] == 2 and out["ran"] == [u.name for u in campaign.plan(TINY3)]
    collect.plot(tmp_path, TINY3)
    f1, f2 = _result_files(one_call[0]), _result_files(tmp_path)
    assert f1.keys() == f2.keys() and [k for k in f1 if f1[k] != f2[k]] == []


def test_a_different_config_is_refused_in_the_same_folder(one_call):
    d, _ = one_call
    with pytest.raises(ValueError, match="made with another config"):
        campaign.run(d, configs.with_overrides(TINY3, ["seed=5"]), verbose=False)


def _cli(results, *extra):
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    return [sys.executable, "-m", "lepjax.cli", "campaign", "run", str(results), "--preset", "tiny",
            "--set", "figures=fig3", *extra], env


def test_unit_killed_midway_leaves_no_trace_and_reruns_cleanly(tmp_path, one_call):
    cmd, env = _cli(tmp_path, "--only", "fig3-noise")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 600
    while time.time() < deadline and not list((tmp_path / "units").glob(".tmp-fig3-noise-*")):
        time.sleep(0.2)
    assert list((tmp_path / "units").glob(".tmp-fig3-noise-*")), "the unit never started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "units" / "fig3-noise").exists()
    assert campaign.status(tmp_path, TINY3)[0]["state"] in ("ready", "running")  # the dead claim expires
    (tmp_path / "claims" / "fig3-noise.json").unlink()  # as after its expiry
    out = campaign.run(tmp_path, TINY3, only=["fig3-noise"], verbose=False)
    assert out["ran"] == ["fig3-noise"] and not list((tmp_path / "units").glob(".tmp-*"))
    np.testing.assert_array_equal(_curves(tmp_path)["fig3-noise"], _curves(one_call[0])["fig3-noise"])


def test_ctrl_c_with_units_side_by_side_frees_them_and_says_how_to_resume(tmp_path):
    """SIGINT while two units train in threads and the next ones compile ahead: the command exits
    at once with its one line, no claim is left, and a rerun finishes the campaign cleanly."""
    cmd, env = _cli(tmp_path)
    env["LEPJAX_PARALLEL_UNITS"] = "2"  # fig3-ppo and fig3-noise train at once
    # A shell's background job (`bash .ci/run &`) ignores SIGINT, and a child inherits an ignored signal
    # (Python then never installs its handler); a caught one is reset to the default at exec.
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    finally:
        signal.signal(signal.SIGINT, before)
    deadline = time.time() + 900
    while time.time() < deadline and len(list((tmp_path / "claims").glob("*.json"))) < 2:
        time.sleep(0.2)
    assert len(list((tmp_path / "claims").glob("*.json"))) == 2, "the two units never started side by side"
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out[-2000:]
    assert time.time() - t0 < 30, f"exit took {time.time() - t0:.0f} s after SIGINT"
    assert "lepjax campaign: interrupted; finished units are kept" in out and "Traceback" not in out
    assert not list((tmp_path / "claims").glob("*.json"))  # freed now, not after the claims' expiry
    rerun = campaign.run(tmp_path, TINY3, verbose=False)
    assert rerun["done"] and not list((tmp_path / "units").glob(".tmp-*"))


def test_two_workers_share_a_campaign_without_running_a_unit_twice(tmp_path):
    procs = []
    for w in ("w1", "w2"):
        cmd, env = _cli(tmp_path, "--worker", w)
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    logs = [p.communicate(timeout=1500)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), logs
    units = [u.name for u in campaign.plan(TINY3)]
    workers = {u: records.read_record(tmp_path / "units", u)["worker"] for u in units}
    assert set(workers.values()) <= {"w1", "w2"}
    started = [line for log in logs for line in log.splitlines() if line.startswith("[campaign]") and "lanes" in line]
    assert sorted(line.split(":")[0] for line in started) == sorted(f"[campaign] {u}" for u in units)


def _pilot_script():
    import importlib.util

    spec = importlib.util.spec_from_file_location("pilot_lanes", REPO / "experiments" / "pilot_lanes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_lane_trains_the_same_in_a_merged_program_as_alone(one_call, tmp_path, capsys):
    """The fig-3 Gaussian lane of the tiny campaign, alone in its noise unit (one branch), and merged
    with an OU lane (a switch of two branches, two lanes): the same run up to float rounding."""
    d1, _ = one_call
    both = configs.with_overrides(TINY3, ["ou=0.2"])
    (unit,) = [u for u in campaign.plan(both) if u.name == "fig3-noise"]
    assert [ln.method for ln in unit.lanes] == ["gaussian", "ou"]
    campaign.run(tmp_path, both, only=["fig3-noise"], verbose=False)
    merged = records.load_npz(tmp_path / "units" / "fig3-noise" / "curves.npz")
    alone = records.load_npz(d1 / "units" / "fig3-noise" / "curves.npz")
    np.testing.assert_allclose(merged["curve_normalised"][0], alone["curve_normalised"][0], rtol=0, atol=1e-5)
    np.testing.assert_allclose(merged["explore"][0], alone["explore"][0], rtol=1e-4, atol=1e-4)
    assert not np.allclose(merged["curve_normalised"][1], merged["curve_normalised"][0])  # the OU lane differs
    # a pilot of the OU lane (experiments/pilot_lanes.py): alone, in <results>/pilots, the same run
    pilot = _pilot_script()
    assert pilot.main([str(tmp_path), "--unit", "fig3-noise", "--fig", "fig3", "--method", "ou"]) == 0
    (unit, curves), = pilots.finished(tmp_path, both)
    assert [(ln.method, ln.instance) for ln in unit.lanes] == [("ou", 0)] and unit.name.startswith("pilot-fig3-noise-")
    np.testing.assert_allclose(curves["curve_normalised"][0], merged["curve_normalised"][1], rtol=0, atol=1e-5)
    assert pilots.finished(tmp_path, TINY3) == []  # another config's pilot: not counted
    assert "| fig3 | ou | 0.2 | 1 |" in (tmp_path / "pilots" / "pilots.md").read_text()
    capsys.readouterr()
    assert pilot.main([str(tmp_path), "--unit", "nope", "--fig", "fig3"]) == 2
    assert pilot.main([str(tmp_path), "--unit", "fig3-noise", "--fig", "fig3", "--method", "pink"]) == 2
    assert pilot.main([str(tmp_path), "--unit", "fig3-noise", "--fig", "fig3", "--seeds", "1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and "--unit 'nope': not a train unit" in err[0]
    assert "it holds ['fig3 gaussian 0.2', 'fig3 ou 0.2'] (seeds [0])" in err[1]
    assert "--seeds [1]: no lane of unit fig3-noise matches" in err[2]
    assert [ln.seed for ln in pilots.pilot_unit(both, "fig3-noise", "fig3", seeds=[0]).lanes] == [0, 0]


def test_compare_sensitivity_sets_each_pilot_lane_beside_the_same_lane_of_the_base_campaign():
    """experiments/compare_sensitivity.py on the committed sensitivity folder: one row per pilot lane,
    its base value read from the base campaign's unit holding that lane, and the changed field named."""
    sys.path.insert(0, str(REPO / "experiments"))
    import compare_sensitivity

    folder, base = REPO / "experiments/results/sensitivity/ddpg_train_steps_800", REPO / "experiments/results/paper"
    text = compare_sensitivity.compare(folder, base)
    assert "Changed: `ddpg_train_steps` 200 -> 800." in text
    cfg = campaign.resolve_config(folder, "paper")
    base_cfg = campaign.resolve_config(base, "paper")
    base_units = collect.finished_train_units(base, base_cfg)
    lanes = [(u, c, j) for u, c in pilots.finished(folder, cfg) for j in range(len(u.lanes))]
    assert lanes
    for u, c, j in lanes:
        ln = u.lanes[j]
        _, _, bc, bj = next(x for x in collect.lanes_of(base_units, ln.fig) if x[0] == ln)
        row = f"| {ln.fig} | {ln.method} | {ln.value:g} | {ln.instance} | {bc['curve_normalised'][bj][-1]:.3f} | " \
              f"{c['curve_normalised'][j][-1]:.3f} |"
        assert row in text, row


def test_compare_sensitivity_gives_the_paired_standard_error_and_orders_instances_by_number():
    """The committed 64-envs folder (fig 5: instances 0-11): each group's mean final difference comes
    with std / sqrt(n) of the per-lane differences, recomputed here from the lane rows, and instance 10
    follows 9, not 1."""
    sys.path.insert(0, str(REPO / "experiments"))
    import compare_sensitivity

    text = compare_sensitivity.compare(REPO / "experiments/results/sensitivity/ddpg_num_envs_64",
                                       REPO / "experiments/results/paper")
    rows = [r.split("|")[1:-1] for r in text.splitlines() if r.startswith("| fig5 | gaussian | 0.5 | ")]
    lanes = [r for r in rows if len(r) == 10]
    assert [int(r[3]) for r in lanes] == sorted(int(r[3]) for r in lanes) and len(lanes) >= 12
    diff = np.array([float(r[5]) - float(r[4]) for r in lanes])  # rounded to 3 decimals in the table
    (group,) = [r for r in rows if len(r) == 9]
    assert abs(float(group[7]) - diff.mean()) < 2e-3
    assert abs(float(group[8]) - diff.std(ddof=1) / np.sqrt(len(diff))) < 2e-3



def test_compare_sensitivity_times_the_threshold_per_instance_from_its_lane_rows():
    """The committed 64-envs folder's fig 3 LEP lanes (4 h x 6 instances): the time-to-threshold row's
    medians, later / same / sooner counts and per-instance mean delay with its s.e. over instances,
    recomputed here from the per-lane rows ("never" counted one evaluation past the end)."""
    sys.path.insert(0, str(REPO / "experiments"))
    import compare_sensitivity

    assert compare_sensitivity.first_at_threshold([0.1, 0.8, 0.9], [10, 20, 30], 0.8) == 20
    assert compare_sensitivity.first_at_threshold([0.1, 0.2, 0.3], [10, 20, 30], 0.8) == 40
    text = compare_sensitivity.compare(REPO / "experiments/results/sensitivity/ddpg_num_envs_64",
                                       REPO / "experiments/results/paper")
    cells = [r.split("|")[1:-1] for r in text.splitlines() if r.startswith("| fig3 | lep | ")]
    lanes = [c for c in cells if len(c) == 10]
    (timing,) = [c for c in cells if len(c) == 9 and "," in c[2]]
    num = lambda x: 1_075_200.0 if x.strip() == "never" else float(x.replace(",", ""))
    old, new = np.array([num(c[8]) for c in lanes]), np.array([num(c[9]) for c in lanes])
    instances = np.array([int(c[3]) for c in lanes])
    delay = np.array([(new - old)[instances == i].mean() for i in sorted(set(instances))])
    assert len(lanes) == int(timing[3]) == 24 and int(timing[8]) == len(delay) == 6
    assert timing[4].strip() == f"{np.median(old):,.0f} / {np.median(new):,.0f}"
    assert timing[5].strip() == f"{(new > old).sum()} / {(new == old).sum()} / {(new < old).sum()}"
    assert abs(float(timing[6].replace(",", "")) - delay.mean()) < 1
    assert abs(float(timing[7].replace(",", "")) - delay.std(ddof=1) / np.sqrt(len(delay))) < 1
    assert "| fig4 | lep | 100 | 6 | 1,075,200" not in text  # no lane there reaches the threshold: no row


def test_compare_sensitivity_gives_lep_speed_up_in_each_protocol_as_the_ratio_of_mean_times():
    """speedup_rows: LEP against Gaussian on lanes that all reach the threshold, so the RMST is the
    mean first time at it and the speed-up mean(Gaussian) / mean(LEP): 1 in the base protocol (the same
    times), 2 here on seed 0 (LEP twice as soon), 1 here on seed 1, their ratio on both; a row with
    one lane is set against the other row's lane of its instance and seed; a lane on another
    evaluation grid is refused."""
    sys.path.insert(0, str(REPO / "experiments"))
    import compare_sensitivity

    steps = np.arange(1, 9) * 100.0
    hit = lambda i: np.where(np.arange(8) >= i, 0.9, 0.1)  # noqa: E731  first at the threshold: steps[i]
    lanes = []
    for inst, (g, l_here) in enumerate([(3, 1), (5, 2), (7, 3)]):
        lanes.append(("fig3", "gaussian", 0.5, inst, 0, steps, hit(g), hit(g), 0.8))
        lanes.append(("fig3", "lep", 10.0, inst, 0, steps, hit(g), hit(l_here), 0.8))
        lanes.append(("fig3", "gaussian", 0.5, inst, 1, steps, hit(g), hit(g), 0.8))
        lanes.append(("fig3", "lep", 10.0, inst, 1, steps, hit(g), hit(g), 0.8))
    rows = compare_sensitivity.speedup_rows(lanes)
    cells = {r.split("|")[4].strip(): [c.strip() for c in r.split("|")[1:-1]] for r in rows}
    assert sorted(cells) == ["0", "1", "all"] and len(rows) == 3
    assert cells["all"][:5] == ["fig3", "LEP h 10", "gaussian 0.5", "all", "6 / 6"]
    assert all(c[5].startswith("1.00 [1.00, 1.00]") for c in cells.values())
    t_g, t_l = steps[[3, 5, 7]], steps[[1, 2, 3]]
    assert float(cells["0"][6].split()[0]) == round(t_g.mean() / t_l.mean(), 2)
    assert cells["1"][6].startswith("1.00 [1.00, 1.00]")
    assert float(cells["all"][6].split()[0]) == round(2 * t_g.mean() / (t_l.mean() + t_g.mean()), 2)
    (only_0,) = compare_sensitivity.speedup_rows(lanes + [("fig3", "lep", 25.0, 0, 0, steps, hit(3), hit(1), 0.8)])[3:]
    assert "| LEP h 25 | gaussian 0.5 | all | 1 / 1 |" in only_0  # Gaussian's lane of LEP h 25's instance and seed
    lanes.append(("fig3", "gaussian", 0.5, 3, 0, steps * 2, hit(3), hit(3), 0.8))
    with pytest.raises(ValueError, match="different env steps"):
        compare_sensitivity.speedup_rows(lanes)


def test_compare_sensitivity_names_the_lillicrap_change_and_how_to_rerun_it():
    """A paper3 sensitivity folder (the committed ``lillicrap_tau_0.01``): the changed preset field
    is named, and the command it prints carries the preset it needs."""
    sys.path.insert(0, str(REPO / "experiments"))
    import compare_sensitivity

    folder = REPO / "experiments/results/sensitivity/lillicrap_tau_0.01"
    text = compare_sensitivity.compare(folder, REPO / "experiments/results/paper", "paper3")
    assert "Changed: `lillicrap_set` () -> ('tau=0.01',)." in text and "--preset paper3" in text
    assert "| fig3 | ou | 0.2 | 0 |" in text
