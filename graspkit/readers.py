"""graspkit's own mesh readers: OFF, PLY, OBJ and STL in pure Python and numpy, checking what they read.

Every header count, record size, face arity and trailing byte is checked against the file, and
nothing is allocated from a header count before the rest of the file is known to be able to hold
it. A damaged or hostile file therefore gives one `GraspkitError` line naming the element and the
line or byte offset, never a crash, a hang, a huge allocation or a silently partial mesh.

All readers return float64 vertices (V, 3) in file order and int64 triangles (F, 3); polygons are
fan-triangulated (v0, vk, vk+1), and STL corners with equal coordinates are welded into shared
vertices in order of first appearance.
"""

from __future__ import annotations

import itertools
import os
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from graspkit.errors import GraspkitError

SUFFIXES = (".off", ".ply", ".obj", ".stl")

Arrays = tuple[np.ndarray, np.ndarray]
Where = Callable[[int], str]

_SPACE = np.zeros(256, dtype=bool)
_SPACE[[9, 10, 11, 12, 13, 32]] = True  # exactly the bytes that bytes.split() splits on
_CONTROL = bytes([*range(0, 9), *range(14, 32), 127])  # bytes no text mesh contains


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
        raise GraspkitError(path, "no such file") from None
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


# ----------------------------------------------------------------------------------------------
# Text helpers shared by the ASCII readers


def _unix_lines(data: bytes) -> bytes:
    """\\r\\n and lone \\r line endings as \\n, so that line numbers are those an editor shows."""
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return data


def _strip_comments(text: bytes) -> bytes:
    """Text with '#' comments blanked to the end of their line (line numbers unchanged)."""
    return re.sub(rb"#[^\n]*", b"", text) if b"#" in text else text


@dataclass
class _Tokens:
    """The whitespace-separated words of a text, how many sit on each line and where each line's words start.

    Built with vectorised byte operations so that the readers index words instead of looping over lines.
    """

    words: list[bytes]
    count: np.ndarray  # words on each line (0-based line index)
    first: np.ndarray  # index in `words` of each line's first word

    @classmethod
    def of(cls, text: bytes) -> _Tokens:
        raw = np.frombuffer(text, dtype=np.uint8)
        space = _SPACE[raw]
        start = ~space
        start[1:] &= space[:-1]
        lines = np.concatenate([[0], np.flatnonzero(raw == 10) + 1])
        count = np.zeros(len(lines), dtype=np.int64)
        inside = lines < len(raw)  # only a final line after a last newline can be empty of bytes
        count[inside] = np.add.reduceat(start.view(np.uint8), lines[inside], dtype=np.int64)
        return cls(text.split(), count, np.cumsum(count) - count)

    def line(self, k: int) -> int:
        """The (0-based) line of word k."""
        return int(np.searchsorted(self.first, k, side="right")) - 1

    def nonempty(self) -> np.ndarray:
        """Indices of the lines that hold at least one word."""
        return np.flatnonzero(self.count > 0)

    def take(self, index: np.ndarray) -> list[bytes]:
        """The words at the given indices."""
        words = self.words
        return [words[i] for i in index.tolist()]

    def rest(self, lines: np.ndarray) -> list[bytes]:
        """The words of `lines` after each line's first word, in order."""
        count = self.count[lines]
        if len(lines) and (count == count[0]).all():
            a, b = int(self.first[lines[0]]), int(self.first[lines[-1]] + count[-1])
            if b - a == count[0] * len(lines):  # one block of equal lines: slice, drop every line's first word
                block = self.words[a:b]
                del block[:: int(count[0])]
                return block
        return self.take(_ranges(self.first[lines] + 1, count - 1))

    def span(self, lines: np.ndarray) -> tuple[list[bytes], np.ndarray]:
        """All words of consecutive non-empty `lines`, and the offset of each line's first word among them."""
        if not len(lines):
            return [], np.zeros(0, dtype=np.int64)
        a = int(self.first[lines[0]])
        b = int(self.first[lines[-1]] + self.count[lines[-1]])
        return self.words[a:b], self.first[lines] - a


def _show(word: bytes) -> str:
    """A word for an error message: quoted, escaped, at most 24 characters."""
    text = word[:24].decode("latin-1")
    return repr(text + ("..." if len(word) > 24 else ""))


def _numbers(words: list[bytes], kind: type, where: Where, source: str) -> np.ndarray:
    """`words` as float64 (kind float) or int64 (kind int); GraspkitError naming the first bad word via `where`."""
    if kind is int:
        out = _decimal(b" ".join(words), len(words))
        if out is not None:
            return out
    else:
        try:
            out = np.fromiter(map(float, words), dtype=np.float64, count=len(words))
            if b"_" not in b"".join(words):  # Python accepts 1_000; no mesh format does
                return out
        except ValueError:
            pass
    values = []
    for k, word in enumerate(words):  # the slow path: find the bad word, or convert what numpy could not
        try:
            value = kind(word)
        except ValueError:
            value = None
        if value is None or b"_" in word:
            raise GraspkitError(
                source, f"{where(k)}: {_show(word)} is not {'an integer' if kind is int else 'a number'}"
            )
        if kind is int and not -(2**63) <= value < 2**63:
            raise GraspkitError(source, f"{where(k)}: {_show(word)} is too large")
        values.append(value)
    return np.array(values, dtype=np.float64 if kind is float else np.int64)


