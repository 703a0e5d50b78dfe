"""graspkit's own mesh readers: OFF, PLY, OBJ and STL in pure Python and numpy, checking what they read.

One module per format (`off`, `ply`, `obj`, `stl`) on the tokens and checks of `common`.

Every header count, record size, face arity and trailing byte is checked against the file, and
nothing is allocated from a header count before the rest of the file is known to be able to hold
it. A damaged or hostile file therefore gives one `GraspkitError` line naming the element and the
line or byte offset, never a crash, a hang, a huge allocation or a silently partial mesh.

All readers return float64 vertices (V, 3) in file order and int64 triangles (F, 3); polygons are
fan-triangulated (v0, vk, vk+1), and STL corners with equal coordinates are welded into shared
vertices in order of first appearance.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable

from graspkit.errors import GraspkitError, MeshNotFound
from graspkit.readers.common import Arrays
from graspkit.readers.obj import parse_obj
from graspkit.readers.off import parse_off
from graspkit.readers.ply import parse_ply
from graspkit.readers.stl import parse_stl

SUFFIXES = (".off", ".ply", ".obj", ".stl")


def read_mesh(path: str | os.PathLike) -> Arrays:
    """Vertices and triangles of an OFF, PLY, OBJ or STL file (chosen by suffix); GraspkitError if bad."""
    source = str(path)
    _stat_regular(source)
    suffix = os.path.splitext(source)[1]
    if suffix.lower() not in _READERS:
        raise GraspkitError(source, f"unsupported format {suffix or '(none)'}; use one of {', '.join(SUFFIXES)}")
    return parse(read_bytes(source), suffix, source)


def parse(data: bytes, suffix: str, source: str) -> Arrays:
    """Parse the bytes of a mesh file in the format named by `suffix` (".off", ...); `source` names it in errors."""
    reader = _READERS.get(suffix.lower())
    if reader is None:
        raise GraspkitError(source, f"unsupported format {suffix or '(none)'}; use one of {', '.join(SUFFIXES)}")
    if not data:
        raise GraspkitError(source, "file is empty")
    return reader(data, source)


def read_bytes(path: str) -> bytes:
    """The contents of a regular file; GraspkitError for a missing file, a directory, FIFO or device.

    The type is checked before opening and again on the descriptor, which is opened non-blocking,
    so a named pipe or a link to /dev/zero can neither hang nor flood the reader.
    """
    _stat_regular(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise GraspkitError(path, f"cannot be read ({exc.strerror})") from None
    with open(fd, "rb") as fh:
        _check_regular(path, os.fstat(fd).st_mode)
        try:
            return fh.read()
        except OSError as exc:
            raise GraspkitError(path, f"cannot be read ({exc.strerror})") from None


def _stat_regular(path: str) -> None:
    """GraspkitError unless `path` (followed through links) is an existing regular file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise MeshNotFound(path) from None
    except OSError as exc:
        raise GraspkitError(path, f"cannot be read ({exc.strerror})") from None
    _check_regular(path, mode)


def _check_regular(path: str, mode: int) -> None:
    if stat.S_ISREG(mode):
        return
    kinds = [(stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")]  # fmt: skip
    kind = next((name for test, name in kinds if test(mode)), "not a regular file")
    if kind == "a directory":
        raise GraspkitError(path, "is a directory, not a mesh file")
    raise GraspkitError(path, f"is {kind}, not a regular mesh file")


_READERS: dict[str, Callable[[bytes, str], Arrays]] = {
    ".off": parse_off,
    ".ply": parse_ply,
    ".obj": parse_obj,
    ".stl": parse_stl,
}
