"""STL, ascii and binary: facets, their corners welded into shared vertices."""

from __future__ import annotations

import re

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.readers.common import (
    _CONTROL,
    Arrays,
    _check_finite,
    _float64,
    _numbers,
    _plural,
    _show,
    _Tokens,
    _unix_lines,
    _weld,
)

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
