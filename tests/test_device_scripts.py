"""The device scripts of the campaign (experiments/device/), run on the CPU as a GPU window would run
them: ``campaign.sh start`` starts a detached worker and returns while it trains, ``campaign.sh
collect`` (a second call) waits for it and packs the finished units, ``unpack_units.sh`` brings the
archives into the results folder here, and the campaign there is then complete. The tiny fig-3
campaign: the programs of tests/test_campaign.py, from the persistent compilation cache."""
import os
import subprocess
import sys
from pathlib import Path

from lepjax.experiments import campaign, configs

REPO = Path(__file__).resolve().parents[1]
DEVICE = REPO / "experiments" / "device"
TINY3 = configs.preset("tiny", figures=("fig3",))


def _call(mode, results, out, gpu_dir, call_s, budget="900"):
    """One 'device call' of campaign.sh: its own $OUT, the worker's folder GPU_DIR kept across calls."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OUT=str(out), GPU_DIR=str(gpu_dir), SET="figures=fig3", CALL_S=str(call_s),
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    args = ["bash", str(DEVICE / "campaign.sh"), mode, str(results), "tiny", budget]
    proc = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout


def test_start_collect_unpack_complete_the_campaign_here(tmp_path):
    results, gpu = tmp_path / "results", tmp_path / "gpu"
    first = _call("start", results, tmp_path / "out1", gpu, call_s=0)  # returns while the worker trains
    assert "worker started" in first
    second = _call("collect", results, tmp_path / "out2", gpu, call_s=1100)
    assert "worker finished" in second, second[-2000:]
    archives = sorted(p.name for p in tmp_path.glob("out*/*.tar.gz"))
    units = [u.name for u in campaign.plan(TINY3)]
    assert archives == sorted(f"{u}.tar.gz" for u in units)  # each unit sent once, in one call or the other
    assert campaign.status(results, TINY3)[0]["state"] != "done"  # nothing lands here before the unpack
    for out in ("out1", "out2"):
        log = subprocess.run(["bash", str(DEVICE / "unpack_units.sh"), str(tmp_path / out), str(results)],
                             capture_output=True, text=True, check=True).stdout
        assert log.count("unpacked") == len(list((tmp_path / out).glob("*.tar.gz")))
    assert [r["state"] for r in campaign.status(results, TINY3)] == ["done"] * len(units)
    assert not list((results / "units").glob(".tmp-*"))
    again = subprocess.run(["bash", str(DEVICE / "unpack_units.sh"), str(tmp_path / "out2"), str(results)],
                           capture_output=True, text=True, check=True).stdout
    assert "unpacked" not in again and "already here, kept" in again  # a finished unit is never replaced
