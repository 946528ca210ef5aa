"""Entry points: openmdao list_installed shows omase; `openmdao omase` runs the CLI; the report plugin."""

from __future__ import annotations

import json
import shutil
import subprocess

from omase.om import SteepestDescentDriver, problem_from_case
from omase_test_support import CASES


def test_openmdao_command_is_installed():
    assert shutil.which("openmdao") is not None, "the openmdao command comes with openmdao"


def test_list_installed_shows_the_omase_plugins():
    out = subprocess.run(["openmdao", "list_installed"], capture_output=True, text=True).stdout
    for name in (
        "StateSpaceComp",
        "FlutterComp",
        "MarginsComp",
        "StructuralModificationComp",
        "ASEDesignGroup",
        "SteepestDescentDriver",
        "omase.om.command",
        "omase.om.report",
    ):
        assert name in out, name
    # The report is listed under the name reports= takes (the README's).
    assert any(line.split()[:2] == ["omase_ase", "omase.om.report"] for line in out.splitlines())


def test_openmdao_omase_help_lists_the_commands():
    out = subprocess.run(["openmdao", "omase", "--help"], capture_output=True, text=True).stdout
    import argparse

    from omase.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    names = [c.dest for c in sub._choices_actions]  # the commands (choices also holds aliases)
    assert len(names) == 10 and all(f"  {name} " in out for name in names)


def test_openmdao_omase_runs_the_cli():
    res = subprocess.run(
        ["openmdao", "omase", "flutter", str(CASES / "ase.yaml"), "--json"],
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "OPENMDAO_REPORTS": "0"},
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["q_f"] > 0


def test_report_plugin_writes_root_loci_and_margins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("OPENMDAO_REPORTS", raising=False)
    from omase.om.report import omase_ase

    try:
        omase_ase()
    except ValueError:
        pass  # already registered by OpenMDAO's plugin loader
    p = problem_from_case(
        CASES / "ase.yaml",
        driver=SteepestDescentDriver(maxiter=1, disp=False),
        gains=[("flap", "pitch_rate")],
        gain_bound=0.1,
        reports=["omase_ase"],
    )
    p.run_driver()
    rep = list(tmp_path.rglob("omase_ase.md"))
    assert rep, list(tmp_path.rglob("*"))
    text = rep[0].read_text()
    assert "q_f =" in text and "| flap <- pitch_rate |" in text
    assert list(tmp_path.rglob("*rootlocus.png"))
