"""The device scripts of the campaign (experiments/device/), run on the CPU as a GPU window would run
them: ``campaign.sh start`` starts a detached worker and returns while it trains, ``campaign.sh
collect`` (a second call) waits for it and packs the finished units, ``unpack_units.sh`` brings the
archives into the results folder here, and the campaign there is then complete. The tiny fig-3
campaign: the programs of tests/test_campaign.py, from the persistent compilation cache."""
import json
import os
import subprocess
import sys
from pathlib import Path

from lepjax.experiments import campaign, configs

REPO = Path(__file__).resolve().parents[1]
DEVICE = REPO / "experiments" / "device"
TINY3 = configs.preset("tiny", figures=("fig3",))


def _call(mode, results, out, gpu_dir, call_s, budget="900", **env_extra):
    """One 'device call' of campaign.sh: its own $OUT, the worker's folder GPU_DIR kept across calls."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OUT=str(out), GPU_DIR=str(gpu_dir), SET="figures=fig3", CALL_S=str(call_s),
               GPU_CACHE=str(gpu_dir / "no-carried-cache"),
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.update(env_extra)
    args = ["bash", str(DEVICE / "campaign.sh"), mode, str(results), "tiny", budget]
    proc = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout


def test_start_collect_unpack_complete_the_campaign_here(tmp_path):
    results, gpu = tmp_path / "results", tmp_path / "gpu"
    probe = ('echo probe ran; echo $((6 * 7)); '
             'while kill -0 "$(cat "$WORKER_PID_FILE")" 2>/dev/null; do sleep 1; done; '
             'sleep 3; echo after the worker > "$PROBE_OUT/after.txt"')  # beside the worker, then after it
    first = _call("start", results, tmp_path / "out1", gpu, call_s=0,  # returns while the worker trains
                  PROBE=probe)
    assert "worker started" in first and "probe started" in first
    second = _call("collect", results, tmp_path / "out2", gpu, call_s=1100, PROBE_WAIT="1")
    assert "worker finished" in second and "probe finished" in second, second[-2000:]
    assert (tmp_path / "out2" / "probe_after.txt").read_text() == "after the worker\n"  # waited for, back
    archives = sorted(p.name for p in tmp_path.glob("out*/*.tar.gz"))
    units = [u.name for u in campaign.plan(TINY3)]
    assert archives == sorted(f"{u}.tar.gz" for u in units)  # each unit sent once, in one call or the other
    assert len(list(tmp_path.glob("out*/campaign.json"))) == 1  # the configs it ran, sent once
    assert (tmp_path / "out2" / "probe.log").read_text() == "probe ran\n42\n"  # its output, with every call
    assert "[campaign]" in (tmp_path / "out2" / "worker.log").read_text()  # and the worker's
    assert campaign.status(results, TINY3)[0]["state"] != "done"  # nothing lands here before the unpack
    for out in ("out1", "out2"):
        log = subprocess.run(["bash", str(DEVICE / "unpack_units.sh"), str(tmp_path / out), str(results)],
                             capture_output=True, text=True, check=True).stdout
        assert log.count("unpacked") == len(list((tmp_path / out).glob("*.tar.gz")))
    assert [r["state"] for r in campaign.status(results, TINY3)] == ["done"] * len(units)
    assert campaign.recorded_configs(results) == [campaign.frozen(tmp_path / "none", TINY3)]  # came with the units
    later = json.loads((results / "campaign.json").read_text())  # a config the worker recorded after the start
    later["configs"]["tiny:fig4"] = dict(later["configs"]["tiny:fig3"], figures=["fig4"])
    (tmp_path / "out5").mkdir()
    (tmp_path / "out5" / "campaign.json").write_text(json.dumps(later))
    log = subprocess.run(["bash", str(DEVICE / "unpack_units.sh"), str(tmp_path / "out5"), str(results)],
                         capture_output=True, text=True, check=True).stdout
    assert "campaign.json: added tiny:fig4" in log
    assert sorted(json.loads((results / "campaign.json").read_text())["configs"]) == ["tiny:fig3", "tiny:fig4"]
    assert not list((results / "units").glob(".tmp-*"))
    again = subprocess.run(["bash", str(DEVICE / "unpack_units.sh"), str(tmp_path / "out2"), str(results)],
                           capture_output=True, text=True, check=True).stdout
    assert "unpacked" not in again and "already here, kept" in again  # a finished unit is never replaced
    # the compilation cache travels to the next machine: packed by `cache`, restored by `start`
    made = tmp_path / "cache_a"
    (made / "sub").mkdir(parents=True)
    (made / "jit_x-cache").write_bytes(os.urandom(20 << 20))  # 20 MiB: two parts of at most 15 MiB
    (made / "sub" / "y").write_text("y")
    _call("cache", results, tmp_path / "out3", gpu, call_s=0, LEPJAX_CACHE_DIR=str(made))
    parts = sorted((tmp_path / "out3").glob("gpu_cache.tgz.part*"))
    assert len(parts) == 2 and all(p.stat().st_size <= 15 << 20 for p in parts)
    carried = tmp_path / "carried"
    carried.mkdir()
    for p in parts:
        (carried / p.name).write_bytes(p.read_bytes())
    fresh = tmp_path / "cache_b"
    log = _call("start", results, tmp_path / "out4", tmp_path / "gpu2", call_s=120, LEPJAX_CACHE_DIR=str(fresh),
                GPU_CACHE=str(carried))  # every unit is done: the worker has nothing to run
    assert "compilation cache restored: 2 programs" in log and "worker finished" in log, log[-2000:]
    assert (fresh / "jit_x-cache").read_bytes() == (made / "jit_x-cache").read_bytes()
    assert (fresh / "sub" / "y").read_text() == "y"


def test_measure_window_returns_its_files_and_keeps_the_cache_of_its_compile(tmp_path):
    """measure_window.sh (a window too short for a unit), step 1 left out, on the tiny campaign's noise
    unit: the compile-flag rows and kernel counts come back in at most the 8 files a call returns, and
    the compile with the shipped GPU options fills the kept cache that `campaign.sh cache` carries to
    the next machine."""
    out, keep = tmp_path / "out", tmp_path / "keep"
    out.mkdir()
    env = dict(os.environ, OUT=str(out), LEPJAX_CACHE_DIR=str(keep), PRESET="tiny", BATCHES="", CASES="ddpg:1:2:11",
               CALL_LIMIT_S="600", RUN_CHUNKS="1", PAIR_CHUNKS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run(["bash", str(DEVICE / "measure_window.sh"), "noise"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    names = sorted(p.name for p in out.iterdir())
    assert len(names) <= 8 and not [n for n in names if n.endswith(".err.tail")], names
    assert "default.jsonl" not in names, names  # XLA's defaults: left out unless DEFAULT_LIMIT_S is given
    assert {"shipped.jsonl", "whilecmd.jsonl", "err_tails.log", "kernels.json", "kernels.log"} <= set(names), names
    rows = [json.loads(line) for line in (out / "shipped.jsonl").read_text().splitlines() if line.startswith("{")]
    programs = {r["program"] for r in rows if "program" in r}
    assert "init" in programs and any("chunk" in p for p in programs), rows  # compiled ...
    assert any(r.get("run", "").startswith("chunk 1 of") for r in rows), rows  # ... and a train chunk run,
    pair = [r for r in rows if r.get("run") == "pair of 1 chunks each"]  # then two at once
    assert len(pair) == 1 and pair[0]["pair_ratio"] > 0, rows
    assert "ddpg:1:2:11" in json.loads((out / "kernels.json").read_text())["kernels"]
    assert any(keep.glob("jit_*")), "the shipped compile left nothing in the kept cache"


def test_slim_wheels_drops_the_viewer_and_test_data_and_their_record_lines(tmp_path):
    """A wheel with the members slim_wheels drops and some it keeps: the dropped ones and their RECORD
    lines go, every kept member is byte for byte the same, and RECORD names exactly the members left."""
    import zipfile
    sys.path.insert(0, str(DEVICE))
    try:
        import slim_wheels
    finally:
        sys.path.remove(str(DEVICE))
    kept = {"mujoco/__init__.py": b"import os\n", "mujoco/_render.cpython-312-x86_64-linux-gnu.so": b"\0" * 64,
            "mujoco/mjx/_src/io.py": b"x = 1\n", "mujoco/mjx/_src/test_util.py": b"y = 2\n"}
    dropped = {"mujoco/experimental/studio/ux.so": b"\1" * 999, "mujoco/_render_filament.cpython-312.so": b"\2",
               "mujoco/mjrf.py": b"from mujoco._render_filament import *\n",
               "mujoco/mjx/test_data/humanoid/humanoid.xml": b"<mujoco/>", "mujoco/mjx/_src/io_test.py": b"t\n"}
    record = "mujoco-3.17.0.dist-info/RECORD"
    wheel = tmp_path / "mujoco-3.17.0-cp312-cp312-manylinux_2_28_x86_64.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        for name, data in {**kept, **dropped}.items():
            z.writestr(name, data)
        z.writestr(record, "".join(f"{n},sha256=x,{len(d)}\n" for n, d in {**kept, **dropped}.items())
                   + f"{record},,\n")
    untouched = tmp_path / "glfw-2.11.1-py2.py3-none-any.whl"
    with zipfile.ZipFile(untouched, "w") as z:
        z.writestr("glfw/__init__.py", b"")
    before = untouched.read_bytes()
    slim_wheels.main(str(tmp_path))
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        assert names == {*kept, record}
        assert all(z.read(n) == d for n, d in kept.items())
        assert {line.split(",")[0] for line in z.read(record).decode().splitlines()} == names
    assert untouched.read_bytes() == before


def test_which_commit_matches_a_record_to_the_commit_its_code_came_from(tmp_path):
    """A small repo with lepjax/ and robots/: the working tree's digest (what a record names) equals
    its commit's (from git's blob ids), ignores bytecode caches and changes with one byte of code;
    which_commit.py finds the commit, and says "none" for code that was never committed."""
    from lepjax import io as lio
    sys.path.insert(0, str(DEVICE))
    try:
        import which_commit
    finally:
        sys.path.remove(str(DEVICE))
    repo = tmp_path / "repo"
    for rel, text in {"lepjax/a.py": "x = 1\n", "lepjax/sub/b.py": "y = 2\n", "robots/kuka_lwr/m.xml": "<mujoco/>\n",
                      "README.md": "not code\n"}.items():
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text(text)
    git = lambda *a: subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *a], cwd=repo,  # noqa: E731
                                    check=True, capture_output=True, text=True).stdout
    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "one")
    first = git("rev-parse", "HEAD").strip()
    (repo / "lepjax" / "__pycache__").mkdir()
    (repo / "lepjax" / "__pycache__" / "a.cpython-312.pyc").write_bytes(b"\0cache")
    digest = lio.tree_digest(repo)
    assert digest == which_commit.commit_digest(first, repo=repo)  # bytecode is not code
    (repo / "README.md").write_text("still not code\n")
    assert lio.tree_digest(repo) == digest
    (repo / "lepjax" / "a.py").write_text("x = 2\n")
    changed = lio.tree_digest(repo)
    assert changed != digest
    git("commit", "-q", "-am", "two")
    assert which_commit.commit_digest("HEAD", repo=repo) == changed
    # the script against this repo's history: a record of the first commit's code, one never committed
    records = []
    for name, d in (("old", digest), ("new", "0" * 16)):
        records.append(tmp_path / f"{name}.json")
        records[-1].write_text(json.dumps({"git_commit": "stale-dirty", "source_digest": d}))
    proc = subprocess.run([sys.executable, str(DEVICE / "which_commit.py"), "--repo", str(repo), *map(str, records)],
                          capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr  # one record matched no commit
    old, new = proc.stdout.splitlines()
    assert old.endswith(first[:12]) and "none in the last 2 commits" in new
    assert lio.source_digest() == lio.tree_digest(REPO)  # this checkout's, as records name it


def test_profile_after_worker_compiles_beside_it_then_profiles_once_it_exits(tmp_path):
    """The PROBE that profiles on the window's machine: compile-only at once, the timed and traced run
    only after the worker's pid is gone, both with the given cases and their files in PROBE_OUT (a stub
    python3 records the calls)."""
    stub = tmp_path / "bin" / "python3"
    stub.parent.mkdir()
    calls = tmp_path / "calls.txt"
    stub.write_text(f'#!/bin/bash\necho "$(date +%s.%N) $*" >> {calls}\n')
    stub.chmod(0o755)
    worker = subprocess.Popen(["sleep", "3"])
    (tmp_path / "worker.pid").write_text(str(worker.pid))
    env = dict(os.environ, PATH=f"{stub.parent}{os.pathsep}{os.environ['PATH']}", LIMIT_S="100",
               WORKER_PID_FILE=str(tmp_path / "worker.pid"), PROBE_OUT=str(tmp_path / "probe_out"))
    proc = subprocess.Popen(["bash", str(REPO / "experiments" / "bench" / "profile_after_worker.sh"), "--cases",
                             "ddpg:2:2:1", "--cycles", "1"], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    worker.wait()
    out, _ = proc.communicate(timeout=60)
    first, second = calls.read_text().splitlines()
    assert "--compile-only" in first and f"--out {tmp_path}/probe_out/kernels.json" in first
    assert "--trace" in second and "--time-budget-s 60" in second
    assert f"--out {tmp_path}/probe_out/profile.json" in second
    assert all("--cases ddpg:2:2:1 --cycles 1" in c for c in (first, second))
    assert float(second.split()[0]) - float(first.split()[0]) > 2.0  # the profile waited for the worker
    assert "worker exited" in out and proc.returncode == 0
