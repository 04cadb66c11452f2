"""Run records: atomic writes, checked reads and the metadata every saved run carries.

* ``atomic_writer`` / ``atomic_write_bytes`` / ``atomic_write_text``: a file appears whole or not at
  all, with the mode a plain ``open`` would give (0666 less the umask).
* ``save_npz``: arrays into a deflated .npz atomically, byte for byte the same for the same arrays (fixed zip
  timestamps), so regenerated results compare equal as files.
* ``check_writable(path, flag)``: called by every command before it computes anything.
* ``read_json`` / ``load_npz``: every stored JSON / NPZ file lepjax reads goes through them; a missing,
  truncated or corrupt file raises ``lepjax.errors.UserError`` naming the file and what to do.
"""
import contextlib
import datetime
import functools
import hashlib
import json
import os
import platform
import subprocess
import tempfile
import zipfile
import zlib
from pathlib import Path

from lepjax.errors import UserError

NEW_FILE_MODE = 0o666  # what open(path, "w") asks for; the umask takes its bits off (POSIX creat)


def _umask() -> int:
    """The process umask. Linux reports it in /proc/self/status; elsewhere it is read by setting and
    restoring it (os.umask has no read-only form)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


@contextlib.contextmanager
def atomic_writer(path):
    """``with atomic_writer(path) as f: ...``: a binary file that becomes ``path`` atomically when the
    block ends (temp file in the same folder, fsync, rename); on an error it is removed, ``path``
    untouched. Lets large files (checkpoints) stream to disk instead of through one bytes object.
    The file gets mode 0666 less the umask, as ``open`` would give it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, NEW_FILE_MODE & ~_umask())  # mkstemp makes 0600: others could not read results
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (``atomic_writer``)."""
    with atomic_writer(path) as f:
        f.write(data)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


NPZ_DATE_TIME = (1980, 1, 1, 0, 0, 0)
"""Every member's zip timestamp (the format's earliest): ``np.savez`` stamps the current time, which made
two runs' identical arrays different files."""


def save_npz(path, **arrays) -> None:
    """``arrays`` into ``path`` as a deflated .npz that ``np.load`` reads, atomically and streamed
    (``atomic_writer``); the bytes depend only on the names, order and contents of the arrays. Deflated
    because results folders are committed and travel to the GPU machine (64 MiB a call): learning curves
    halve."""
    import numpy as np

    with atomic_writer(path) as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as z:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_DATE_TIME)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED  # zlib's default level: the same bytes every time
            with z.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def check_writable(path, flag: str = "--out", kind: str = "dir") -> Path:
    """Make sure a command can write its output ``path`` before it computes anything; returns it.

    kind "dir": ``path`` is a folder (created if missing) in which a file can be created; kind "file":
    ``path`` is a file (existing or not) whose folder can take a new file (atomic writes replace it by
    rename). Raises UserError "<flag> <path>: <what is wrong>; <what to do>" otherwise. A test file is
    created and removed, so read-only filesystems and missing permissions are caught."""
    if kind not in ("dir", "file"):
        raise ValueError(f"check_writable: kind must be 'dir' or 'file', got {kind!r}")
    path = Path(path)
    folder = path if kind == "dir" else path.parent
    if kind == "dir" and path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: is a file, not a folder; give a folder (it is created if missing)")
    if kind == "file" and path.is_dir():
        raise UserError(f"{flag} {path}: is a folder; give a file name")
    for parent in [folder, *folder.parents]:  # a file in the way of the folder path
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"{flag} {path}: {parent} is a file, not a folder; give another path")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".lepjax-write-check.")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise UserError(f"{flag} {path}: cannot write there ({e.strerror or e}); give a writable "
                        f"{'folder' if kind == 'dir' else 'path'}") from None
    return path


def _fix_text(path, fix) -> str:
    return fix.format(path=path) if fix else f"delete {path} and rerun to recreate it"


