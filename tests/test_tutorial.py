"""The tutorial (docs/tutorial.md) runs as written: every ``console`` block, verbatim.

Each ``$ `` line of a ```console block is run by bash (a trailing backslash continues it) in one
fresh folder holding the tutorial's files (docs/tutorial/), in the order the page gives them,
with this Python's ``bin`` first on PATH (so ``pstopt`` and ``python`` are the installed ones)
and the output and error streams merged, unbuffered.
Every command must exit 0, and every output line the page shows under a command (the lines up
to the next ``$ ``; ``...`` stands for lines left out) must appear in its output in that order,
spaces collapsed: the page cannot drift from what the code prints.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
TUTORIAL = DOCS / "tutorial.md"
BLOCK = re.compile(r"^```console\n(.*?)^```", re.S | re.M)


def console_steps(text: str) -> list[tuple[str, list[str]]]:
    """(command, the output lines shown after it) of every console block, in order."""
    steps: list[tuple[str, list[str]]] = []
    for block in BLOCK.findall(text):
        lines = block.splitlines()
        i = 0
        while i < len(lines):
            line = lines[i]
            if not line.startswith("$ "):
                if line.strip() and line.strip() != "..." and steps:
                    steps[-1][1].append(line)
                i += 1
                continue
            command = line[2:]
            while command.endswith("\\") and i + 1 < len(lines):
                i += 1
                command = command[:-1] + "\n" + lines[i]
            steps.append((command, []))
            i += 1
    return steps


def _squash(text: str) -> str:
    return " ".join(text.split())


def shown_lines_in_order(shown: list[str], output: str) -> str | None:
    """None if every shown line is in ``output``, in order; else the first one missing."""
    rest = [_squash(line) for line in output.splitlines()]
    position = 0
    for line in shown:
        wanted = _squash(line)
        for k in range(position, len(rest)):
            if wanted in rest[k]:
                position = k + 1
                break
        else:
            return line
    return None


def test_console_steps_parse():
    text = "```console\n$ a \\\n  b\nout 1\n...\nout 2\n$ c\n```\n"
    assert console_steps(text) == [("a \n  b", ["out 1", "out 2"]), ("c", [])]
    assert shown_lines_in_order(["x  y", "z"], "a\nx y 1\nq\nz\n") is None
    assert shown_lines_in_order(["z", "x y"], "x y\nz\n") == "x y"


def test_tutorial_runs_as_written(tmp_path):
    steps = console_steps(TUTORIAL.read_text())
    assert len(steps) >= 8, "the tutorial lost its commands"
    assert any(cmd.startswith("pstopt study run") for cmd, _ in steps)
    for path in (DOCS / "tutorial").iterdir():
        shutil.copy(path, tmp_path / path.name)
    env = dict(
        os.environ,
        COLUMNS="80",
        NO_COLOR="1",
        TERM="dumb",
        PYTHONUNBUFFERED="1",
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
    )
    for command, shown in steps:
        done = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=env,
            text=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            timeout=600,
        )
        output = done.stdout  # with the errors, in the order printed
        assert done.returncode == 0, f"$ {command}\nexit {done.returncode}\n{output[-3000:]}"
        missing = shown_lines_in_order(shown, output)
        if missing is not None:
            pytest.fail(
                f"$ {command}\nthe tutorial shows {missing!r}, the command printed:\n"
                f"{output[-4000:]}"
            )
