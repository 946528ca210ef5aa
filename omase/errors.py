"""The two kinds of failure omase reports to users.

``CaseError`` is bad input (exit status 2): its message names the file and the field.
``ConvergenceError`` is a numerical failure (exit status 1): its message says what did not
converge and where.
"""

from __future__ import annotations

import reprlib

MESSAGE_LIMIT = 400  # characters of one message: a value quoted in it is cut short, never expanded in full

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 6, 6, 60, 60


def short(value) -> str:
    """A bounded repr of a user's value for a message (bounded work too: a nested alias bomb is not walked)."""
    return _REPR.repr(value)


class CaseError(ValueError):
    """Invalid user input; ``str(err)`` is one line ``<file>: <field>: <problem>``, at most MESSAGE_LIMIT long."""

    def __init__(self, file: str, field: str, problem: str):
        self.file = str(file)
        self.field = field
        problem = " ".join(str(problem).split())  # one line
        if len(problem) > MESSAGE_LIMIT:
            problem = problem[: MESSAGE_LIMIT - 3] + "..."
        self.problem = problem
        shown = self.file.replace("\n", "\\n").replace("\r", "\\r")  # a path with a newline: still one line
        where = f"{shown}: {field}" if field else shown
        super().__init__(f"{where}: {problem}")


class ConvergenceError(RuntimeError):
    """A numerical procedure did not converge; the message says what and where."""
