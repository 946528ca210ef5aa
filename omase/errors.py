"""The two kinds of failure omase reports to users.

``CaseError`` is bad input (exit status 2): its message names the file and the field.
``ConvergenceError`` is a numerical failure (exit status 1): its message says what did not
converge and where.
"""

from __future__ import annotations


class CaseError(ValueError):
    """Invalid user input; ``str(err)`` is one line ``<file>: <field>: <problem>``."""

    def __init__(self, file: str, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {problem}")


class ConvergenceError(RuntimeError):
    """A numerical procedure did not converge; the message says what and where."""
