"""The notebooks under ``notebooks/`` run top to bottom, so they cannot rot, and are stored with the
outputs of one real (small, non-TINY) run top to bottom, so they read in a browser without running
(refresh them with ``jupyter nbconvert --to notebook --execute --inplace notebooks/tour.ipynb``, the
``notebook`` extra).

No jupyter needed: each notebook's code cells are concatenated in order (IPython magics, lines starting
with ``%`` or ``!``, are dropped) and exec'd in one fresh namespace in a subprocess, with
``LEPJAX_NOTEBOOK_TINY=1`` (smoke-test sizes), ``MPLBACKEND=Agg`` and ``LEPJAX_NOTEBOOK_OUT`` a temp dir;
``LEPJAX_CACHE_DIR`` (the persistent compile cache, set by conftest) is inherited. Every cell prints a
marker first, so a failure names the cell (its index in the notebook, as Jupyter counts).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
# Files each notebook must leave in LEPJAX_NOTEBOOK_OUT (notebooks not listed: only that they run).
EXPECTED_FILES = {
    "tour.ipynb": ["ddpg_lanes.png", "lep_nll.png", "learning_curves.png", "lep_pointmass.npz",
                   "ddpg_lanes_state.npz"],
}
TIMEOUT_S = 1200  # a cold compile cache on a slow 2-core CPU; warm it takes a small fraction
MAX_NOTEBOOK_BYTES = 1_500_000  # stored outputs (a few PNG figures) stay small enough to review
MARKER = "### lepjax-notebook cell"
CELL_TYPES = ("code", "markdown", "raw")

# Runs in the subprocess: argv[1] is a JSON file with [[cell index, source], ...].
DRIVER = f"""
import json, sys, traceback
cells = json.load(open(sys.argv[1]))
ns = {{"__name__": "__main__"}}
for index, source in cells:
    print("{MARKER}", index, flush=True)
    print("{MARKER}", index, file=sys.stderr, flush=True)
    try:
        exec(compile(source, f"<notebook cell {{index}}>", "exec"), ns)
    except BaseException:
        traceback.print_exc()
        print("{MARKER} FAILED", index, file=sys.stderr, flush=True)
        sys.exit(1)
    sys.stdout.flush()
"""


def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def code_cells(path: Path):
    """[(index in the notebook, source without magics), ...] of the code cells of ``path``."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    out = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code":
            continue
        lines = [ln for ln in _source(cell).splitlines() if not ln.lstrip().startswith(("%", "!"))]
        out.append((i, "\n".join(lines) + "\n"))
    return out


def _failed_cell(stderr: str):
    marks = [ln.split()[-1] for ln in stderr.splitlines() if ln.startswith(MARKER)]
    return marks[-1] if marks else None


def test_notebooks_exist():
    assert NOTEBOOKS, f"no notebooks under {NOTEBOOK_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_valid_nbformat4(path):
    nb = json.loads(path.read_text(encoding="utf-8"))  # valid JSON
    assert nb.get("nbformat") == 4, f"{path.name}: nbformat {nb.get('nbformat')!r}, expected 4"
    minor = nb.get("nbformat_minor")
    assert isinstance(minor, int) and minor >= 0
    assert isinstance(nb.get("metadata"), dict) and isinstance(nb.get("cells"), list) and nb["cells"]
    ids = []
    for i, cell in enumerate(nb["cells"]):
        where = f"{path.name} cell {i}"
        assert cell.get("cell_type") in CELL_TYPES, f"{where}: cell_type {cell.get('cell_type')!r}"
        assert isinstance(cell.get("metadata"), dict), f"{where}: metadata must be a dict"
        src = cell.get("source")
        assert isinstance(src, str) or (isinstance(src, list) and all(isinstance(s, str) for s in src)), \
            f"{where}: source must be a string or a list of strings"
        if minor >= 5:  # nbformat 4.5 requires cell ids (unique, [a-zA-Z0-9-_]{1,64})
            cid = cell.get("id")
            assert isinstance(cid, str) and 1 <= len(cid) <= 64 and all(c.isalnum() or c in "-_" for c in cid), \
                f"{where}: bad id {cid!r}"
            ids.append(cid)
        if cell["cell_type"] == "code":
            assert isinstance(cell.get("outputs"), list), f"{where}: outputs must be a list"
        else:
            assert "outputs" not in cell and "execution_count" not in cell, f"{where}: code-only fields"
    assert len(ids) == len(set(ids)), f"{path.name}: duplicate cell ids"
    for i, source in code_cells(path):  # every code cell is valid Python (magics dropped)
        compile(source, f"<{path.name} cell {i}>", "exec")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_stored_with_the_outputs_of_one_real_run(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert path.stat().st_size < MAX_NOTEBOOK_BYTES, f"{path.name}: {path.stat().st_size} bytes of outputs"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in code]
    assert counts == list(range(1, len(code) + 1)), f"{path.name}: not run top to bottom in one go: {counts}"
    outputs = [o for c in code for o in c["outputs"]]
    assert not [o for o in outputs if o["output_type"] == "error"], f"{path.name}: a stored error"
    text = "".join("".join(o.get("text", "")) for o in outputs)
    assert "TINY=False" in text, f"{path.name}: outputs of a TINY (smoke-test) run"
    assert "/tmp/" not in text, f"{path.name}: outputs name a temporary folder (run it with the default OUT)"
    assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name}: no figure in the outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path):
    out_dir = tmp_path / "out"
    cells_file = tmp_path / "cells.json"
    cells = code_cells(path)
    cells_file.write_text(json.dumps(cells))
    env = {**os.environ, "LEPJAX_NOTEBOOK_TINY": "1", "MPLBACKEND": "Agg", "LEPJAX_NOTEBOOK_OUT": str(out_dir)}
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(cells_file)], cwd=path.parent, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    if proc.returncode != 0:
        print(proc.stdout[-3000:])  # the cells' own prints, shown by pytest on failure
        failed = _failed_cell(proc.stderr)
        first = {str(i): src.strip().splitlines()[0] if src.strip() else "" for i, src in cells}.get(failed, "?")
        pytest.fail(f"{path.name}: cell {failed} ({first!r}) failed (exit {proc.returncode}); "
                    f"stderr tail:\n{proc.stderr[-3000:]}")
    missing = [f for f in EXPECTED_FILES.get(path.name, [])
               if not (out_dir / f).is_file() or (out_dir / f).stat().st_size == 0]
    assert not missing, f"{path.name}: expected output files missing from {out_dir}: {missing}"