def read_json(path, what: str = "file", fix: str = None):
    """The JSON document at ``path``. A missing, unreadable, truncated or non-JSON file raises
    UserError "<what> <path> is <problem>; <fix>" (``fix`` may use ``{path}``; default: delete it and
    rerun)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{what} {path} does not exist; {_fix_text(path, fix)}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{what} {path} cannot be read ({getattr(e, 'strerror', None) or e}); "
                        f"{_fix_text(path, fix)}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise UserError(f"{what} {path} is truncated or corrupt (JSON: {e.msg} at line {e.lineno} column "
                        f"{e.colno}); {_fix_text(path, fix)}") from None


def load_npz(path, what: str = "file", fix: str = None, keys=None) -> dict:
    """Every array of the .npz at ``path``, read now, as {name: np.ndarray} (no pickles). A missing,
    truncated or corrupt file, or one without each of ``keys``, raises UserError naming ``path`` and
    ``fix`` (as ``read_json``)."""
    import numpy as np

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            out = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise UserError(f"{what} {path} does not exist; {_fix_text(path, fix)}") from None
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        raise UserError(f"{what} {path} is truncated or corrupt ({type(e).__name__}: {e}); "
                        f"{_fix_text(path, fix)}") from None
    missing = [k for k in (keys or ()) if k not in out]
    if missing:
        raise UserError(f"{what} {path} lacks {missing} (written by another lepjax version?); {_fix_text(path, fix)}")
    return out


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The repository's HEAD commit (with '-dirty' if the tree has changes), or 'unknown'; read once per
    process, so that a long run records the code it started with even if the tree moves on meanwhile
    (``lepjax.cli.main`` reads it first)."""
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return (sha + ("-dirty" if dirty else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


SOURCE_DIRS = ("lepjax", "robots")  # what a run executes: the package and the robot model


def is_source_file(rel: str) -> bool:
    """A file under ``SOURCE_DIRS`` that ``source_digest`` covers (not a bytecode cache)."""
    parts = rel.split("/")
    return (parts[0] in SOURCE_DIRS and "__pycache__" not in parts and not rel.endswith(".pyc")
            and not any(q.endswith(".egg-info") for q in parts))


def digest_of_blobs(entries) -> str:
    """16 hex digits over sorted ``(path, git blob id)`` pairs: ``source_digest`` of a working tree, or
    of a commit from ``git ls-tree -r`` (``experiments/device/which_commit.py``)."""
    lines = sorted(f"{rel} {blob}\n" for rel, blob in entries if is_source_file(rel))
    return hashlib.sha256("".join(lines).encode()).hexdigest()[:16]


def tree_digest(root) -> str:
    """``digest_of_blobs`` of the files under ``SOURCE_DIRS`` of the folder ``root``, read from disk."""
    root, entries = Path(root), []
    for d in SOURCE_DIRS:
        for f in sorted((root / d).rglob("*")):
            rel = f.relative_to(root).as_posix()
            if f.is_file() and is_source_file(rel):
                data = f.read_bytes()
                entries.append((rel, hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()))
    return digest_of_blobs(entries)


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """The code this process runs (``tree_digest`` of this checkout), computed from the files
    themselves: the same in every copy of one commit, also where a copy's ``.git`` is stale (a GPU
    machine's copy of the working tree names the session's first commit and calls later commits
    "-dirty"), so a record's code can be matched to a commit. Read once per process, as ``git_commit``."""
    return tree_digest(Path(__file__).resolve().parents[1])


def run_metadata(config: dict, with_time: bool = True) -> dict:
    """Config plus everything needed to reproduce a run: versions, device, git commit, and (left out with
    ``with_time=False``, for data files that should regenerate byte for byte) the time (UTC) and XLA_FLAGS."""
    import jax
    import mujoco

    import lepjax

    meta = {
        "config": json.loads(json.dumps(config, default=str)),
        "lepjax": lepjax.__version__,
        "git_commit": git_commit(),
        "source_digest": source_digest(),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "device": str(jax.devices()[0].device_kind),
        "python": platform.python_version(),
    }
    if with_time:
        meta["time_utc"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        meta["xla_flags"] = os.environ.get("XLA_FLAGS", "")  # compiler flags change speed (and bits), not the method
    return meta
