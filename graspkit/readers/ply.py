"""PLY, ascii and binary (little- and big-endian): header, elements and their property lists."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.readers.common import (
    Arrays,
    Where,
    _always,
    _check_arity,
    _check_finite,
    _check_range,
    _count,
    _fan,
    _float64,
    _numbers,
    _owner,
    _plural,
    _ranges,
    _show,
    _Tokens,
    _unix_lines,
)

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
