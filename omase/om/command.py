"""``openmdao omase ...``: the omase command line as an OpenMDAO command plugin."""

from __future__ import annotations

import argparse
import sys


def _setup_parser(parser: argparse.ArgumentParser) -> None:
    from ..cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    lines = [f"  {c.dest:<14} {c.help}" for c in sub._choices_actions]
    parser.description = "The omase command line: openmdao omase COMMAND [options] (openmdao omase COMMAND --help)."
    parser.epilog = "commands:\n" + "\n".join(lines)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("omase_args", nargs=argparse.REMAINDER, help="omase command and its arguments")


def _exec(options, user_args) -> None:
    from ..cli import main

    sys.exit(main(list(options.omase_args) + list(user_args or [])))


def omase_command():
    """Entry point of group ``openmdao_command``: (parser setup, executor, help)."""
    return _setup_parser, _exec, "Run the omase command line (analyse, flutter, margins, design, sweep, ...)."
