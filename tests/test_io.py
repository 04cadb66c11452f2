"""lepjax.io: atomic writes respect the umask; check_writable, read_json and load_npz name the file and the fix."""
import errno
import json
import os
import stat
import zipfile

import numpy as np
import pytest

from lepjax import io as lio
from lepjax.errors import UserError


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_get_the_mode_open_would_give(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        lio.atomic_write_text(tmp_path / "a.md", "x")
        with lio.atomic_writer(tmp_path / "b.npz") as f:
            f.write(b"y")
        with open(tmp_path / "plain.txt", "w") as f:  # the reference: a plain open under this umask
            f.write("z")
    finally:
        os.umask(old)
    for name in ("a.md", "b.npz", "plain.txt"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert lio._umask() == old


def test_check_writable_refuses_a_file_in_the_way(tmp_path):
    f = tmp_path / "taken"
    f.write_text("x")
    with pytest.raises(UserError, match=r"^--out .*taken: is a file, not a folder"):
        lio.check_writable(f)
    with pytest.raises(UserError, match=r"--out .*taken/sub: .*taken is a file, not a folder"):
        lio.check_writable(f / "sub")
    with pytest.raises(UserError, match=r"^--json .*: is a folder; give a file name"):
        lio.check_writable(tmp_path, "--json", kind="file")
    assert lio.check_writable(tmp_path / "new" / "dir") == tmp_path / "new" / "dir"
    assert (tmp_path / "new" / "dir").is_dir() and not list((tmp_path / "new" / "dir").iterdir())  # no probe left
    assert lio.check_writable(tmp_path / "new2" / "f.json", kind="file").parent.is_dir()


def test_check_writable_reports_a_read_only_filesystem(tmp_path, monkeypatch):
    def read_only(*a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(lio.tempfile, "mkstemp", read_only)
    with pytest.raises(UserError, match=r"^--out .*: cannot write there \(Read-only file system\); give a writable folder"):
        lio.check_writable(tmp_path / "x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_check_writable_reports_a_folder_without_write_permission(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(UserError, match="cannot write there"):
            lio.check_writable(ro)
    finally:
        ro.chmod(0o700)


def test_read_json_names_a_truncated_file_and_the_fix(tmp_path):
    p = tmp_path / "timings.json"
    p.write_text('{"format": "x",\n "programs": {')
    with pytest.raises(UserError, match=r"^run record .*timings.json is truncated or corrupt \(JSON: .* line 2 "
                                         r"column \d+\); delete .*timings.json and rerun to retrain it$"):
        lio.read_json(p, "run record", "delete {path} and rerun to retrain it")
    with pytest.raises(UserError, match="does not exist"):
        lio.read_json(tmp_path / "missing.json")
    p.write_text(json.dumps({"a": 1}))
    assert lio.read_json(p) == {"a": 1}


def test_load_npz_names_a_corrupt_file_and_missing_arrays(tmp_path):
    good = tmp_path / "g.npz"
    np.savez(good, a=np.arange(3))
    assert lio.load_npz(good, keys=("a",))["a"].tolist() == [0, 1, 2]
    with pytest.raises(UserError, match=r"lacks \['b'\]"):
        lio.load_npz(good, "group curves", keys=("a", "b"))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(good.read_bytes()[:40])  # truncated archive
    with pytest.raises(UserError, match=r"^group curves .*bad.npz is truncated or corrupt \(.*\); delete .*bad.npz and "
                                         r"rerun to retrain that group$"):
        lio.load_npz(bad, "group curves", "delete {path} and rerun to retrain that group")
    bad.write_bytes(b"not a zip at all")
    with pytest.raises(UserError, match="bad.npz is truncated or corrupt"):
        lio.load_npz(bad)


def test_save_npz_is_the_same_bytes_for_the_same_arrays_and_loads_back(tmp_path, monkeypatch):
    import time

    arrays = {"curve": np.linspace(0, 1, 7, dtype=np.float32).reshape(7, 1), "n": np.int64(3),
              "meta": np.asarray(json.dumps({"a": 1})), "flags": np.array([True, False])}
    lio.save_npz(tmp_path / "a.npz", **arrays)
    monkeypatch.setattr(time, "time", lambda: 2e9)  # another day: np.savez would stamp it into the zip
    monkeypatch.setattr(time, "localtime", lambda *a: time.struct_time((2033, 5, 18, 3, 33, 20, 2, 138, 0)))
    lio.save_npz(tmp_path / "b.npz", **arrays)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "b.npz") as z:
        assert list(z) == list(arrays)
        for k, v in arrays.items():
            assert z[k].dtype == np.asarray(v).dtype
            np.testing.assert_array_equal(z[k], v)
    lio.save_npz(tmp_path / "c.npz", **{**arrays, "n": np.int64(4)})
    assert (tmp_path / "c.npz").read_bytes() != (tmp_path / "a.npz").read_bytes()
    with zipfile.ZipFile(tmp_path / "a.npz") as z:  # deflated: committed results folders stay small
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    lio.save_npz(tmp_path / "big.npz", curve=np.zeros((400, 20)))
    assert (tmp_path / "big.npz").stat().st_size < 400 * 20 * 8 / 10


def test_git_commit_is_read_once_per_process(monkeypatch):
    import subprocess

    first = lio.git_commit()
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: (_ for _ in ()).throw(OSError("no git now")))
    assert lio.git_commit() == first  # a long run names the code it started with
    lio.git_commit.cache_clear()
    assert lio.git_commit() == "unknown"
    lio.git_commit.cache_clear()


def test_run_metadata_names_the_compiler_flags_except_in_reproducible_files(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_autotune_level=0")
    meta = lio.run_metadata({"a": 1})
    assert meta["xla_flags"] == "--xla_gpu_autotune_level=0" and meta["config"] == {"a": 1} and "time_utc" in meta
    stable = lio.run_metadata({"a": 1}, with_time=False)
    assert "xla_flags" not in stable and "time_utc" not in stable