_DECIMAL = np.full(256, 13, dtype=np.uint8)  # byte -> digit value, 10 '+', 11 '-', 12 space, 13 anything else
_DECIMAL[48:58] = np.arange(10)
_DECIMAL[[43, 45, 32]] = [10, 11, 12]
_POWERS = 10 ** np.arange(18, dtype=np.int64)


def _decimal(text: bytes, n: int) -> np.ndarray | None:
    """The n single-space-separated decimal integers (optional sign, 1 to 18 digits) of `text`, by byte arithmetic.

    None if any word is not such an integer; the caller then finds and names it.
    """
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    code = _DECIMAL[np.frombuffer(text, dtype=np.uint8)]
    gaps = np.flatnonzero(code == 12)
    if len(gaps) != n - 1 or (code == 13).any():
        return None
    s = np.concatenate([[0], gaps + 1])
    e = np.concatenate([gaps, [len(code)]])
    signed = code[s] >= 10
    first = s + signed
    digits = e - first
    if digits.min() < 1 or digits.max() > 18 or np.count_nonzero(code >= 10) - len(gaps) != signed.sum():
        return None  # an empty word, more than 18 digits, or a sign that does not start a word
    value = np.empty(n, dtype=np.int64)
    for a in range(0, n, 1 << 18):  # chunks bound the (words x digits) table
        b = min(n, a + (1 << 18))
        width = int(digits[a:b].max())
        at = e[a:b, None] + np.arange(-width, 0)
        table = np.where(at >= first[a:b, None], code[np.maximum(at, 0)], 0)
        value[a:b] = table.astype(np.int64) @ _POWERS[width - 1 :: -1]
    value[code[s] == 11] *= -1
    return value


