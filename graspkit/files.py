"""Writing outputs safely: whole or not at all, never over an input, a non-regular file or
anything graspkit did not write.

The rules every writer follows (`check_output` / `check_output_dir` before any work, then
`atomic_write` / `publish_dir`):

- a symbolic link at the output path is followed to its target only where the writer checked
  that target first (`check_output`, `check_output_dir`); it must itself be acceptable and the
  link is never replaced (a dangling link is refused). `atomic_write` alone refuses links;
- a file is replaced only if it is a regular file that graspkit wrote (``owned`` decides, e.g. a
  ``graspkit.result/1`` document) or is empty; never an input, a directory or a device;
- a directory replaced whole (a report) must be new, empty or hold only what graspkit writes there;
  one that holds anything else is refused, naming what it holds;
- every write goes to a temporary name in the same directory and is renamed into place; an error
  or Ctrl-C removes the temporary (the clean-up itself runs with SIGINT deferred).

Temporary files are named after their writer (``.graspkit-<pid>@<host>~...``), so a later run
can tell one left by a killed process (`sweep`) from one a live process is writing.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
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


#: the longest file name component the usual Linux/macOS file systems allow (bytes)
NAME_MAX = 255
#: the longest path the kernel accepts (bytes)
PATH_MAX = 4096


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold off SIGINT (Ctrl-C) for the duration: a clean-up is not cut short by a second Ctrl-C.

    A Ctrl-C that arrives meanwhile is delivered as soon as the block ends. Only the main thread
    receives signals; elsewhere (and where pthread_sigmask is missing) this does nothing.
    """
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = mask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)


def resolve(target: str, option: str = "output") -> str:
    """`target` with a symbolic link in its last component followed (the link stays as it is).

    A dangling link is refused: writing through it would create a file somewhere the user did
    not name. A link loop is refused too.
    """
    if target == "":
        raise GraspkitError(option, "empty path")
    if not os.path.islink(target):
        return target
    real = os.path.realpath(target)
    if os.path.islink(real) or not os.path.lexists(real):
        raise GraspkitError(target, f"is a symbolic link to {os.readlink(target)!r}, which does not exist (or loops)")
    return real


def check_name(target: str, option: str = "--json", want: str = "file") -> None:
    """Refuse a path the OS would refuse later: a name component or a path too long, a NUL byte,
    a trailing slash where a file is wanted."""
    if target == "":
        raise GraspkitError(option, "empty path")
    if "\0" in target:
        raise GraspkitError(option, "path contains a NUL byte")
    if want == "file" and target.endswith(("/", os.sep)):
        raise GraspkitError(target, "ends with '/': a file name is wanted, not a directory")
    raw = os.fsencode(os.path.abspath(target))
    if len(raw) >= PATH_MAX:
        raise GraspkitError(target[:60] + "...", f"path too long ({len(raw)} bytes; the limit is {PATH_MAX - 1})")
    for part in raw.split(b"/"):
        if len(part) > NAME_MAX:
            shown = os.fsdecode(part[:40]) + "..."
            raise GraspkitError(option, f"file name too long: {shown} has {len(part)} bytes (the limit is {NAME_MAX})")


def _probe(directory: str, target: str, kind: str = "file") -> None:
    """Prove now that a temporary file (or directory) can be made in `directory`."""
    try:
        if kind == "dir":
            os.rmdir(tempfile.mkdtemp(prefix=".graspkit-probe-", dir=directory))
        else:
            fd, probe = tempfile.mkstemp(prefix=".graspkit-probe-", dir=directory)
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise GraspkitError(target, f"cannot write in {directory}: {exc.strerror}") from None


