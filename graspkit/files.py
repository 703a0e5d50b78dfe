"""Writing outputs safely: whole or not at all, never over an input or a non-regular file.

Temporary files are named after their writer (``.graspkit-<pid>@<host>~...``), so a later run
can tell one left by a killed process (`sweep`) from one a live process is writing.
"""

from __future__ import annotations

import os
import re
import socket
import stat
import tempfile
import time
from collections.abc import Callable, Iterable
from typing import Any

from graspkit.errors import GraspkitError

#: seconds after which a temporary file that does not name a process of this host counts as abandoned
STALE_AFTER = 3600.0
TEMP_PREFIX = ".graspkit-"
_TEMP = re.compile(r"\.graspkit-(\d+)@([^~/]+)~")


def host() -> str:
    """This host's name as it appears in temporary file names."""
    return re.sub(r"[^A-Za-z0-9.-]+", "_", socket.gethostname()) or "localhost"


def temp_prefix(pid: int | None = None) -> str:
    """The prefix of the temporary files process `pid` (this one) writes: ``.graspkit-<pid>@<host>~``."""
    return f"{TEMP_PREFIX}{os.getpid() if pid is None else pid}@{host()}~"


def alive(pid: int) -> bool:
    """Whether process `pid` of this host exists (one we may not signal counts as existing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def sweep(directories: Iterable[str], pid: int | None = None, now: float | None = None) -> list[str]:
    """Remove abandoned temporary files in `directories`; the paths removed.

    With `pid`: only that (dead) process's files. Else every file named after a process of this
    host that no longer exists, and every other ``.graspkit-*`` file older than `STALE_AFTER`
    seconds (another host's pids cannot be checked from here).
    """
    here, now = host(), time.time() if now is None else now
    removed = []
    for d in directories:
        try:
            names = os.listdir(d)
        except OSError:
            continue
        for name in names:
            if not name.startswith(TEMP_PREFIX):
                continue
            path = os.path.join(d, name)
            m = _TEMP.match(name)
            if pid is not None:
                stale = m is not None and int(m.group(1)) == pid and m.group(2) == here
            elif m is not None and m.group(2) == here:
                stale = not alive(int(m.group(1)))
            else:
                try:
                    stale = now - os.lstat(path).st_mtime > STALE_AFTER
                except OSError:
                    continue
            if stale and os.path.isfile(path):
                try:
                    os.unlink(path)
                    removed.append(path)
                except OSError:
                    pass
    return removed


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], mode: str = "w", private: bool = False) -> None:
    """Call `write(fh)` on a temporary file beside `path` named after this process, then rename it
    into place.

    An exception leaves the old file (or none) and no temporary file; a killed process leaves one
    that `sweep` recognises. The result has the usual permissions (0666 minus the umask) unless
    `private` (mkstemp's 0600).
    """
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(), suffix=os.path.splitext(target)[1], dir=directory)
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


__all__ = ["alive", "atomic_write", "check_output", "host", "sweep", "temp_prefix"]
