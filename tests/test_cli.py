"""The command line as a user meets it: flags checked under their own names, outputs checked before any
work, one-line errors (exit 2) for bad input and damaged files, Ctrl-C, help texts, RESULTS.md kept."""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lepjax import cli
from lepjax.experiments import results, train_run

ROOT = Path(__file__).resolve().parents[1]


def _err(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _subparsers(parser):
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_every_option_of_every_command_has_help_and_shows_its_default():
    parser = cli.build_parser()
    for name, sub in _subparsers(parser).items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help and action.help.strip(), f"lepjax {name} {action.option_strings or action.dest}: no help"
            if action.choices and action.option_strings:  # choices are listed in the usage line
                assert all(str(c) in sub.format_usage() + sub.format_help() for c in action.choices)
        text = sub.format_help()
        assert "(default:" in text or name in ("plot",), name
    assert "paper: the paper's" in _subparsers(parser)["reproduce"].format_help()  # presets explained
    assert "quick:" in parser.format_help()


@pytest.mark.parametrize("argv,flag", [
    (["train", "--steps", "-5"], "--steps"), (["train", "--lanes", "0"], "--lanes"),
    (["train", "--eval-episodes", "0"], "--eval-episodes"), (["train", "--sigma", "-1"], "--sigma"),
    (["train", "--task", "fly"], "--task"), (["train", "--noise", "loud"], "--noise"),
    (["bench", "env", "--lanes", "0"], "--lanes"), (["demo", "--instances", "0"], "--instances"),
    (["render", "--fps", "0"], "--fps"),
])
def test_bad_flags_are_named_as_the_user_typed_them(argv, flag, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    err = _err(capsys)
    assert len(err.strip().splitlines()) == 1 and f"argument {flag}" in err, err
    assert "replay_capacity" not in err and "n_real" not in err


def test_train_flags_that_do_not_fit_together_are_named(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["train", "--steps", "100"]) == 2
    assert "--steps 100 must be a multiple of --eval-every 51200" in _err(capsys)
    assert cli.main(["train", "--agent", "ppo", "--steps", "1000", "--eval-every", "1000"]) == 2
    err = _err(capsys)
    assert "--eval-every 1000 must be a multiple of n_steps * num_envs = 2048" in err and "eval_every" not in err
    assert cli.main(["train", "--steps", "200", "--eval-every", "100", "--num-envs", "3"]) == 2
    assert "--eval-every 100 must be a multiple of rollout_steps * --num-envs" in _err(capsys)


def _no_training(monkeypatch):
    def fail(*a, **k):
        raise AssertionError("trained before checking --out")

    monkeypatch.setattr(train_run, "make_setup", fail)


def test_train_checks_out_before_training(tmp_path, capsys, monkeypatch):
    _no_training(monkeypatch)
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert cli.main(["train", "--out", str(taken)]) == 2
    assert f"--out {taken}: is a file, not a folder" in _err(capsys)

    def read_only(*a, **k):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr("lepjax.io.tempfile.mkstemp", read_only)
    assert cli.main(["train", "--out", str(tmp_path / "ro")]) == 2
    assert "cannot write there (Read-only file system)" in _err(capsys)


@pytest.mark.parametrize("argv", [["demo", "--out", "{f}"], ["reproduce", "fig3", "--out", "{f}"],
                                  ["fit-lep", "--out", "{f}"], ["bench", "env", "--json", "{d}"],
                                  ["render", "--out", "{d}/x.gif/y.gif"], ["results", "--out", "{d}", "--path", "{d}"]])
def test_every_command_checks_its_outputs_first(argv, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    argv = [a.format(f=f, d=tmp_path) for a in argv]
    (tmp_path / "x.gif").write_text("x")
    assert cli.main(argv) == 2
    err = _err(capsys)
    assert ("--out" in err or "--json" in err or "--path" in err) and "error:" in err, err


def test_ctrl_c_says_the_run_was_interrupted_and_how_to_resume(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    for cmd in ("reproduce", "train"):
        monkeypatch.setitem(cli.HANDLERS, cmd, interrupted)
    assert cli.main(["reproduce", "fig3"]) == 130
    err = _err(capsys)
    assert "lepjax reproduce: interrupted; " in err and "run the same command again to resume" in err
    assert cli.main(["train"]) == 130
    assert "start over" in _err(capsys)


def test_damaged_files_are_named_with_the_fix(tmp_path, capsys):
    from lepjax.experiments import campaign, configs
    from lepjax.runtime import records

    cfg = configs.preset("tiny", figures=("fig3",))
    (unit,) = [u for u in campaign.plan(cfg) if u.name == "fig3-noise"]
    campaign.note_config(tmp_path, cfg)
    d = tmp_path / "units" / "fig3-noise"
    d.mkdir(parents=True)
    records.write_json(d / "record.json", {"digest": unit.digest, "counts": {}})
    bad = d / "curves.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    assert cli.main(["plot", "fig3", "--out", str(tmp_path)]) == 2
    err = _err(capsys)
    assert f"{bad} is truncated or corrupt" in err and f"delete {d}" in err and "rerun" in err
    # a read that does not go through lepjax.io (a plain np.load): still one line with the fix
    with pytest.raises(Exception) as e:
        np.load(bad)["curve"]
    assert "truncated or corrupt" in cli.damaged_file_message(e.value) and "delete it and rerun" in cli.damaged_file_message(e.value)
    # truncated config.json
    (tmp_path / "fig4").mkdir()
    (tmp_path / "fig4" / "config.json").write_text('{"config": {"preset": ')
    (tmp_path / "fig4" / "fig4_stats.json").write_text("{}")
    assert cli.main(["results", "--out", str(tmp_path)]) == 2
    assert "config.json is truncated or corrupt (JSON: Expecting value at line 1" in _err(capsys)


def _stats_row():
    return {"DDPG Gaussian sigma=0.2": {"fraction_solved": 0.0, "final_iqm": {"estimate": 0.1},
                                        "mean_curve_crossing": float("inf"), "final_iqr": 0.1}}


def _fake_run(out, fig, preset):
    d = out / fig
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"config": {"preset": preset}}))
    (d / f"{fig}_stats.json").write_text(json.dumps(_stats_row()))


def test_results_never_replaces_a_file_with_less(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tracked = tmp_path / "RESULTS.md"
    old = ROOT / "RESULTS.md"
    tracked.write_text(old.read_text())
    before = tracked.read_text()
    # the defaults, from a repo root without runs/quick: refused, nothing written
    assert cli.main(["results"]) == 2
    assert "--out runs/quick: no such folder" in _err(capsys) and tracked.read_text() == before
    # a run folder with fig4 only: the default target is that folder's own RESULTS.md
    _fake_run(tmp_path / "runs" / "quick", "fig4", "quick")
    assert cli.main(["results"]) == 0
    assert "| fig4 | " in (tmp_path / "runs" / "quick" / "RESULTS.md").read_text() and tracked.read_text() == before
    # writing it over the tracked file would drop the other figures (and a paper-scale fig4): refused
    # unless --force
    assert cli.main(["results", "--path", "RESULTS.md"]) == 2
    err = _err(capsys)
    lost = [f for f, preset in results.held_results(before).items() if f != "fig4" or preset in results.PAPER_SCALE]
    assert len(lost) >= 5 and f"--path RESULTS.md holds results for {', '.join(lost)}" in err and "--force" in err
    assert tracked.read_text() == before
    assert cli.main(["results", "--path", "RESULTS.md", "--force"]) == 0
    assert results.held_results(tracked.read_text()) == {"fig4": "quick"}
    # paper results are not replaced by a smaller preset
    tracked.write_text(tracked.read_text().replace("| quick |", "| paper |"))
    assert results.lost_results(tracked.read_text(), results.rows(tmp_path / "runs" / "quick")) == ["fig4"]
    # an empty run folder
    (tmp_path / "empty").mkdir()
    assert cli.main(["results", "--out", "empty"]) == 2
    assert "no figure has results there" in _err(capsys)


def test_no_warp_noise_on_import_and_the_module_runs():
    proc = subprocess.run([sys.executable, "-m", "lepjax.cli", "bench", "--help"], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    assert proc.returncode == 0 and "usage: lepjax bench" in proc.stdout
    assert "Failed to import" not in proc.stdout + proc.stderr


def test_results_with_a_campaign_under_way(tmp_path, capsys):
    run = tmp_path / "runs" / "quick"
    _fake_run(run, "fig4", "quick")
    assert cli.main(["results", "--out", str(run), "--campaign", str(tmp_path / "nowhere")]) == 2
    assert "--campaign " in _err(capsys) and not (run / "RESULTS.md").exists()  # checked before writing
    assert cli.main(["results", "--out", str(run), "--campaign", str(ROOT / results.PAPER_CAMPAIGN)]) == 0
    text = (run / "RESULTS.md").read_text()
    assert "| fig4 | " in text
    assert "## The paper-scale campaign so far" in text and "| ppo | done |" in text



def test_results_give_no_verdict_for_a_figure_drawn_partial(tmp_path):
    run = tmp_path / "runs" / "paper"
    _fake_run(run, "fig4", "paper")
    (run / "fig4" / "config.json").write_text(json.dumps({"config": {"preset": "paper"}, "runs": 24,
                                                          "expected_runs": 90}))
    (row,) = [r for r in results.rows(run) if r["fig"] == "fig4"]
    assert row["ours"].startswith("PARTIAL (24 of 90 runs): ") and row["verdict"] == "none: runs still to train"
    (run / "fig4" / "config.json").write_text(json.dumps({"config": {"preset": "paper"}, "runs": 90,
                                                          "expected_runs": 90}))
    (row,) = [r for r in results.rows(run) if r["fig"] == "fig4"]
    assert not row["ours"].startswith("PARTIAL") and row["verdict"] != "none: runs still to train"
