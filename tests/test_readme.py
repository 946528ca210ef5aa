"""The README runs as written: every ``$ omase ...`` block prints exactly what the README shows, and every Python
snippet runs and prints the ``text`` block that follows it (a snippet's files go to a scratch folder)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from omase_test_support import ROOT

FENCE = re.compile(r"^( *)```(\w*)\n(.*?)^\1```", re.S | re.M)


def blocks(text: str) -> list[tuple[str, str]]:
    """``(language, body)`` of every fenced block, bodies dedented by their fence's indentation."""
    out = []
    for m in FENCE.finditer(text):
        indent = len(m.group(1))
        body = "\n".join(line[indent:] for line in m.group(3).splitlines())
        out.append((m.group(2), body))
    return out


def command_blocks(text: str) -> list[tuple[str, str]]:
    """``(command, expected output)`` of the blocks whose first line is ``$ omase ...``."""
    out = []
    for lang, body in blocks(text):
        lines = body.splitlines()
        if lang == "" and lines and lines[0].startswith("$ omase "):
            out.append((lines[0][2:], "\n".join(lines[1:])))
    return out


def python_blocks(text: str) -> list[tuple[str, str | None]]:
    """``(code, expected output or None)``: each python block and the text block right after it, if any."""
    bl = blocks(text)
    out = []
    for i, (lang, body) in enumerate(bl):
        if lang == "python":
            nxt = bl[i + 1] if i + 1 < len(bl) and bl[i + 1][0] == "text" else None
            out.append((body, None if nxt is None else nxt[1]))
    return out


def run_command(cmd: str) -> str:
    args = cmd.split()[1:] if cmd.startswith("omase ") else cmd.split()[2:]
    env = dict(os.environ, COLUMNS="200")
    r = subprocess.run([sys.executable, "-m", "omase.cli", *args], capture_output=True, text=True, cwd=ROOT, env=env)
    assert r.returncode in (0, 3), r.stderr  # 3: a clearance that is not met is an answer too
    return r.stdout.rstrip("\n")


README = (ROOT / "README.md").read_text()


@pytest.mark.parametrize("cmd, expected", command_blocks(README), ids=[c for c, _ in command_blocks(README)])
def test_readme_command_prints_what_it_shows(cmd, expected):
    assert run_command(cmd) == expected


def _scratch(tmp_path: Path) -> Path:
    (tmp_path / "cases").symlink_to(ROOT / "cases")
    return tmp_path


def test_readme_python_snippets_run_and_print_what_they_show(tmp_path):
    """Snippets run in order in one namespace (a later one may use an earlier one's ``spec``), from a scratch folder
    that sees the repository's cases: recorder files and OpenMDAO's outputs stay out of the clone."""
    work = _scratch(tmp_path)
    code = python_blocks(README)
    assert len(code) >= 4
    env = dict(os.environ, OPENMDAO_REPORTS="0", MPLBACKEND="Agg")
    script = "\n".join(
        [
            "import contextlib, io, json, sys",
            "ns = {}",
            "outs = []",
            *[
                f"buf = io.StringIO()\nwith contextlib.redirect_stdout(buf):\n    exec({c!r}, ns)\n"
                "outs.append(buf.getvalue())"
                for c, _ in code
            ],
            "print(json.dumps(outs))",
        ]
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=work, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    import json

    outs = json.loads(r.stdout.strip().splitlines()[-1])
    for (snippet, expected), got in zip(code, outs):
        if expected is not None:
            assert got.rstrip("\n") == expected, snippet[:200]
    assert (work / "sd.sql").is_file()  # the recorder went where the snippet says, not into an outputs folder
