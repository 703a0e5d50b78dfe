"""Errors graspkit reports to users as one line, with the file (or option) and the problem.

Each is also the standard exception a Python user would catch: every `GraspkitError` is a
`ValueError`, a missing file is a `FileNotFoundError` too (`MeshNotFound`) and a missing optional
dependency an `ImportError` too (`MissingExtra`).
"""

from __future__ import annotations

import errno


class GraspkitError(ValueError):
    """A problem with the user's input; the CLI prints it as one line and exits with code 2."""

    def __init__(self, source: str, problem: str) -> None:
        super().__init__(f"{source}: {problem}")
        self.source = source
        self.problem = problem

    def __str__(self) -> str:
        """``source: problem``, also for subclasses whose other base (OSError) formats differently."""
        return f"{self.source}: {self.problem}"

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        """Picklable with both fields, so an error raised in a worker process arrives whole."""
        return type(self), (self.source, self.problem)


class MeshNotFound(GraspkitError, FileNotFoundError):
    """A mesh (or other input file) that does not exist; ``errno`` ENOENT and ``filename`` set."""

    def __init__(self, source: str, problem: str = "no such file") -> None:
        super().__init__(source, problem)
        self.errno = errno.ENOENT
        self.strerror = problem
        self.filename = source


class MissingExtra(GraspkitError, ImportError):
    """A feature whose optional dependencies are not installed; the problem names the pip install."""

    def __init__(self, source: str, problem: str) -> None:
        super().__init__(source, problem)
        self.msg = str(self)
