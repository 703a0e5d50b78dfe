"""OFF (and COFF, NOFF, CNOFF, ...): the header keyword, counts, vertices and polygon faces."""

from __future__ import annotations

import re

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.readers.common import (
    Arrays,
    _check_arity,
    _check_finite,
    _check_range,
    _count,
    _fan,
    _numbers,
    _owner,
    _ranges,
    _show,
    _strip_comments,
    _Tokens,
    _unix_lines,
)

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
