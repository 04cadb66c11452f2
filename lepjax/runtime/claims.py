"""One worker per unit: claims that several processes or hosts sharing a folder agree on.

``claim(folder, name, worker)`` creates ``<folder>/<name>.json`` only if it does not exist (a hard
link of the written claim: atomic on local and NFS file systems), so exactly one worker gets a unit;
the claim is refreshed by a heartbeat thread every ``HEARTBEAT_S`` while the unit runs. A claim whose
heartbeat is older than ``ttl_s`` belongs to a dead worker: the next worker renames it away (an atomic
rename, so one of several racing workers wins) and claims the unit itself. ``release`` deletes the claim.
"""
import errno
import json
import os
import socket
import threading
import time
import uuid
from pathlib import Path

HEARTBEAT_S = 20.0  # seconds between heartbeats of a held claim (ours)
CLAIM_TTL_S = 120.0  # a claim without a heartbeat for this long has expired (ours: 6 missed heartbeats)


def worker_id() -> str:
    """host:pid:random, unique per process."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"


def read(folder, name: str):
    """The claim on ``name`` as a dict (worker, host, pid, started, heartbeat), or None."""
    try:
        return json.loads((Path(folder) / f"{name}.json").read_text())
    except (OSError, ValueError):
        return None


def expired(info, ttl_s: float = CLAIM_TTL_S, now: float = None) -> bool:
    return info is None or (time.time() if now is None else now) - float(info.get("heartbeat", 0)) > ttl_s


_HELD = set()  # the claims this process holds, for ``release_all``
_HELD_LOCK = threading.Lock()


class Claim:
    """A held claim; ``release()`` when done (also a context manager). A lock orders the heartbeat's
    writes and ``release``, so no heartbeat writes the claim back once it is released."""

    def __init__(self, path: Path, info: dict):
        self.path, self.info = path, info
        self._stop, self._lock = threading.Event(), threading.Lock()
        with _HELD_LOCK:
            _HELD.add(self)
        self._thread = threading.Thread(target=self._beat, name=f"lepjax-claim-{path.stem}", daemon=True)
        self._thread.start()

    def _mine(self) -> bool:
        return (read(self.path.parent, self.path.stem) or {}).get("worker") == self.info["worker"]

    def _beat(self):
        while not self._stop.wait(HEARTBEAT_S):
            with self._lock:
                if self._stop.is_set() or not self._mine():
                    return  # released, or taken over by another worker once expired: never write over that
                self.info["heartbeat"] = time.time()
                tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex[:6]}")
                try:
                    tmp.write_text(json.dumps(self.info))
                    os.replace(tmp, self.path)
                except OSError:
                    pass

    def release(self) -> None:
        with self._lock:
            self._stop.set()
            try:
                if self._mine():
                    self.path.unlink()
            except OSError:
                pass
        with _HELD_LOCK:
            _HELD.discard(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def release_all(folder, worker: str) -> None:
    """Release every claim that ``worker`` of this process holds in ``folder``: after Ctrl-C, also one
    whose ``Claim`` the interrupt kept from reaching its caller."""
    with _HELD_LOCK:
        held = [c for c in _HELD if c.path.parent == Path(folder) and c.info["worker"] == worker]
    for c in held:
        c.release()


def _create(path: Path, info: dict) -> bool:
    """Create the claim file ``path`` holding ``info``, atomically and only if it does not exist: False
    if it does. The content is written first and hard-linked into place (atomic on local and NFS file
    systems), so a claim file is never half-written: an interrupt at any point leaves either no file of
    ours or a whole one that says it is ours. Where hard links are refused, ``O_CREAT | O_EXCL``."""
    tmp = path.with_name(f".claiming-{path.stem}-{uuid.uuid4().hex[:6]}")  # not *.json: never a claim
    try:
        tmp.write_text(json.dumps(info))
        try:
            os.link(tmp, path)
            return True
        except FileExistsError:
            return False
        except OSError as e:
            if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS):
                raise
        try:  # no hard links here: an interrupt right after the create may leave an empty file,
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)  # which expires as unreadable
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump(info, f)
        return True
    finally:
        tmp.unlink(missing_ok=True)


def claim(folder, name: str, worker: str, ttl_s: float = CLAIM_TTL_S):
    """A ``Claim`` on unit ``name`` for ``worker``, or None if a live claim of another worker holds it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    for _ in range(2):
        now = time.time()
        info = {"worker": worker, "host": socket.gethostname(), "pid": os.getpid(), "started": now, "heartbeat": now}
        held = None
        try:  # an interrupt (Ctrl-C) anywhere from here until the Claim is handed back frees our file
            if _create(path, info):
                held = Claim(path, info)
                return held
        except BaseException:
            if held is not None:
                held.release()
            elif read(folder, name) == info:  # ours, whole (a file of another worker stays)
                path.unlink(missing_ok=True)
            raise
        held = read(folder, name)
        if held is None:  # unreadable: still being written by its claimer, unless it is ttl_s old
            try:
                if time.time() - path.stat().st_mtime <= ttl_s:
                    return None
            except OSError:  # freed meanwhile: try again
                continue
        elif not expired(held, ttl_s):
            return None
        try:  # take over an expired (or unreadable) claim: one racing worker wins the rename
            os.rename(path, folder / f".expired-{name}-{uuid.uuid4().hex[:6]}.json")
        except OSError:
            return None
    return None


def active(folder, ttl_s: float = CLAIM_TTL_S) -> dict:
    """{unit name: claim info} of the live claims in ``folder``."""
    out = {}
    for p in Path(folder).glob("*.json"):
        if p.name.startswith("."):
            continue
        info = read(folder, p.stem)
        if info is not None and not expired(info, ttl_s):
            out[p.stem] = info
    return out


__all__ = ["Claim", "claim", "release_all", "read", "expired", "active", "worker_id", "HEARTBEAT_S", "CLAIM_TTL_S"]
