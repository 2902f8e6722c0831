"""Errors for bad input. Infeasible designs are results, never exceptions."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file, located by file, line and column.

    ``line`` is 1-based as an editor shows it (the CSV header is line 1); ``None`` where the
    problem belongs to the whole file.
    """

    file: str
    line: int | None
    column: str | None
    message: str
    found: object = None

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        what = self.message if self.column is None else f"{self.column}: {self.message}"
        found = "" if self.found is None else f" (found {self.found!r})"
        return f"{where}: {what}{found}"


class InputError(Exception):
    """Bad input: carries every :class:`Problem` found, so all can be reported at once."""

    def __init__(self, problems: list[Problem] | Problem | str):
        if isinstance(problems, (Problem, str)):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))
