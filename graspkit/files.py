"""Writing outputs safely: whole or not at all, never over an input or a non-regular file."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from typing import Any

from graspkit.errors import GraspkitError


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], mode: str = "w", private: bool = False) -> None:
    """Call `write(fh)` on a temporary file beside `path`, then rename it into place.

    A crash or an exception leaves the old file (or none) and no temporary file. The result has
    the usual permissions (0666 minus the umask) unless `private` (mkstemp's 0600).
    """
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix=".graspkit-", suffix=os.path.splitext(target)[1], dir=directory)
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        if not private:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def check_output(target: str | None, inputs: tuple[str | None, ...] = (), option: str = "--json") -> None:
    """Fail before any work if `target` cannot be written, or writing it would destroy something:
    only a new or regular file is replaced, never an input (the mesh) or a directory."""
    if target in (None, "-"):
        return
    if target == "":
        raise GraspkitError(option, "empty path")
    if len(os.path.basename(target)) > 255 or len(os.path.abspath(target)) > 4000:
        raise GraspkitError(target, "file name too long")
    directory = os.path.dirname(os.path.abspath(target)) or "."
    if not os.path.isdir(directory):
        raise GraspkitError(target, "output directory does not exist")
    if not os.access(directory, os.W_OK):
        raise GraspkitError(target, "output directory is not writable")
    try:
        st: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise GraspkitError(target, f"cannot use as output: {exc.strerror}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise GraspkitError(target, "exists and is not a regular file; graspkit replaces only regular files")
    for other in inputs:
        if st is not None and other is not None and os.path.exists(other) and os.path.samefile(target, other):
            raise GraspkitError(target, f"is the input {other}; refusing to overwrite it")
    try:  # the atomic write creates a temporary file beside the target: prove that works now
        fd, probe = tempfile.mkstemp(prefix=".graspkit-probe-", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise GraspkitError(target, f"cannot write in {directory}: {exc.strerror}") from None


__all__ = ["atomic_write", "check_output"]
