"""experiments/diagnose_policies.py on the committed paper campaign: the saved pipeline policies and
every scripted mode of the task, side by side, with bad input as one line."""
import sys
from pathlib import Path

import pytest

from lepjax.envs import scripted, success

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def diagnose_policies():
    sys.path.insert(0, str(REPO / "experiments"))
    import diagnose_policies as mod

    return mod


def test_saved_policies_beside_the_scripted_modes(diagnose_policies, tmp_path, capsys):
    out = tmp_path / "force.md"
    args = [str(REPO / "experiments/results/paper"), "--unit", "lep1_ddpg", "--task", "force", "--policies", "2",
            "--scripted-instances", "1", "--preset", "paper", "--out", str(out)]
    assert diagnose_policies.main(args) == 0
    text = out.read_text()
    assert text.startswith("# lep1_ddpg on force: 2 policies") and "normal force / F*" in text
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in text.splitlines() if line.startswith("| ")}
    assert "lep1_ddpg policies (lep, force)" in rows
    assert {f"scripted {m}" for m in scripted.modes("force")} <= set(rows)
    full = rows["scripted full"]  # the full solution passes the threshold and every physical criterion
    assert float(full[2].split()[0]) > success.threshold("force") and full[3] == "100%"
    assert rows["scripted hover"][3] == "0%"


def test_bad_input_is_one_line(diagnose_policies, tmp_path, capsys):
    results = str(REPO / "experiments/results/paper")
    assert diagnose_policies.main([results, "--task", "push", "--out", str(tmp_path / "x.md")]) == 2
    assert capsys.readouterr().err.strip() == (
        "diagnose_policies: --task push: expected one of ['circle', 'circle_force', 'force', 'reach']")
    assert diagnose_policies.main([results, "--preset", "paper", "--unit", "noise.7", "--out", str(tmp_path / "x.md")]) == 2
    assert "--unit noise.7: no such unit" in capsys.readouterr().err
    assert diagnose_policies.main([results, "--preset", "paper", "--unit", "noise.0", "--out", str(tmp_path / "x.md")]) == 2
    assert "noise.0 saved no force policies" in capsys.readouterr().err
