"""The README's code runs as written: every python block is executed (each in a fresh namespace; the
blocks are sized to compile and run in seconds to a minute on a cold CPU cache), every bash block is
valid bash and each of its `lepjax ...` commands parses with the real command-line parser. Files the
README shows or names exist (the GIF under 1 MB)."""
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


def test_readme_has_python_and_bash_blocks():
    assert len(PYTHON) >= 2 and len(BASH) >= 3


@pytest.mark.parametrize("index", range(len(PYTHON)))
def test_python_block_runs_as_written(index):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(PYTHON[index], f"<README python block {index}>", "exec"), {"__name__": "__readme__"})
    assert out.getvalue().strip(), "the block prints what it shows"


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


@pytest.mark.parametrize("index", range(len(BASH)))
def test_bash_block_parses_and_its_lepjax_commands_exist(index):
    block = BASH[index]
    proc = subprocess.run(["bash", "-n"], input=block, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    parser = cli.build_parser()
    for argv in lepjax_commands(block):
        try:
            parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"README: `lepjax {' '.join(argv)}` does not parse")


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
