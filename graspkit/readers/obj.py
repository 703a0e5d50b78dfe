"""Wavefront OBJ: `v` and `f` statements (with texture and normal references), others skipped."""

from __future__ import annotations

import itertools
import re

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.readers.common import (
    Arrays,
    _check_arity,
    _check_finite,
    _fan,
    _numbers,
    _owner,
    _show,
    _strip_comments,
    _Tokens,
    _unix_lines,
)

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
