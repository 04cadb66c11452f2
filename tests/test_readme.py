"""The README's code runs as written: every python block is executed (each in a fresh namespace; the
blocks are sized to compile and run in seconds to a minute on a cold CPU cache), every bash block is
valid bash and each of its `lepjax ...` commands parses with the real command-line parser. Files the
README shows or names exist (the GIF under 1 MB). The README stays a newcomer's page: at most
MAX_README_BYTES, starting with the two commands. The same holds for the reference documents
(docs/*.md, BENCHMARKS.md): their python blocks run, their bash blocks parse, their links exist."""
import contextlib
import io
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from lepjax import cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"^```(\w+)\n(.*?)^```", README, flags=re.S | re.M)
PYTHON = [b for lang, b in BLOCKS if lang == "python"]
BASH = [b for lang, b in BLOCKS if lang == "bash"]
MAX_GIF_BYTES = 1 << 20
MAX_README_BYTES = 8 * 1024  # issue 16: the README <= 8 KB, reference material in docs/
FIRST_COMMANDS = [  # what a newcomer runs on a fresh machine: the main job at its CPU size, the tests
    'python3 -m venv .venv && . .venv/bin/activate && pip install -e . && lepjax reproduce fig3 --preset quick',
    'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && pytest -q',
]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "BENCHMARKS.md"]


def _blocks(path):
    text = path.read_text(encoding="utf-8")
    return re.findall(r"^```(\w+)\n(.*?)^```", text, flags=re.S | re.M)


DOC_PYTHON = [(p, b) for p in DOCS for lang, b in _blocks(p) if lang == "python"]
DOC_BASH = [(p, b) for p in DOCS for lang, b in _blocks(p) if lang == "bash"]


def test_readme_has_python_and_bash_blocks():
    assert len(PYTHON) >= 1 and len(BASH) >= 3


def test_readme_is_short_and_starts_with_the_two_commands():
    assert len(README.encode("utf-8")) <= MAX_README_BYTES, len(README.encode("utf-8"))
    first = README.index("```")
    assert "\n## " not in README[:first], "the two commands come before any section"
    assert [ln for ln in BASH[0].splitlines() if ln.strip()] == FIRST_COMMANDS


def _run_block(code: str, name: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, name, "exec"), {"__name__": "__readme__"})
    assert out.getvalue().strip(), "the block prints what it shows"
    return out.getvalue()


@pytest.mark.parametrize("index", range(len(PYTHON)))
def test_python_block_runs_as_written(index):
    _run_block(PYTHON[index], f"<README python block {index}>")


@pytest.mark.parametrize("index", range(len(DOC_PYTHON)), ids=lambda i: f"{DOC_PYTHON[i][0].name}-{i}")
def test_docs_python_block_runs_as_written(index):
    path, code = DOC_PYTHON[index]
    printed = _run_block(code, f"<{path.relative_to(ROOT)} python block>")
    text = path.read_text(encoding="utf-8")
    for number in re.findall(r"(\d+\.\d+) MiB", printed):  # a number the block prints is the one the text quotes
        assert f"{number} MiB" in text, (path.name, number)


def lepjax_commands(block: str) -> list:
    """The argument lists of every `lepjax ...` command in a bash block (comments dropped, && chains split)."""
    commands = []
    for line in block.splitlines():
        words = shlex.split(line, comments=True)
        current = []
        for w in words + ["&&"]:
            if w in ("&&", ";", "||"):
                if current and current[0] == "lepjax":
                    commands.append(current[1:])
                current = []
            else:
                current.append(w)
    return commands


ALL_BASH = [("README.md", b) for b in BASH] + [(p.name, b) for p, b in DOC_BASH]


@pytest.mark.parametrize("index", range(len(ALL_BASH)), ids=lambda i: f"{ALL_BASH[i][0]}-{i}")
def test_bash_block_parses_and_its_lepjax_commands_exist(index):
    block = ALL_BASH[index][1]
    proc = subprocess.run(["bash", "-n"], input=block, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    parser = cli.build_parser()
    for argv in lepjax_commands(block):
        try:
            parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"`lepjax {' '.join(argv)}` does not parse")


def test_the_command_list_covers_every_command():
    shown = {argv[0] for b in BASH for argv in lepjax_commands(b)}
    assert shown == set(cli.HANDLERS), set(cli.HANDLERS) ^ shown


def test_files_the_readme_names_exist():
    for path in re.findall(r"\]\(([^)#]+)\)", README):  # images and links
        assert (ROOT / path).exists(), path
    gif = ROOT / "docs" / "force.gif"
    assert 0 < gif.stat().st_size < MAX_GIF_BYTES
    for path in ("notebooks/tour.ipynb", "docs/reference.md", "RESULTS.md", "BENCHMARKS.md"):
        assert path in README and (ROOT / path).exists(), path


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_links_of_the_documents_exist(path):
    for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8")):
        assert (path.parent / target).exists(), (path.name, target)
