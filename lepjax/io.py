"""Run records: atomic writes and the metadata every saved run carries (config, versions, git commit)."""
import contextlib
import datetime
import json
import os
import platform
import subprocess
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_writer(path):
    """``with atomic_writer(path) as f: ...``: a binary file that becomes ``path`` atomically when the
    block ends (temp file in the same folder, fsync, rename); on an error it is removed, ``path``
    untouched. Lets large files (checkpoints) stream to disk instead of through one bytes object."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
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


def git_commit() -> str:
    """The repository's HEAD commit (with '-dirty' if the tree has changes), or 'unknown'."""
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return (sha + ("-dirty" if dirty else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_metadata(config: dict) -> dict:
    """Config plus everything needed to reproduce a run: versions, device, git commit, time."""
    import jax
    import mujoco

    import lepjax

    return {
        "config": json.loads(json.dumps(config, default=str)),
        "lepjax": lepjax.__version__,
        "git_commit": git_commit(),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "device": str(jax.devices()[0].device_kind),
        "python": platform.python_version(),
        "time_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
