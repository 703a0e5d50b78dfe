"""Errors graspkit reports to users as one line, with the file and the problem."""

from __future__ import annotations


class GraspkitError(Exception):
    """A problem with the user's input; the CLI prints it as one line and exits with code 2."""

    def __init__(self, source: str, problem: str) -> None:
        super().__init__(f"{source}: {problem}")
        self.source = source
        self.problem = problem

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        """Picklable with both fields, so an error raised in a worker process arrives whole."""
        return type(self), (self.source, self.problem)