def _plural(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _always(text: str) -> Where:
    """A `Where` that names the same place for every word."""
    return lambda _: text


def _owner(offsets: np.ndarray, k: int) -> int:
    """The row whose words start at offsets[row] and include word k."""
    return int(np.searchsorted(offsets, k, side="right")) - 1


def _count(word: bytes, what: str, where: str, source: str) -> int:
    """A non-negative integer count from a header."""
    if re.fullmatch(rb"[+-]?\d+", word) is None:
        raise GraspkitError(source, f"{where}: {what} {_show(word)} is not an integer")
    value = int(word)
    if value < 0:
        raise GraspkitError(source, f"{where}: negative {what} {value}")
    return value


# ----------------------------------------------------------------------------------------------
# Checks and triangulation shared by every format


def _check_finite(vertices: np.ndarray, where: Where, source: str) -> np.ndarray:
    ok = np.isfinite(vertices).all(axis=1)
    if not ok.all():
        r = int(np.argmin(ok))
        raise GraspkitError(source, f"coordinates contain NaN or infinite values ({where(r)})")
    return vertices


def _check_arity(n: np.ndarray, where: Where, source: str) -> None:
    small = n < 3
    if small.any():
        r = int(np.argmax(small))
        raise GraspkitError(source, f"{where(r)}: {n[r]} vertices; a face needs at least 3")


def _check_range(flat: np.ndarray, n: np.ndarray, n_vertices: int, where: Where, source: str) -> None:
    bad = (flat < 0) | (flat >= n_vertices)
    if bad.any():
        k = int(np.argmax(bad))
        r = _owner(np.cumsum(n) - n, k)
        valid = f"valid 0..{n_vertices - 1}" if n_vertices else "the file has no vertices"
        raise GraspkitError(source, f"{where(r)}: vertex index {flat[k]} out of range ({valid})")


def _fan(n: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Triangles (v0, vk, vk+1) of polygons with n[i] corners stored one after another in `flat`."""
    flat = flat.astype(np.int64, copy=False)
    if len(n) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if np.all(n == 3):
        return flat.reshape(-1, 3)
    tri = n - 2
    start = np.cumsum(n) - n
    owner = np.repeat(np.arange(len(n)), tri)
    k = np.arange(int(tri.sum())) - np.repeat(np.cumsum(tri) - tri, tri)
    a = start[owner]
    return np.stack([flat[a], flat[a + 1 + k], flat[a + 2 + k]], axis=1)


def _float64(values: np.ndarray) -> np.ndarray:
    """Binary values as float64, without numpy's warning for signalling NaNs (they are refused as NaN later)."""
    with np.errstate(invalid="ignore"):
        return values.astype(np.float64)


def _ranges(starts: np.ndarray, lengths: np.ndarray, step: int = 1) -> np.ndarray:
    """Concatenation of starts[i] + step * (0 .. lengths[i] - 1)."""
    total = int(lengths.sum())
    within = np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return np.repeat(starts, lengths) + within * step


def _weld(points: np.ndarray) -> Arrays:
    """Merge identical corners (0.0 == -0.0) of a triangle soup into shared vertices, in order of first use."""
    from graspkit.mesh import unique_rows  # mesh imports this module at load time

    _, first, group = unique_rows(points)  # first: each distinct corner's first index
    rank = np.argsort(first, kind="stable")
    renumber = np.empty(len(first), dtype=np.int64)
    renumber[rank] = np.arange(len(first))
    return points[first[rank]], renumber[group].reshape(-1, 3)


# ----------------------------------------------------------------------------------------------
# OFF


_OFF_KEYWORD = re.compile(rb"(?P<st>ST)?(?P<c>C)?(?P<n>N)?(?P<dim>4|n|4n)?OFF(?P<glued>\d*)")


def parse_off(data: bytes, source: str) -> Arrays:
    """OFF and its [ST][C][N]OFF variants (texture coordinates, colours, normals after x y z).

    One vertex or face per line; a face line may end with an RGB or RGBA colour.
    """
    text = _strip_comments(_unix_lines(data))
    t = _Tokens.of(text)
    rows = t.nonempty()
    if not len(rows):
        raise GraspkitError(source, "not a valid OFF mesh: no data")
    keyword = t.words[0]
    m = _OFF_KEYWORD.fullmatch(keyword)
    if m is None:
        raise GraspkitError(
            source, f"not a valid OFF mesh: line {rows[0] + 1} starts with {_show(keyword)}, not OFF, COFF, NOFF, ..."
        )
    if m["dim"]:
        raise GraspkitError(source, f"{keyword.decode()} (4D or n-dimensional OFF) is not supported; use 3D OFF")
    counts = ([m["glued"]] if m["glued"] else []) + t.words[1 : t.count[rows[0]]]
    counts_row = 0
    if not counts and len(rows) > 1:
        counts_row = 1
        counts = t.words[t.first[rows[1]] : t.first[rows[1]] + t.count[rows[1]]]
    header = f"OFF header (line {rows[counts_row] + 1})"
    if counts and counts[0].upper() == b"BINARY":
        raise GraspkitError(source, "binary OFF is not supported; use ASCII OFF, PLY or STL")
    if len(counts) != 3:
        raise GraspkitError(source, f"{header}: expected 3 counts (vertices faces edges), found {len(counts)} values")
    nv = _count(counts[0], "vertex count", header, source)
    nf = _count(counts[1], "face count", header, source)
    _count(counts[2], "edge count", header, source)
    body = rows[counts_row + 1 :]
    if nv + nf > len(body):  # each vertex and face takes a line: refuse before allocating anything
        if nv > len(body):
            raise GraspkitError(
                source, f"{header} promises {nv} vertices and {nf} faces but only {len(body)} lines of data follow"
            )
        raise GraspkitError(
            source,
            f"file ends after {len(body) - nv} of the {nf} faces its header (line {rows[counts_row] + 1}) promises",
        )
    if len(body) > nv + nf:
        raise GraspkitError(source, f"line {body[nv + nf] + 1}: unexpected data after the last of the {nf} faces")
    vlines, flines = body[:nv], body[nv:]

    layout = ["x y z"] + ["nx ny nz"] * bool(m["n"]) + ["r g b [a]"] * bool(m["c"]) + ["s t"] * bool(m["st"])
    base = 3 + 3 * bool(m["n"]) + 2 * bool(m["st"])
    widths = (base + 3, base + 4) if m["c"] else (base,)
    width = t.count[vlines]
    bad = ~np.isin(width, widths)
    if bad.any():
        r = int(np.argmax(bad))
        raise GraspkitError(
            source,
            f"vertex {r + 1} of {nv} (line {vlines[r] + 1}): {width[r]} values, expected {' or '.join(map(str, widths))} "
            f"({' '.join(layout)})",
        )

    def vertex(r: int) -> str:
        return f"vertex {r + 1} of {nv} (line {vlines[r] + 1})"

    words, offsets = t.span(vlines)
    values = _numbers(words, float, lambda k: vertex(_owner(offsets, k)), source)
    if widths == (3,):
        vertices = values.reshape(-1, 3)
    else:
        vertices = values[offsets[:, None] + np.arange(3)]
    _check_finite(vertices, vertex, source)

    def face(r: int) -> str:
        return f"face {r + 1} of {nf} (line {flines[r] + 1})"

    n = _numbers(t.take(t.first[flines]), int, face, source)
    _check_arity(n, face, source)
    extra = t.count[flines] - 1 - n
    bad = (extra != 0) & (extra != 3) & (extra != 4)  # after the indices: nothing, or an RGB(A) colour
    if bad.any():
        r = int(np.argmax(bad))
        raise GraspkitError(
            source,
            f"{face(r)}: count says {n[r]} vertex indices but {t.count[flines[r]] - 1} values follow"
            + (" (after the indices only an RGB or RGBA colour may follow)" if extra[r] > 0 else ""),
        )
    offsets = np.cumsum(n) - n
    words = t.rest(flines) if not extra.any() else t.take(_ranges(t.first[flines] + 1, n))
    flat = _numbers(words, int, lambda k: face(_owner(offsets, k)), source)
    if extra.any():
        coloured = np.flatnonzero(extra)
        owners = np.repeat(coloured, extra[coloured])
        colour = _ranges(t.first[flines[coloured]] + 1 + n[coloured], extra[coloured])
        _numbers(t.take(colour), float, lambda k: face(int(owners[k])), source)
    _check_range(flat, n, nv, face, source)
    return vertices, _fan(n, flat)


# ----------------------------------------------------------------------------------------------
# PLY


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_PLY_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass
class _Property:
    name: str
    type: str  # numpy code of the value, or of a list's items: "f4", "i4", ...
    count_type: str | None = None  # numpy code of a list's length; None for a scalar


@dataclass
class _Element:
    name: str
    count: int
    line: int  # header line number
    props: list[_Property] = field(default_factory=list)


@dataclass
class _Values:
    """What was read of one element: the wanted scalars (float64) and lists (lengths, int64 items)."""

    scalars: dict[int, np.ndarray] = field(default_factory=dict)
    lists: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    where: Where = field(default=lambda r: f"record {r + 1}")


def parse_ply(data: bytes, source: str) -> Arrays:
    """PLY in ascii, binary_little_endian or binary_big_endian.

    Needs a `vertex` element with scalar x, y, z of any numeric type; a `face` element with a
    `vertex_indices` (or `vertex_index`) list of integers gives the faces. Other properties and
    elements, lists included, are checked and skipped. ASCII records are one per line.
    """
    fmt, elements, offset, header_lines = _ply_header(data, source)
    by_name = {el.name: el for el in elements}
    vertex = by_name.get("vertex")
    if vertex is None:
        raise GraspkitError(source, "not a valid PLY mesh: the header declares no vertex element")
    names = [p.name for p in vertex.props]
    xyz = []
    for axis in "xyz":
        if axis not in names:
            raise GraspkitError(source, f"PLY header (line {vertex.line}): the vertex element has no property {axis}")
        i = names.index(axis)
        if vertex.props[i].count_type:
            raise GraspkitError(source, f"PLY header (line {vertex.line}): vertex property {axis} is a list")
        xyz.append(i)
    face = by_name.get("face")
    index = None
    if face is not None:
        fnames = [p.name for p in face.props]
        index = next((fnames.index(k) for k in ("vertex_indices", "vertex_index") if k in fnames), None)
        if index is None or not face.props[index].count_type or face.props[index].type[0] not in "iu":
            raise GraspkitError(
                source, f"PLY header (line {face.line}): the face element needs a vertex_indices list of integers"
            )
    want = {id(vertex): set(xyz), **({id(face): {index}} if face is not None else {})}
    if fmt == "ascii":
        values = _ply_ascii(data[offset:], elements, want, header_lines, source)
    else:
        values = _ply_binary(data, offset, elements, want, _PLY_FORMATS[fmt], source)
    got = values[id(vertex)]
    vertices = np.stack([got.scalars[i] for i in xyz], axis=1) if vertex.count else np.zeros((0, 3))
    _check_finite(vertices, got.where, source)
    if face is None or face.count == 0:
        return vertices, np.zeros((0, 3), dtype=np.int64)
    fgot = values[id(face)]
    n, flat = fgot.lists[index]
    _check_arity(n, fgot.where, source)
    _check_range(flat, n, len(vertices), fgot.where, source)
    return vertices, _fan(n, flat)


def _ply_header(data: bytes, source: str) -> tuple[str, list[_Element], int, int]:
    """Format, elements, byte offset of the body and number of header lines."""
    eol = next((e for e in (b"\r\n", b"\n", b"\r") if data.startswith(b"ply" + e)), None)
    if eol is None:
        raise GraspkitError(source, "not a valid PLY mesh: the first line is not 'ply'")
    end = re.search(rb"(?:\r\n|\r|\n)end_header[ \t]*", data)
    if end is None:
        raise GraspkitError(source, "not a valid PLY mesh: the header has no end_header line")
    offset = end.end()
    ending = next((e for e in (eol, b"\r\n", b"\n", b"\r") if data.startswith(e, offset)), None)
    if ending is not None:
        offset += len(ending)
    elif offset < len(data):
        raise GraspkitError(source, f"PLY header: end_header is followed by {_show(data[offset : offset + 1])}")
    lines = re.split(rb"\r\n|\r|\n", data[: end.end()])
    fmt = None
    elements: list[_Element] = []
    for number, line in enumerate(lines[1:], start=2):
        words = [w.decode("latin-1") for w in line.split()]
        where = f"PLY header (line {number})"
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            if len(words) != 3 or words[1] not in _PLY_FORMATS:
                raise GraspkitError(source, f"{where}: unknown format {' '.join(words[1:])!r}")
            fmt = words[1]
        elif key == "element":
            if len(words) != 3:
                raise GraspkitError(source, f"{where}: expected 'element NAME COUNT'")
            count = _count(words[2].encode(), f"{words[1]} count", where, source)
            if words[1] in (el.name for el in elements):
                raise GraspkitError(source, f"{where}: element {words[1]!r} declared twice")
            elements.append(_Element(words[1], count, number))
        elif key == "property":
            if not elements:
                raise GraspkitError(source, f"{where}: property before any element")
            elements[-1].props.append(_ply_property(words, where, source))
        else:
            raise GraspkitError(source, f"{where}: unknown header keyword {key!r}")
    if fmt is None:
        raise GraspkitError(source, "not a valid PLY mesh: the header has no format line")
    for el in elements:
        if el.count and not el.props:
            raise GraspkitError(source, f"PLY header (line {el.line}): element {el.name!r} has no properties")
    return fmt, elements, offset, len(lines)


def _ply_property(words: list[str], where: str, source: str) -> _Property:
    if len(words) >= 2 and words[1] == "list":
        if len(words) != 5:
            raise GraspkitError(source, f"{where}: expected 'property list COUNT_TYPE ITEM_TYPE NAME'")
        count_type, item_type = _PLY_TYPES.get(words[2]), _PLY_TYPES.get(words[3])
        if count_type is None or count_type[0] == "f":
            raise GraspkitError(source, f"{where}: list length type {words[2]!r} is not an integer type")
        if item_type is None:
            raise GraspkitError(source, f"{where}: unknown type {words[3]!r}")
        return _Property(words[4], item_type, count_type)
    if len(words) != 3:
        raise GraspkitError(source, f"{where}: expected 'property TYPE NAME'")
    if words[1] not in _PLY_TYPES:
        raise GraspkitError(source, f"{where}: unknown type {words[1]!r}")
    return _Property(words[2], _PLY_TYPES[words[1]])


def _ply_ascii(body: bytes, elements: list[_Element], want: dict, header_lines: int, source: str) -> dict:
    """Read every element of an ASCII body, one record per line."""
    t = _Tokens.of(_unix_lines(body))
    rows = t.nonempty()
    out = {}
    at = 0
    for el in elements:
        if el.count > len(rows) - at:  # a record takes a line: refuse before allocating anything
            last = header_lines + (int(rows[-1]) + 1 if len(rows) else 0)
            raise GraspkitError(
                source,
                f"file ends after {len(rows) - at} of the {el.count} {el.name} records its header (line {el.line}) "
                f"promises (last data on line {last})",
            )
        lines = rows[at : at + el.count]
        at += el.count
        out[id(el)] = _ply_ascii_element(t, lines, el, want.get(id(el), set()), header_lines, source)
    if at < len(rows):
        raise GraspkitError(source, f"line {header_lines + rows[at] + 1}: unexpected data after the last element")
    return out


def _ply_ascii_element(t: _Tokens, lines: np.ndarray, el: _Element, want: set, base: int, source: str) -> _Values:
    def record(r: int) -> str:
        return f"{el.name} {r + 1} of {el.count} (line {base + lines[r] + 1})"

    got = _Values(where=record)
    props = el.props
    lists = [i for i, p in enumerate(props) if p.count_type]
    words, offsets = t.span(lines)
    count = t.count[lines]

    def word(k: int) -> str:
        return record(_owner(offsets, k))

    if len(lists) > 1:
        return _ply_ascii_records(t, lines, el, want, record, source)
    if not lists:
        bad = count != len(props)
        if bad.any():
            r = int(np.argmax(bad))
            names = " ".join(p.name for p in props)
            raise GraspkitError(source, f"{record(r)}: {count[r]} values, expected {len(props)} ({names})")
        table = _numbers(words, float, word, source).reshape(-1, len(props))
        got.scalars = {i: table[:, i] for i in want}
        return got
    li = lists[0]
    short = count <= li
    if short.any():
        r = int(np.argmax(short))
        raise GraspkitError(source, f"{record(r)}: the line ends before property {props[li].name}")
    n = _numbers([words[k] for k in (offsets + li).tolist()], int, record, source)
    if (n < 0).any():
        r = int(np.argmax(n < 0))
        raise GraspkitError(source, f"{record(r)}: negative list length {n[r]}")
    bad = count != len(props) + n
    if bad.any():
        r = int(np.argmax(bad))
        raise GraspkitError(
            source,
            f"{record(r)}: {props[li].name} has {n[r]} entries, so the line should hold {len(props) + n[r]} values, "
            f"not {count[r]}",
        )
    values = _numbers(words, float, word, source)
    for i in want:
        if i == li:
            flat = _ranges(offsets + li + 1, n)
            got.lists[i] = (n, _numbers([words[k] for k in flat.tolist()], int, word, source))
        else:
            got.scalars[i] = values[offsets + i + (n if i > li else 0)]
    return got


def _ply_ascii_records(t: _Tokens, lines: np.ndarray, el: _Element, want: set, record: Where, source: str) -> _Values:
    """The slow path for ASCII elements with several list properties: one record at a time."""
    scalars: dict[int, list[float]] = {i: [] for i in want if not el.props[i].count_type}
    lists: dict[int, tuple[list[int], list[int]]] = {i: ([], []) for i in want if el.props[i].count_type}
    for r, line in enumerate(lines.tolist()):
        words = t.words[t.first[line] : t.first[line] + t.count[line]]
        here = _always(record(r))
        k = 0
        for i, p in enumerate(el.props):
            if k >= len(words):
                raise GraspkitError(source, f"{record(r)}: the line ends before property {p.name}")
            if p.count_type is None:
                value = _numbers(words[k : k + 1], float, here, source)[0]
                if i in scalars:
                    scalars[i].append(value)
                k += 1
                continue
            n = int(_numbers(words[k : k + 1], int, here, source)[0])
            if n < 0 or k + 1 + n > len(words):
                raise GraspkitError(source, f"{record(r)}: list {p.name} of {n} entries does not fit on the line")
            items = _numbers(words[k + 1 : k + 1 + n], int if i in lists else float, here, source)
            if i in lists:
                lists[i][0].append(n)
                lists[i][1].extend(items.tolist())
            k += 1 + n
        if k != len(words):
            raise GraspkitError(source, f"{record(r)}: {len(words) - k} values after the last property")
    return _Values(
        {i: np.array(v, dtype=np.float64) for i, v in scalars.items()},
        {i: (np.array(n, dtype=np.int64), np.array(f, dtype=np.int64)) for i, (n, f) in lists.items()},
        record,
    )


def _ply_binary(data: bytes, offset: int, elements: list[_Element], want: dict, order: str, source: str) -> dict:
    """Read every element of a binary body and check that it ends exactly at the end of the file."""
    out = {}
    at = offset
    for el in elements:
        at, out[id(el)] = _ply_binary_element(data, at, el, want.get(id(el), set()), order, source)
    if at != len(data):
        raise GraspkitError(
            source, f"{_plural(len(data) - at, 'unexpected byte')} after the last element (byte offset {at})"
        )
    return out


def _ply_binary_element(data: bytes, at: int, el: _Element, want: set, order: str, source: str) -> tuple[int, _Values]:
    props = el.props
    lists = [i for i, p in enumerate(props) if p.count_type]
    left = len(data) - at
    header = f"PLY element {el.name!r} (header line {el.line})"
    if not lists:
        dtype = np.dtype([(f"p{i}", order + p.type) for i, p in enumerate(props)])
        if el.count * dtype.itemsize > left:
            raise GraspkitError(
                source,
                f"{header}: {_plural(el.count, 'record')} of {dtype.itemsize} bytes need {el.count * dtype.itemsize} bytes "
                f"from byte offset {at}, but the file has only {left} left",
            )
        table = np.frombuffer(data, dtype=dtype, count=el.count, offset=at)
        got = _Values({i: _float64(table[f"p{i}"]) for i in want})
        got.where = lambda r: f"{el.name} {r + 1} of {el.count} (byte offset {at + r * dtype.itemsize})"
        return at + el.count * dtype.itemsize, got
    least = sum(np.dtype(p.count_type or p.type).itemsize for p in props)
    if el.count * least > left:
        raise GraspkitError(
            source,
            f"{header}: {_plural(el.count, 'record')} of at least {_plural(least, 'byte')} cannot fit in the {left} bytes left "
            f"after byte offset {at}",
        )
    if len(lists) == 1:
        got = _ply_uniform(data, at, el, lists[0], want, order)
        if got is not None:
            return got
    return _ply_records(data, at, el, want, order, source)


def _ply_uniform(data: bytes, at: int, el: _Element, li: int, want: set, order: str) -> tuple[int, _Values] | None:
    """The fast path: if every record's list has as many entries as the first's, read them all as one table."""
    props = el.props
    head = sum(np.dtype(p.type).itemsize for p in props[:li])
    count_dtype = np.dtype(order + props[li].count_type)
    item = np.dtype(props[li].type).itemsize
    left = len(data) - at
    if el.count == 0 or head + count_dtype.itemsize > left:
        return None
    n = int(np.frombuffer(data, dtype=count_dtype, count=1, offset=at + head)[0])
    if n <= 0 or n * item > left:
        return None
    fields = [(f"p{i}", order + p.type) for i, p in enumerate(props[:li])]
    fields += [("n", count_dtype), (f"p{li}", order + props[li].type, (n,))]
    fields += [(f"p{i}", order + p.type) for i, p in enumerate(props) if i > li]
    dtype = np.dtype(fields)
    if el.count * dtype.itemsize > left:
        return None
    table = np.frombuffer(data, dtype=dtype, count=el.count, offset=at)
    if not np.all(table["n"] == n):
        return None
    got = _Values(where=lambda r: f"{el.name} {r + 1} of {el.count} (byte offset {at + r * dtype.itemsize})")
    for i in want:
        if i == li:
            got.lists[i] = (np.full(el.count, n, dtype=np.int64), table[f"p{i}"].reshape(-1).astype(np.int64))
        else:
            got.scalars[i] = _float64(table[f"p{i}"])
    return at + el.count * dtype.itemsize, got


def _ply_records(data: bytes, at: int, el: _Element, want: set, order: str, source: str) -> tuple[int, _Values]:
    """The general path: walk the records one by one, then gather the wanted values with numpy."""
    byteorder = "big" if order == ">" else "little"
    plan = []
    for i, p in enumerate(el.props):
        size = np.dtype(p.count_type or p.type).itemsize
        plan.append((i, p.count_type is not None, size, np.dtype(p.type).itemsize, (p.count_type or "u")[0] == "i"))
    starts: list[int] = []
    where_value: dict[int, list[int]] = {i: [] for i in want}
    lengths: dict[int, list[int]] = {i: [] for i in want if el.props[i].count_type}
    end = len(data)
    p = at

    def record(r: int) -> str:
        return f"{el.name} {r + 1} of {el.count} (byte offset {starts[r]})"

    for r in range(el.count):
        starts.append(p)
        for i, is_list, size, item, signed in plan:
            if not is_list:
                if i in where_value:
                    where_value[i].append(p)
                p += size
                continue
            if p + size > end:
                raise GraspkitError(source, f"{record(r)}: the file ends inside the record")
            n = int.from_bytes(data[p : p + size], byteorder, signed=signed)
            if n < 0:
                raise GraspkitError(source, f"{record(r)}: negative list length {n}")
            p += size
            if i in where_value:
                where_value[i].append(p)
                lengths[i].append(n)
            p += n * item
        if p > end:
            raise GraspkitError(source, f"{record(r)}: the record runs {p - end} bytes past the end of the file")
    raw = np.frombuffer(data, dtype=np.uint8)
    got = _Values(where=record)
    for i, offsets in where_value.items():
        dtype = np.dtype(order + el.props[i].type)
        offsets = np.array(offsets, dtype=np.int64)
        if i in lengths:
            n = np.array(lengths[i], dtype=np.int64)
            got.lists[i] = (n, _gather(raw, _ranges(offsets, n, dtype.itemsize), dtype).astype(np.int64))
        else:
            got.scalars[i] = _float64(_gather(raw, offsets, dtype))
    return p, got


def _gather(raw: np.ndarray, offsets: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Values of `dtype` stored at the given byte offsets of `raw`."""
    if not len(offsets):
        return np.zeros(0, dtype=dtype)
    return raw[offsets[:, None] + np.arange(dtype.itemsize)].view(dtype).reshape(-1)


# ----------------------------------------------------------------------------------------------
# OBJ


_OBJ_STATEMENTS = frozenset(
    b"v vt vn vp f l p o g s mg usemtl mtllib usemap maplib cstype deg bmat step curv curv2 surf parm trim hole "
    b"scrv sp end con bevel c_interp d_interp lod shadow_obj trace_obj ctech stech call csh".split()
)
_OBJ_KIND = {b"v": 1, b"f": 2}
_OBJ_REF = rb"[+-]?\d+(?:/[+-]?\d*(?:/[+-]?\d+)?)?"
_OBJ_REFS = re.compile(rb"(?:%s)(?: (?:%s))*" % (_OBJ_REF, _OBJ_REF))


def parse_obj(data: bytes, source: str) -> Arrays:
    """Wavefront OBJ: `v` lines and `f` lines of any arity, with v, v/vt, v//vn or v/vt/vn references.

    Negative references count back from the last vertex defined before the face. Other known
    statements (normals, texture coordinates, groups, materials, ...) are ignored.
    """
    t = _Tokens.of(_strip_comments(_unix_lines(data)))
    rows = t.nonempty()
    keys = t.take(t.first[rows])
    unknown = set(keys) - _OBJ_STATEMENTS
    if unknown:
        r = next(r for r, key in enumerate(keys) if key in unknown)
        raise GraspkitError(source, f"line {rows[r] + 1}: unknown OBJ statement {_show(keys[r])}")
    kind = np.fromiter(map(_OBJ_KIND.get, keys, itertools.repeat(0)), dtype=np.int8, count=len(keys))
    vlines, flines = rows[kind == 1], rows[kind == 2]
    nv, nf = len(vlines), len(flines)

    def vertex(r: int) -> str:
        return f"vertex {r + 1} of {nv} (line {vlines[r] + 1})"

    width = t.count[vlines] - 1
    bad = ~np.isin(width, (3, 4, 6, 7))
    if bad.any():
        r = int(np.argmax(bad))
        raise GraspkitError(source, f"{vertex(r)}: {width[r]} values, expected x y z [w] [r g b]")
    offsets = np.cumsum(width) - width
    values = _numbers(t.rest(vlines), float, lambda k: vertex(_owner(offsets, k)), source)
    vertices = values.reshape(-1, 3) if np.all(width == 3) else values[offsets[:, None] + np.arange(3)]
    _check_finite(vertices, vertex, source)

    def face(r: int) -> str:
        return f"face {r + 1} of {nf} (line {flines[r] + 1})"

    n = t.count[flines] - 1
    _check_arity(n, face, source)
    offsets = np.cumsum(n) - n
    refs = t.rest(flines)
    joined = b" ".join(refs)
    if b"/" in joined:
        if _OBJ_REFS.fullmatch(joined) is None:
            k = next(k for k, ref in enumerate(refs) if re.fullmatch(_OBJ_REF, ref) is None)
            raise GraspkitError(
                source,
                f"{face(_owner(offsets, k))}: {_show(refs[k])} is not a vertex reference (v, v/vt, v//vn, v/vt/vn)",
            )
        refs = re.sub(rb"/\S*", b"", joined).split()
    index = _numbers(refs, int, lambda k: face(_owner(offsets, k)), source)
    if (index <= 0).any():
        before = np.searchsorted(vlines, np.repeat(flines, n))  # vertices defined before each face line
        flat = np.where(index > 0, index - 1, before + index)
        bad = (index == 0) | (flat < 0)
        if bad.any():
            k = int(np.argmax(bad))
            problem = (
                "vertex index 0 (OBJ counts vertices from 1)"
                if index[k] == 0
                else f"vertex index {index[k]} out of range (only {before[k]} vertices precede the face)"
            )
            raise GraspkitError(source, f"{face(_owner(offsets, k))}: {problem}")
    else:
        flat = index - 1
    high = flat >= nv
    if high.any():
        k = int(np.argmax(high))
        raise GraspkitError(source, f"{face(_owner(offsets, k))}: vertex index {index[k]} out of range (valid 1..{nv})")
    return vertices, _fan(n, flat)


# ----------------------------------------------------------------------------------------------
# STL


_FACET = (b"facet", b"normal", None, None, None, b"outer", b"loop", b"vertex", None, None, None,
          b"vertex", None, None, None, b"vertex", None, None, None, b"endloop", b"endfacet")  # fmt: skip
_FACET_KEYS = np.array([i for i, word in enumerate(_FACET) if word is not None])
_FACET_NUMBERS = np.array([i for i, word in enumerate(_FACET) if word is None])


def parse_stl(data: bytes, source: str) -> Arrays:
    """ASCII or binary STL; identical corners are welded into shared vertices in order of first use.

    A file is ASCII when it starts with `solid` and its first kilobyte is text; otherwise its size
    must be exactly 84 + 50 * (triangle count in its header).
    """
    head = data[:1024]
    if head.lstrip()[:5].lower() == b"solid" and len(head.translate(None, _CONTROL)) == len(head):
        return _stl_ascii(data, source)
    return _stl_binary(data, source)


def _stl_binary(data: bytes, source: str) -> Arrays:
    if len(data) < 84:
        raise GraspkitError(source, f"binary STL: {len(data)} bytes, shorter than the 84-byte header")
    n = int.from_bytes(data[80:84], "little")
    if 84 + 50 * n != len(data):
        raise GraspkitError(
            source,
            f"binary STL: the header (byte offset 80) says {_plural(n, 'triangle')}, which take {84 + 50 * n} bytes, "
            f"but the file has {len(data)}",
        )
    table = np.frombuffer(
        data, dtype=np.dtype([("normal", "<f4", 3), ("v", "<f4", 9), ("attr", "<u2")]), count=n, offset=84
    )
    points = _float64(table["v"].reshape(-1, 3))
    _check_finite(points, lambda k: f"triangle {k // 3 + 1} of {n} (byte offset {84 + 50 * (k // 3)})", source)
    return _weld(points)


def _stl_ascii(data: bytes, source: str) -> Arrays:
    control = re.search(rb"[\x00-\x08\x0e-\x1f\x7f]", data)
    if control:  # also keeps numpy's byte strings, which drop trailing NULs, from matching damaged keywords
        line = _unix_lines(data[: control.start()]).count(b"\n") + 1
        raise GraspkitError(source, f"line {line}: control byte {_show(control.group())} in an ASCII STL")
    t = _Tokens.of(_unix_lines(data))
    rows = t.nonempty()
    keys = np.char.lower(np.array(t.take(t.first[rows]), dtype=bytes))
    marks = np.flatnonzero((keys == b"solid") | (keys == b"endsolid"))
    kinds = keys[marks]
    if not len(marks) or marks[0] != 0:
        raise GraspkitError(source, "not a valid STL mesh: does not start with 'solid'")
    expect = np.where(np.arange(len(marks)) % 2 == 0, b"solid", b"endsolid")
    wrong = kinds != expect
    if wrong.any() or len(marks) % 2:
        r = int(np.argmax(wrong)) if wrong.any() else len(marks)
        if r == len(marks):
            raise GraspkitError(source, f"the file ends inside solid (line {rows[marks[-1]] + 1}) without 'endsolid'")
        raise GraspkitError(
            source, f"line {rows[marks[r]] + 1}: {kinds[r].decode()} where {expect[r].decode()} was expected"
        )
    if marks[-1] != len(rows) - 1:
        raise GraspkitError(source, f"line {rows[marks[-1] + 1] + 1}: unexpected data after 'endsolid'")
    points, facets = [], 0
    for a, b in zip(marks[::2].tolist(), marks[1::2].tolist(), strict=True):
        lo = int(t.first[rows[a]] + t.count[rows[a]])
        hi = int(t.first[rows[b]])
        points.append(_stl_facets(t, lo, hi, facets, source))
        facets += len(points[-1]) // 3
    points = np.concatenate(points) if points else np.zeros((0, 3))
    return _weld(points)


def _stl_facets(t: _Tokens, lo: int, hi: int, done: int, source: str) -> np.ndarray:
    """Corners (3m, 3) of the m facets in words lo..hi of one solid, each exactly 21 words."""

    def facet(k: int) -> str:
        return f"facet {done + (k - lo) // 21 + 1} (line {t.line(k) + 1})"

    m = (hi - lo) // 21
    base = lo + 21 * np.arange(m)
    keys = np.char.lower(np.array(t.take((base[:, None] + _FACET_KEYS).ravel()), dtype=bytes)).reshape(
        m, len(_FACET_KEYS)
    )
    wrong = keys != np.array([w for w in _FACET if w is not None])
    if m and wrong.any():
        r, c = np.unravel_index(int(np.argmax(wrong)), wrong.shape)
        k = int(base[r] + _FACET_KEYS[c])
        raise GraspkitError(
            source, f"{facet(k)}: expected '{_FACET[_FACET_KEYS[c]].decode()}', found {_show(t.words[k])}"
        )
    if (hi - lo) % 21:
        k = lo + 21 * m
        tail = t.words[k:hi]
        wrong = [j for j, w in enumerate(tail) if _FACET[j] is not None and w.lower() != _FACET[j]]
        if wrong:
            j = wrong[0]
            raise GraspkitError(source, f"{facet(k + j)}: expected '{_FACET[j].decode()}', found {_show(tail[j])}")
        raise GraspkitError(
            source, f"{facet(k)}: the facet is cut short after {len(tail)} of its 21 words (line {t.line(hi - 1) + 1})"
        )
    numbers = (base[:, None] + _FACET_NUMBERS).ravel()
    values = _numbers(t.take(numbers), float, lambda k: facet(int(numbers[k])), source).reshape(m, 12)
    points = values[:, 3:].reshape(-1, 3)
    _check_finite(points, lambda k: facet(int(base[k // 3])), source)
    return points


_READERS: dict[str, Callable[[bytes, str], Arrays]] = {
    ".off": parse_off,
    ".ply": parse_ply,
    ".obj": parse_obj,
    ".stl": parse_stl,
}
