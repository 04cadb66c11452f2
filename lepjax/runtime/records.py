"""Atomic unit directories and the reads that name the file when it is bad.

A unit's outputs become visible all at once: ``unit_dir(root, name)`` yields a fresh temporary folder
``<root>/.tmp-<name>-<id>``; when the block ends without error, ``record.json`` (the unit's record:
its spec digest, inputs, timings, metadata) is written into it last and the folder is renamed to
``<root>/<name>``. An error, a kill or a lost machine leaves at most a temporary folder, which
``clean_stale(root)`` removes; the unit is then simply not done. If another worker finished the same
unit first, its folder is kept and this one discarded.
"""
import contextlib
import json
import os
import shutil
import time
import uuid
from pathlib import Path

import numpy as np

from lepjax.errors import UserError
from lepjax.io import atomic_write_text
from lepjax.io import load_npz as io_load_npz
from lepjax.io import read_json as io_read_json

RECORD = "record.json"
TMP_PREFIX = ".tmp-"
STALE_TMP_S = 24 * 3600.0
"""A temporary unit folder untouched this long belongs to a dead worker (ours: units take minutes)."""


BadFile = UserError  # a stored file that cannot be read; the message names the file and what to do


def read_json(path, what: str = "record", fix: str = None):
    """``lepjax.io.read_json`` with the unit folders' default fix (delete and rerun)."""
    return io_read_json(path, what, fix)


def load_npz(path, what: str = "data", fix: str = None) -> dict:
    """``lepjax.io.load_npz``; the default fix deletes the unit folder and reruns it."""
    return io_load_npz(path, what, fix or f"delete {Path(path).parent} and rerun to recreate it")


def write_json(path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1, default=_jsonable, sort_keys=False) + "\n")


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def is_done(root, name: str) -> bool:
    return (Path(root) / name / RECORD).exists()


def read_record(root, name: str) -> dict:
    d = Path(root) / name
    return read_json(d / RECORD, f"unit {name}'s record", fix=f"delete {d} and rerun the campaign to redo the unit")


def side_by_side(recs: dict) -> dict:
    """Per unit name, the other units of ``recs`` (name -> record) that ran at the same time in the same
    worker process: their [start_unix_s, end_unix_s] overlap. Such units shared their device, so their
    seconds are not those of a unit alone (two 364-lane units on one H100 took 43 s per chunk each
    against 21 s alone). Records without both times overlap nothing."""
    span = {n: (r["worker"], r["start_unix_s"], r["end_unix_s"]) for n, r in recs.items()
            if r.get("worker") and r.get("start_unix_s") is not None and r.get("end_unix_s") is not None}
    return {n: sorted(m for m, (w2, a2, b2) in span.items() if m != n and w2 == w and a2 < b and a < b2)
            for n, (w, a, b) in span.items()}


@contextlib.contextmanager
def unit_dir(root, name: str, record: dict):
    """``with unit_dir(root, name, record) as tmp:`` write the unit's files into ``tmp``; on success
    ``record`` (updated by the block as it likes) is written as ``record.json`` and ``tmp`` becomes
    ``root/name``. Yields the temporary folder (a Path)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f"{TMP_PREFIX}{name}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        yield tmp
        write_json(tmp / RECORD, record)
        final = root / name
        try:
            os.rename(tmp, final)  # atomic; fails if another worker's copy is already there
        except OSError:
            if not (final / RECORD).exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)  # theirs is complete: keep it
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def clean_stale(root, max_age_s: float = STALE_TMP_S, *, all_of_them: bool = False) -> list:
    """Remove temporary unit folders older than ``max_age_s`` (or all: ``all_of_them``, when no other
    worker can be writing); returns their names."""
    root = Path(root)
    gone = []
    if not root.is_dir():
        return gone
    now = time.time()
    for p in root.glob(f"{TMP_PREFIX}*"):
        if p.is_dir() and (all_of_them or now - p.stat().st_mtime > max_age_s):
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p.name)
    return gone


def clean_unit(root, name: str) -> None:
    """Remove the temporary folders of unit ``name`` (call it holding the unit's claim: nobody else
    is writing them)."""
    for p in Path(root).glob(f"{TMP_PREFIX}{name}-*"):
        shutil.rmtree(p, ignore_errors=True)


__all__ = ["clean_unit", "BadFile", "read_json", "load_npz", "write_json", "is_done", "read_record", "unit_dir",
           "clean_stale", "side_by_side", "RECORD"]