def _parent(target: str, original: str, what: str = "output directory") -> str:
    """The directory `target` is written in, which must exist and be writable."""
    directory = os.path.dirname(os.path.abspath(target)) or "."
    if not os.path.isdir(directory):
        raise GraspkitError(original, f"{what} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise GraspkitError(original, "output directory is not writable")
    return directory


def graspkit_json(path: str) -> bool:
    """Whether the file at `path` is a JSON document graspkit wrote (its ``"schema"`` names
    graspkit) or is empty: what `check_output` lets graspkit replace by default."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    if not head.strip():
        return True
    return head.lstrip().startswith(b"{") and re.search(rb'"schema"\s*:\s*"graspkit[.:]', head) is not None


def check_output(
    target: str | None,
    inputs: tuple[str | None, ...] = (),
    option: str = "--json",
    owned: Callable[[str], bool] | None = graspkit_json,
) -> None:
    """Fail before any work if `target` cannot be written, or writing it would destroy something.

    Only a new file, or a regular file `owned(path)` says graspkit wrote, is replaced (with
    ``owned=None``: any regular file); never an input (the mesh), a directory, a device or what a
    link points at unless that is such a file. '-' is standard output, which must be open.
    """
    if target is None:
        return
    if target == "-":
        if sys.stdout is None or getattr(sys.stdout, "closed", False):
            raise GraspkitError(option, "standard output is closed; give a file name instead of '-'")
        return
    check_name(target, option)
    real = resolve(target, option)
    directory = _parent(real, target)
    try:
        st: os.stat_result | None = os.stat(real)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise GraspkitError(target, f"cannot use as output: {exc.strerror}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise GraspkitError(target, "is a directory, not a regular file; a file name is wanted")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise GraspkitError(target, "exists and is not a regular file; graspkit replaces only regular files")
    for other in inputs:
        if st is not None and other is not None and os.path.exists(other) and os.path.samefile(real, other):
            raise GraspkitError(target, f"is the input {other}; refusing to overwrite it")
    if st is not None and owned is not None and not owned(real):
        raise GraspkitError(target, "exists and was not written by graspkit; refusing to replace it (remove it first)")
    _probe(directory, target)


def atomic_write(
    path: str | os.PathLike, write: Callable[[Any], None], mode: str = "w", private: bool = False, own: bool = False
) -> None:
    """Call `write(fh)` on a temporary file beside `path` named after this process, then rename it
    into place.

    A symbolic link, a directory or another non-regular file at `path` is refused (a caller that
    checked a link's target with `check_output` passes ``resolve(path)``). With `own` (a name in
    a directory only graspkit writes, such as its cache) the name itself is replaced whatever it
    holds, a link included, and nothing outside that directory is touched. An exception or Ctrl-C leaves the old
    file (or none) and no temporary file; a killed process leaves one that `sweep` recognises.
    The result has the usual permissions (0666 minus the umask) unless `private` (mkstemp's 0600).
    """
    target = os.fspath(path)
    try:
        st = os.lstat(target)
        if not own and stat.S_ISLNK(st.st_mode):
            raise GraspkitError(
                target, "is a symbolic link; graspkit does not replace links or write through them here"
            )
        if not own and not stat.S_ISREG(st.st_mode):
            raise GraspkitError(target, "exists and is not a regular file; graspkit replaces only regular files")
    except FileNotFoundError:
        pass
    directory = os.path.dirname(os.path.abspath(target))
    tmp = ""
    try:
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(), suffix=os.path.splitext(target)[1], dir=directory)
        with os.fdopen(fd, mode) as fh:
            write(fh)
        if not private:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        with sigint_deferred():
            if tmp and os.path.lexists(tmp):
                os.unlink(tmp)
        raise


def check_output_dir(
    target: str, option: str = "--report", owned: Callable[[str], bool] | None = None, parents: bool = False
) -> str:
    """Fail before any work if directory `target` cannot be made or written; the real directory
    (a link followed) the output goes to.

    With `owned` (the directory is replaced whole, as a report is): an existing directory must be
    empty or hold only entries `owned(name)` accepts; anything else is refused, by name. Without
    it the output is written into the directory beside what is there. With `parents` missing
    parent directories will be made: the nearest existing one must be writable.
    """
    check_name(target, option, want="dir")
    real = resolve(target.rstrip("/") or "/", option)
    if os.path.lexists(real) and not os.path.isdir(real):
        raise GraspkitError(target, "exists and is not a directory")
    if parents and not os.path.lexists(real):
        above = os.path.dirname(os.path.abspath(real))
        while not os.path.lexists(above):
            above = os.path.dirname(above)
        if not os.path.isdir(above):
            raise GraspkitError(target, f"{above} is not a directory")
        if not os.access(above, os.W_OK | os.X_OK):
            raise GraspkitError(target, f"cannot make it: {above} is not writable")
        return real
    parent = _parent(real, target, "parent directory")
    if os.path.isdir(real):
        if not os.access(real, os.W_OK | os.X_OK):
            raise GraspkitError(target, "directory is not writable")
        if owned is not None:
            try:
                foreign = sorted(n for n in os.listdir(real) if not owned(os.path.join(real, n)))
            except OSError as exc:
                raise GraspkitError(target, f"cannot list the directory: {exc.strerror}") from None
            if foreign:
                shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
                raise GraspkitError(
                    target, f"holds files graspkit did not write ({shown}); give a new or empty directory"
                )
    _probe(parent, target, "dir")
    return real


def remove_owned(directory: str, owned: Callable[[str], bool]) -> bool:
    """Delete the entries of `directory` that `owned(path)` accepts, then the directory if that
    left it empty; True if it is gone. Anything else is left where it is."""
    with sigint_deferred():
        try:
            names = os.listdir(directory)
        except FileNotFoundError:
            return True
        except OSError:
            return False
        for name in names:
            path = os.path.join(directory, name)
            if owned(path) and not os.path.islink(path) and os.path.isfile(path):
                with contextlib.suppress(OSError):
                    os.unlink(path)
        try:
            os.rmdir(directory)
        except OSError:
            return False
        return True


def exchange(a: str, b: str) -> bool:
    """Atomically swap two paths (Linux renameat2 with RENAME_EXCHANGE); False where unsupported."""
    import ctypes

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def publish_dir(tmp: str, target: str, owned: Callable[[str], bool]) -> None:
    """Put the finished directory `tmp` in place at `target` (a link followed) whole.

    A new target: `tmp` is renamed into place. An existing one holding only what `owned`
    accepts: swapped with `tmp` in one exchange (else two renames), the old entries are left in
    `tmp` for `remove_owned`. An empty one (the user's, kept): the files are moved into it. One
    holding anything else is refused, as `check_output_dir` does: nothing is replaced.
    """
    real = check_output_dir(target, owned=owned)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; an output directory is not
    if not os.path.lexists(real):
        os.rename(tmp, real)
        os.mkdir(tmp)  # so the caller's clean-up has something to remove
        return
    if not os.listdir(real):
        names = sorted(os.listdir(tmp), key=lambda n: n == "index.html")  # the page last
        for name in names:
            os.rename(os.path.join(tmp, name), os.path.join(real, name))
        return
    if not exchange(tmp, real):
        aside = tmp + "-old"
        os.rename(real, aside)
        os.rename(tmp, real)
        os.rename(aside, tmp)


__all__ = [
    "alive",
    "atomic_write",
    "check_name",
    "check_output",
    "check_output_dir",
    "exchange",
    "graspkit_json",
    "host",
    "publish_dir",
    "remove_owned",
    "resolve",
    "sigint_deferred",
    "sweep",
    "temp_prefix",
]
