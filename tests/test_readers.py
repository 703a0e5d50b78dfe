"""graspkit's own mesh readers: known arrays, every defect class, regression crashers and fuzzing."""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import struct
import subprocess
import sys
import tempfile
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspkit import mesh as meshmod
from graspkit import readers
from graspkit.errors import GraspkitError
from graspkit.readers import common
from graspkit.shapes import bean, icosphere, write_off

CRASHERS = Path(__file__).resolve().parent / "data" / "crashers"


def read(tmp_path: Path, name: str, content: bytes | str) -> tuple[np.ndarray, np.ndarray]:
    path = tmp_path / name
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    return readers.read_mesh(path)


def refused(path: Path | str) -> str:
    """The one-line message of the GraspkitError that reading `path` raises."""
    with pytest.raises(GraspkitError) as err:
        meshmod.read_arrays(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message and "\r" not in message
    return message


# ----------------------------------------------------------------------------------------------
# Writers for the round-trip and fuzzing tests (test-side, independent of the readers)


def fmt(x: float) -> str:
    return repr(float(x))


def off_bytes(v: np.ndarray, polys: list[list[int]], keyword: str = "OFF", colour: bool = False) -> bytes:
    rows = [" ".join(map(fmt, p)) + (" 0.5 0.25 1 1" if colour else "") for p in v]
    rows += [" ".join(map(str, [len(p), *p])) for p in polys]
    return "\n".join([keyword, f"{len(v)} {len(polys)} 0", *rows, ""]).encode()


_PLY = {
    "f4": "float",
    "f8": "double",
    "u1": "uchar",
    "i1": "char",
    "u2": "ushort",
    "i2": "short",
    "u4": "uint",
    "i4": "int",
}


def ply_bytes(v: np.ndarray, polys: list[list[int]], fmt_: str, coord: str = "f8", count: str = "u1", index: str = "i4",
              extra: bool = False) -> bytes:  # fmt: skip
    """PLY with optional extra vertex property (uchar red) and face property (uchar flags) before the list."""
    head = ["ply", f"format {fmt_} 1.0", "comment made by the graspkit tests", f"element vertex {len(v)}"]
    head += [f"property {_PLY[coord]} {a}" for a in "xyz"] + (["property uchar red"] if extra else [])
    head += [f"element face {len(polys)}"] + (["property uchar flags"] if extra else [])
    head += [f"property list {_PLY[count]} {_PLY[index]} vertex_indices", "end_header"]
    header = ("\n".join(head) + "\n").encode()
    if fmt_ == "ascii":
        rows = [" ".join(map(fmt, p)) + (" 7" if extra else "") for p in v]
        rows += [("1 " if extra else "") + " ".join(map(str, [len(p), *p])) for p in polys]
        return header + ("\n".join(rows) + "\n").encode()
    order = "<" if fmt_ == "binary_little_endian" else ">"
    out = bytearray(header)
    for p in v:
        out += np.asarray(p, dtype=order + coord).tobytes() + (b"\x07" if extra else b"")
    for p in polys:
        out += (b"\x01" if extra else b"") + np.array([len(p)], dtype=order + count).tobytes()
        out += np.asarray(p, dtype=order + index).tobytes()
    return bytes(out)


def obj_bytes(v: np.ndarray, polys: list[list[int]], style: str = "plain") -> bytes:
    """OBJ; style 'slashes' writes v/vt/vn references, 'negative' relative indices."""
    rows = ["# made by the graspkit tests", "o thing"] + [f"v {' '.join(map(fmt, p))}" for p in v]
    rows += ["vn 0 0 1", "vt 0.5 0.5"]
    for p in polys:
        if style == "slashes":
            refs = [f"{i + 1}/1/1" for i in p]
        elif style == "negative":
            refs = [str(i - len(v)) for i in p]
        else:
            refs = [str(i + 1) for i in p]
        rows.append("f " + " ".join(refs))
    return ("\n".join(rows) + "\n").encode()


def stl_ascii_bytes(v: np.ndarray, f: np.ndarray) -> bytes:
    rows = ["solid test"]
    for tri in f:
        rows += ["facet normal 0 0 1", " outer loop"] + [f"  vertex {' '.join(map(fmt, v[i]))}" for i in tri]
        rows += [" endloop", "endfacet"]
    return ("\n".join(rows + ["endsolid test"]) + "\n").encode()


def stl_binary_bytes(v: np.ndarray, f: np.ndarray) -> bytes:
    table = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", 9), ("a", "<u2")])
    table["v"] = v[f].reshape(len(f), 9)
    return b"graspkit test binary STL".ljust(80, b"\0") + struct.pack("<I", len(f)) + table.tobytes()


def cube() -> tuple[np.ndarray, list[list[int]]]:
    """The unit cube as six outward quads."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return v, quads


def fan(polys: list[list[int]]) -> np.ndarray:
    return np.array([[p[0], p[k], p[k + 1]] for p in polys for k in range(1, len(p) - 1)], dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# Hand-written files with known arrays

SQUARE_V = [[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [1, 3, 0.5]]


def test_off_polygons_comments_and_blank_lines(tmp_path):
    text = "# a square and a pentagon\nOFF\n\n5 3 0 # counts\n0 0 0\n2 0 0\n2 2 0\n0 2 0\n1 3 0.5\n3 0 1 2\n4 0 2 3 4\n\n5 0 1 2 4 3\n"
    v, f = read(tmp_path, "a.off", text)
    assert v.dtype == np.float64 and f.dtype == np.int64
    assert v.tolist() == SQUARE_V
    assert f.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 1, 2], [0, 2, 4], [0, 4, 3]]


@pytest.mark.parametrize("ending", ["\n", "\r\n", "\r"])
def test_coff_with_rgba_and_face_colours_any_line_ending(tmp_path, ending):
    text = ending.join(["COFF", "4 2 0", "0 0 0 255 0 0 255", "1 0 0 0 255 0 255", "0 1 0 0 0 255 255",
                        "0 0 1 9 9 9 255", "3 0 1 2 1 0 0", "3 0 3 1 0.5 0.5 0.5 1", ""])  # fmt: skip
    v, f = read(tmp_path, "c.off", text)
    assert v.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert f.tolist() == [[0, 1, 2], [0, 3, 1]]


def test_noff_cnoff_and_counts_on_the_keyword_line(tmp_path):
    noff = "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"
    cnoff = "CNOFF 3 1 0\n0 0 0 0 0 1 1 0 0\n1 0 0 0 0 1 0 1 0\n0 1 0 0 0 1 0 0 1\n3 2 1 0\n"
    assert read(tmp_path, "n.off", noff)[1].tolist() == [[0, 1, 2]]
    v, f = read(tmp_path, "cn.off", cnoff)
    assert v.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and f.tolist() == [[2, 1, 0]]


def test_off_coordinates_are_double_precision(tmp_path):
    v, _ = read(tmp_path, "p.off", "OFF\n3 1 0\n10000000.1 0 0\n10000000.2 0 0\n10000000.1 1e-9 0\n3 0 1 2\n")
    assert v[:, 0].tolist() == [10000000.1, 10000000.2, 10000000.1] and v[2, 1] == 1e-9


def test_ply_ascii_skips_other_properties_and_elements(tmp_path):
    text = """ply
format ascii 1.0
comment vertex colours, a face flag before the list, texture lists and an edge element
element vertex 5
property float x
property uchar red
property double y
property int z
property list uchar float uv
element edge 2
property list uchar int pair
property float weight
element face 2
property uchar flag
property list uchar uint vertex_indices
property list uchar float texcoord
end_header
0 1 0 0 2 0.5 0.5
2 1 0 0 0
2 1 2 0 0
0 1 2 0 2 0.1 0.1
1 1 3 1 0
2 0 1 0.5
2 3 4 1
7 4 0 1 2 3 2 0.1 0.2
7 3 0 3 4 0
"""
    v, f = read(tmp_path, "a.ply", text)
    assert v.tolist() == [[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [1, 3, 1]]
    assert f.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4]]


@pytest.mark.parametrize("ending", ["\r", "\r\n"])
def test_ply_ascii_with_cr_line_endings(tmp_path, ending):
    v, polys = cube()
    data = ply_bytes(v, polys, "ascii").replace(b"\n", ending.encode())
    got_v, got_f = read(tmp_path, "cr.ply", data)
    assert got_v.tolist() == v.tolist() and got_f.tolist() == fan(polys).tolist()


def test_ply_binary_big_endian_with_ushort_counts_and_vertex_index(tmp_path):
    header = (
        b"ply\nformat binary_big_endian 1.0\nelement vertex 5\nproperty short x\nproperty short y\n"
        b"property float z\nproperty uchar alpha\nelement face 2\nproperty list ushort uint vertex_index\nend_header\n"
    )
    body = b"".join(struct.pack(">hhfB", x, y, z, 9) for x, y, z in SQUARE_V)
    body += struct.pack(">H3I", 3, 0, 1, 2) + struct.pack(">H4I", 4, 0, 2, 3, 4)
    v, f = read(tmp_path, "be.ply", header + body)
    assert v.tolist() == SQUARE_V
    assert f.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4]]


def test_ply_binary_little_endian_with_lists_in_skipped_elements(tmp_path):
    header = (
        b"ply\r\nformat binary_little_endian 1.0\r\nelement material 2\r\nproperty list uchar float rgb\r\n"
        b"element vertex 4\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\n"
        b"element face 2\r\nproperty list uchar float uv\r\nproperty list int int vertex_indices\r\nend_header\r\n"
    )
    body = struct.pack("<B3f", 3, 1, 0, 0) + struct.pack("<B", 0)
    body += struct.pack("<12d", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.25)
    body += struct.pack("<B2f", 2, 0.5, 0.5) + struct.pack("<i3i", 3, 0, 1, 2)
    body += struct.pack("<B", 0) + struct.pack("<i3i", 3, 0, 2, 3)
    v, f = read(tmp_path, "le.ply", header + body)
    assert v.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.25]]
    assert f.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_obj_slashes_negative_indices_polygons_and_other_statements(tmp_path):
    text = """# square and pentagon
mtllib none.mtl
o thing
v 0 0 0
v 2 0 0
v 2 2 0
vt 0 0
vn 0 0 1
g part
usemtl red
s off
f 1/1/1 2/1/1 3/1/1
v 0 2 0
v 1 3 0.5 1.0
f -5//1 -3//1 -2//1 -1//1
l 1 2
f 1/1 2 3
"""
    v, f = read(tmp_path, "a.obj", text.replace("\n", "\r"))
    assert v.tolist() == SQUARE_V
    assert f.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 1, 2]]


def test_obj_relative_indices_count_back_from_the_face(tmp_path):
    v, f = read(tmp_path, "r.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4 -1 -3\n")
    assert f.tolist() == [[0, 1, 2], [0, 3, 1]] and len(v) == 4


def test_stl_ascii_welds_equal_corners_in_order_of_first_use(tmp_path):
    text = """solid two
facet normal 0 0 1
 outer loop
  vertex 0.1 0 0
  vertex 1 0 0
  vertex 0 1 0
 endloop
endfacet
FACET NORMAL 0 0 -1
 OUTER LOOP
  VERTEX 1 1 -0.0
  VERTEX 1 0 0
  VERTEX 0 1 0
 ENDLOOP
ENDFACET
endsolid two
solid second
facet normal 1 0 0
 outer loop
  vertex 0.1 0 0
  vertex 0 1 0
  vertex 0 0 1e-300
 endloop
endfacet
endsolid
"""
    v, f = read(tmp_path, "a.stl", text)
    assert v.tolist() == [[0.1, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1e-300]]
    assert f.tolist() == [[0, 1, 2], [3, 1, 2], [0, 2, 4]]


def test_empty_meshes_have_no_triangles(tmp_path):
    for name, text in [("e.stl", "solid x\nendsolid x\n"), ("e.off", "OFF\n0 0 0\n"), ("e.obj", "# nothing\n"),
                       ("e.ply", PLY_HEAD.replace("vertex 3", "vertex 0").replace("face 1", "face 0"))]:  # fmt: skip
        v, f = read(tmp_path, name, text)
        assert v.shape == (0, 3) and f.shape == (0, 3)
        assert "has no triangles" in refused(tmp_path / name)
    (tmp_path / "c.stl").write_text("solid x\nfacet normal\nendsolid x\n")
    assert "facet 1 (line 2): the facet is cut short after 2 of its 21 words" in refused(tmp_path / "c.stl")


def test_stl_binary_welds_and_keeps_float32_values(tmp_path):
    v = np.array([[0.1, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    data = stl_binary_bytes(v, np.array([[0, 1, 2], [1, 3, 2]]))
    data = b"solid but binary".ljust(80, b"\0") + data[80:]  # a binary file whose header starts with 'solid'
    got_v, got_f = read(tmp_path, "b.stl", data)
    assert got_v.tolist() == v.astype(np.float32).astype(np.float64).tolist()
    assert got_f.tolist() == [[0, 1, 2], [1, 3, 2]]


@pytest.mark.parametrize(
    ("suffix", "make"),
    [
        (".off", lambda v, p: off_bytes(v, p)),
        (".off", lambda v, p: off_bytes(v, p, "COFF", colour=True)),
        (".ply", lambda v, p: ply_bytes(v, p, "ascii", extra=True)),
        (".ply", lambda v, p: ply_bytes(v, p, "binary_little_endian", extra=True)),
        (".ply", lambda v, p: ply_bytes(v, p, "binary_big_endian", count="u4", index="u2")),
        (".obj", lambda v, p: obj_bytes(v, p, "slashes")),
        (".obj", lambda v, p: obj_bytes(v, p, "negative")),
    ],
)
def test_round_trip_of_bean_and_cube_in_every_polygon_format(tmp_path, suffix, make):
    bv, bf = bean(2)
    for v, polys in [(bv, bf.tolist()), cube()]:
        got_v, got_f = read(tmp_path, "m" + suffix, make(v, polys))
        assert np.array_equal(got_v, v) and np.array_equal(got_f, fan(polys))


@pytest.mark.parametrize("make", [stl_ascii_bytes, stl_binary_bytes])
def test_round_trip_of_stl_gives_the_shared_vertices_back(tmp_path, make):
    v, f = bean(2)
    got_v, got_f = read(tmp_path, "b.stl", make(v, f))
    want = v if make is stl_ascii_bytes else v.astype(np.float32).astype(np.float64)
    assert np.array_equal(got_v[got_f], want[f])  # every corner, in double precision for ASCII
    assert len(got_v) == len(v)  # welded: as many vertices as the indexed mesh
    assert len(meshmod.load(tmp_path / "b.stl").faces) == len(f)


# ----------------------------------------------------------------------------------------------
# Every defect class gives one GraspkitError line naming the file

TRI = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n"
PLY_HEAD = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
PLY_VERTS = "0 0 0\n1 0 0\n0 1 0\n"
BIN_HEAD = PLY_HEAD.replace("ascii", "binary_little_endian").encode()
BIN_VERTS = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
FACET = "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
CUT_FACET = "".join(FACET.splitlines(keepends=True)[:4])  # ends after its second vertex line

DEFECTS = [
    # OFF
    ("off-bomb", ".off", "OFF\n1000000000 1000000000 0\n0 0 0\n", "promises 1000000000 vertices"),
    ("off-negative", ".off", "OFF\n-3 1 0\n0 0 0\n", "negative vertex count -3"),
    ("off-truncated", ".off", "OFF\n3 3 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "file ends after 1 of the 3 faces"),
    ("off-long", ".off", TRI + "3 0 1 2\n3 0 1 2\n", "line 7: unexpected data after the last of the 1 faces"),
    ("off-few-indices", ".off", TRI + "4 0 1 2\n", "face 1 of 1 (line 6): count says 4 vertex indices but 3 values follow"),
    ("off-more-indices", ".off", TRI + "3 0 1 2 0 1\n", "count says 3 vertex indices but 5 values follow"),
    ("off-two-vertices", ".off", TRI + "2 0 1\n", "face 1 of 1 (line 6): 2 vertices"),
    ("off-arity-bomb", ".off", TRI + "1000000000 0 1 2\n", "count says 1000000000 vertex indices"),
    ("off-index", ".off", TRI + "3 0 1 3\n", "face 1 of 1 (line 6): vertex index 3 out of range (valid 0..2)"),
    ("off-negative-index", ".off", TRI + "3 0 -1 2\n", "vertex index -1 out of range"),
    ("off-token", ".off", "OFF\n3 1 0\n0 0 0\n1 O 0\n0 1 0\n3 0 1 2\n", "vertex 2 of 3 (line 4): 'O' is not a number"),
    ("off-index-token", ".off", TRI + "3 0 1 2.0\n", "face 1 of 1 (line 6): '2.0' is not an integer"),
    ("off-underscore", ".off", "OFF\n3 1 0\n0 0 0\n1_0 0 0\n0 1 0\n3 0 1 2\n", "'1_0' is not a number"),
    ("off-nan", ".off", "OFF\n3 1 0\n0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n", "NaN or infinite values (vertex 2 of 3 (line 4))"),
    ("off-inf", ".off", "OFF\n3 1 0\n0 0 0\n1e999 0 0\n0 1 0\n3 0 1 2\n", "NaN or infinite"),
    ("off-width", ".off", "OFF\n3 1 0\n0 0 0\n1 0 0 5\n0 1 0\n3 0 1 2\n", "vertex 2 of 3 (line 4): 4 values, expected 3"),
    ("off-counts", ".off", "OFF\n3 1\n0 0 0\n", "expected 3 counts"),
    ("off-keyword", ".off", "ON\n3 1 0\n", "not a valid OFF mesh"),
    ("off-4d", ".off", "4OFF\n3 1 0\n", "not supported"),
    ("off-binary", ".off", "OFF BINARY\n\x00\x00", "binary OFF is not supported"),
    # PLY
    ("ply-bomb-ascii", ".ply", PLY_HEAD.replace("vertex 3", "vertex 1000000000") + PLY_VERTS, "of the 1000000000 vertex records"),
    ("ply-bomb-binary", ".ply", BIN_HEAD.replace(b"vertex 3", b"vertex 1000000000") + BIN_VERTS, "need 12000000000 bytes"),
    ("ply-face-bomb", ".ply", BIN_HEAD.replace(b"face 1", b"face 99999999999999999999") + BIN_VERTS, "cannot fit"),
    ("ply-negative", ".ply", PLY_HEAD.replace("face 1", "face -1") + PLY_VERTS, "negative face count -1"),
    ("ply-short", ".ply", BIN_HEAD + BIN_VERTS + b"\x03\0\0\0\0\1\0\0\0", "the record runs 4 bytes past the end"),
    ("ply-long", ".ply", BIN_HEAD + BIN_VERTS + struct.pack("<B3i", 3, 0, 1, 2) + b"\0", "1 unexpected byte after the last element (byte offset"),
    ("ply-255", ".ply", BIN_HEAD + BIN_VERTS + struct.pack("<B3i", 255, 0, 1, 2), "runs 1008 bytes past the end"),
    ("ply-two", ".ply", BIN_HEAD + BIN_VERTS + struct.pack("<B2i", 2, 0, 1), f"face 1 of 1 (byte offset {len(BIN_HEAD) + 36}): 2 vertices"),
    ("ply-index", ".ply", BIN_HEAD + BIN_VERTS + struct.pack("<B3i", 3, 0, 1, 5), "vertex index 5 out of range"),
    ("ply-ascii-count", ".ply", PLY_HEAD + PLY_VERTS + "3 0 1\n", "face 1 of 1 (line 13): vertex_indices has 3 entries"),
    ("ply-ascii-extra", ".ply", PLY_HEAD + "0 0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "vertex 1 of 3 (line 10): 4 values, expected 3"),
    ("ply-ascii-token", ".ply", PLY_HEAD + PLY_VERTS + "3 0 1 x\n", "face 1 of 1 (line 13): 'x' is not a number"),
    ("ply-ascii-trailing", ".ply", PLY_HEAD + PLY_VERTS + "3 0 1 2\n0 0 0\n", "line 14: unexpected data after the last element"),
    ("ply-no-vertex", ".ply", "ply\nformat ascii 1.0\nend_header\n", "no vertex element"),
    ("ply-no-end", ".ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "no end_header"),
    ("ply-type", ".ply", PLY_HEAD.replace("float x", "quad x") + PLY_VERTS, "unknown type 'quad'"),
    ("ply-float-count", ".ply", PLY_HEAD.replace("list uchar", "list float") + PLY_VERTS, "not an integer type"),
    ("ply-float-index", ".ply", PLY_HEAD.replace("uchar int", "uchar float") + PLY_VERTS, "list of integers"),
    ("ply-no-z", ".ply", PLY_HEAD.replace("property float z\n", "") + PLY_VERTS, "no property z"),
    ("ply-magic", ".ply", "plyx\n", "first line is not 'ply'"),
    ("ply-keyword", ".ply", PLY_HEAD.replace("element face", "elephant face"), "unknown header keyword 'elephant'"),
    ("ply-nan", ".ply", BIN_HEAD + struct.pack("<9f", 0, 0, 0, 1, float("nan"), 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2), f"vertex 2 of 3 (byte offset {len(BIN_HEAD) + 12})"),
    # OBJ
    ("obj-statement", ".obj", "v 0 0 0\nvv 1 0 0\n", "line 2: unknown OBJ statement 'vv'"),
    ("obj-two", ".obj", "v 0 0 0\nv 1 0 0\nf 1 2\n", "face 1 of 1 (line 3): 2 vertices"),
    ("obj-zero", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "vertex index 0"),
    ("obj-index", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "vertex index 4 out of range (valid 1..3)"),
    ("obj-relative", ".obj", "v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n", "vertex index -3 out of range (only 2 vertices precede"),
    ("obj-reference", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/a 3\n", "'2/a' is not a vertex reference"),
    ("obj-token", ".obj", "v 0 0 0\nv 1 0 zero\n", "vertex 2 of 2 (line 2): 'zero' is not a number"),
    ("obj-width", ".obj", "v 0 0\n", "vertex 1 of 1 (line 1): 2 values"),
    # STL
    ("stl-cut", ".stl", "solid s\n" + FACET + CUT_FACET + FACET + "endsolid s\n", "facet 2 (line 13): expected 'vertex', found 'facet'"),
    ("stl-seven", ".stl", "solid s\n" + FACET.replace("endloop", "vertex 1 1 1\nvertex 2 2 2\nvertex 3 3 3\nvertex 4 4 4\nendloop") + "endsolid s\n", "expected 'endloop', found 'vertex'"),
    ("stl-end", ".stl", "solid s\n" + FACET + FACET, "without 'endsolid'"),
    ("stl-short-end", ".stl", "solid s\n" + FACET + FACET[:-9] + "endsolid s\n", "cut short after 20 of its 21 words"),
    ("stl-after", ".stl", "solid s\n" + FACET + "endsolid s\njunk\n", "unexpected data after 'endsolid'"),
    ("stl-token", ".stl", "solid s\n" + FACET.replace("vertex 1 0 0", "vertex 1 0 O") + "endsolid s\n", "facet 1 (line 5): 'O' is not a number"),
    ("stl-control", ".stl", "solid s\n" + FACET * 15 + FACET.replace("facet normal", "facet\0 normal") + "endsolid s\n", "line 107: control byte '\\x00' in an ASCII STL"),
    ("stl-nan", ".stl", "solid s\n" + FACET.replace("vertex 1 0 0", "vertex 1 0 NaN") + "endsolid s\n", "NaN or infinite"),
    ("stl-binary-short", ".stl", b"\0" * 80 + struct.pack("<I", 2) + b"\0" * 99, "says 2 triangles, which take 184 bytes, but the file has 183"),
    ("stl-binary-long", ".stl", b"\0" * 80 + struct.pack("<I", 1) + b"\0" * 51, "says 1 triangle, which take 134 bytes, but the file has 135"),
    ("stl-binary-bomb", ".stl", b"\0" * 80 + struct.pack("<I", 2**32 - 1) + b"\0" * 50, "says 4294967295 triangles"),
    ("stl-binary-tiny", ".stl", b"\0" * 40, "shorter than the 84-byte header"),
    ("stl-binary-nan", ".stl", b"\0" * 80 + struct.pack("<I", 1) + struct.pack("<12fH", 0, 0, 0, 0, 0, 0, 1, 0, float("inf"), 0, 1, 0, 0), "triangle 1 of 1 (byte offset 84)"),
]  # fmt: skip


@pytest.mark.parametrize(("suffix", "content", "problem"), [d[1:] for d in DEFECTS], ids=[d[0] for d in DEFECTS])
def test_each_defect_is_one_error_line_naming_the_file_element_and_place(tmp_path, suffix, content, problem):
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    message = refused(path)
    assert problem in message, message


def test_only_regular_files_are_opened(tmp_path):
    assert "is a directory" in refused(tmp_path)
    (tmp_path / "dir.off").mkdir()
    assert "is a directory" in refused(tmp_path / "dir.off")
    link = tmp_path / "null.off"
    link.symlink_to(os.devnull)
    assert "character device" in refused(link)
    (tmp_path / "dangling.off").symlink_to(tmp_path / "nowhere.off")
    assert "no such file" in refused(tmp_path / "dangling.off")
    assert "unsupported format" in refused(Path(__file__))


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not hasattr(signal, "SIGALRM"), reason="needs POSIX FIFOs and alarms")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    pipe = tmp_path / "pipe.off"
    os.mkfifo(pipe)

    def hung(*_):
        raise TimeoutError("the reader blocked on a FIFO")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(10)
    try:
        assert "named pipe (FIFO)" in refused(pipe)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root can read any file")
def test_an_unreadable_file_is_refused(tmp_path):
    path = tmp_path / "secret.off"
    path.write_text(TRI + "3 0 1 2\n")
    path.chmod(0)
    assert "cannot be read (Permission denied)" in refused(path)


def _limited(limit: int = 4 << 30):
    """preexec_fn: cap the child's address space so that a regression fails instead of exhausting the machine."""
    return lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


@pytest.mark.skipif(sys.platform != "linux", reason="uses RLIMIT_AS and /proc/self/status")
def test_header_bombs_are_refused_under_a_tight_memory_limit(tmp_path):
    """In a child whose address space is capped at what it already uses plus 256 MiB."""
    bombs = [
        CRASHERS / n
        for n in ("off_header_bomb.off", "ply_header_bomb.ply", "ply_face_bomb.ply", "stl_binary_count_bomb.stl")
    ]
    for i, (_, suffix, content, _) in enumerate(d for d in DEFECTS if "bomb" in d[0]):
        bombs.append(tmp_path / f"bomb{i}{suffix}")
        bombs[-1].write_bytes(content.encode() if isinstance(content, str) else content)
    bombs.append(tmp_path / "huge.off")
    bombs[-1].write_text("OFF\n" + "9" * 40 + " 9 0\n0 0 0\n")
    code = (
        "import json, resource, sys\n"
        "from graspkit import readers\n"
        "from graspkit.errors import GraspkitError\n"
        "size = next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmSize')) * 1024\n"
        "resource.setrlimit(resource.RLIMIT_AS, (size + (256 << 20),) * 2)\n"
        "out = {}\n"
        "for p in sys.argv[1:]:\n"
        "    try:\n"
        "        readers.read_mesh(p)\n"
        "        out[p] = 'read'\n"
        "    except GraspkitError:\n"
        "        out[p] = 'GraspkitError'\n"
        "    except MemoryError:\n"
        "        out[p] = 'MemoryError'\n"
        "print(json.dumps(out))\n"
    )
    res = subprocess.run([sys.executable, "-c", code, *map(str, bombs)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {str(p): "GraspkitError" for p in bombs}


# ----------------------------------------------------------------------------------------------
# Regression files of the old reader (scripts/make_crashers.py)

MANIFEST = json.loads((CRASHERS / "manifest.json").read_text()) if (CRASHERS / "manifest.json").exists() else {}


def test_every_crasher_file_is_in_the_manifest():
    assert MANIFEST, "run python scripts/make_crashers.py"
    assert sorted(p.name for p in CRASHERS.iterdir() if p.name != "manifest.json") == sorted(MANIFEST)


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_crashers_get_the_recorded_verdict(name):
    entry = MANIFEST[name]
    path = CRASHERS / name
    if entry["verdict"] == "error":
        assert entry["match"] in refused(path)
        return
    v, f = meshmod.read_arrays(path)
    assert (len(v), len(f)) == (entry["vertices"], entry["faces"])
    assert len(meshmod.load(path).faces) == entry["load_faces"]


def test_the_offset_mesh_keeps_every_vertex_apart():
    v, _ = meshmod.read_arrays(CRASHERS / "off_offset_1e7.off")
    assert len(np.unique(v, axis=0)) == len(v) and v.min() > 9e6


def _cli(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "graspkit", "run", str(path), "--no-collision", "--levels", "1", "-q"],
        capture_output=True, text=True, timeout=300, preexec_fn=_limited(), stdin=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.mark.skipif(sys.platform != "linux", reason="uses RLIMIT_AS, FIFOs and /dev/zero")
@pytest.mark.parametrize("case", ["off_header_bomb.off", "ply_face_255.ply", "stl_cut_facet.stl", "fifo", "/dev/zero"])
def test_cli_exits_2_with_one_line_and_no_traceback(tmp_path, case):
    if case == "fifo":
        path = tmp_path / "pipe.off"
        os.mkfifo(path)
    elif case.startswith("/dev/"):
        path = tmp_path / "zero.obj"
        path.symlink_to(case)
    else:
        path = CRASHERS / case
    res = _cli(path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in res.stderr, res.stderr


# ----------------------------------------------------------------------------------------------
# Shared meshes: the same arrays as Open3D's readers (kept as a reference in tests only)

SHARED = ["bunny.off", "cow.off", "dinopet.off", "genustwo.off", "holyplate.off", "octopus.off", "teapot.off",
          "torus30x30.off", "stanford-bunny.obj"]  # fmt: skip


@pytest.mark.shared
@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n == "stanford-bunny.obj" else n for n in SHARED]
)
def test_shared_meshes_read_as_open3d_reads_them(shared_mesh, name):
    """Same triangles; Open3D read text in single precision and renumbered OBJ vertices by first use."""
    import open3d as o3d

    path = shared_mesh(name)
    ours_v, ours_f = meshmod.read_arrays(path)
    theirs = o3d.io.read_triangle_mesh(str(path), enable_post_processing=False, print_progress=False)
    theirs_v, theirs_f = np.asarray(theirs.vertices), np.asarray(theirs.triangles)
    if name.endswith(".off"):
        assert np.array_equal(ours_f, theirs_f)
        assert np.allclose(ours_v, theirs_v, rtol=1e-7, atol=0)
    assert len(ours_f) == len(theirs_f)
    assert np.allclose(ours_v[ours_f], theirs_v[theirs_f], rtol=1e-7, atol=0)  # every corner of every triangle
    ours, old = meshmod.load(path), meshmod.prepare(theirs_v, theirs_f, str(path))
    assert (len(ours.vertices), len(ours.faces), ours.closed) == (len(old.vertices), len(old.faces), old.closed)


# ----------------------------------------------------------------------------------------------
# Property-based tests and mutation fuzzing


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(st.binary(max_size=200).map(lambda b: bytes(x if x > 40 else b" \t\n\r\x0b\x0c\x00\x1c"[x % 8] for x in b)))
def test_tokenizer_agrees_with_splitting_each_line(text):
    t = common._Tokens.of(text)
    lines = text.split(b"\n")
    assert t.count.tolist() == [len(line.split()) for line in lines]
    assert t.words == text.split()
    assert all(t.words[t.first[i] : t.first[i] + t.count[i]] == line.split() for i, line in enumerate(lines))


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(st.lists(st.one_of(st.integers(-(10**18) + 1, 10**18 - 1).map(lambda i: str(i).encode()),
                          st.sampled_from([b"+7", b"007", b"-0", b"1-2", b"+", b"-", b"1.0", b"1_0", b"0x1", b"9" * 19,
                                           b"\xd9", b"12a"])), min_size=1, max_size=8))  # fmt: skip
def test_integer_parsing_matches_python(words):
    try:
        want = [int(w) for w in words]
        ok = all(b"_" not in w for w in words) and all(-(2**63) <= x < 2**63 for x in want)
    except ValueError:
        ok = False
    if ok:
        assert common._numbers(words, int, str, "x").tolist() == want
    else:
        with pytest.raises(GraspkitError):
            common._numbers(words, int, str, "x")


def off_triangles(data: bytes) -> int:
    """Triangles an OFF file describes: the fans of the face lines its header counts (a simple reference)."""
    text = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    rows = [r for r in (line.split(b"#")[0].split() for line in text.split(b"\n")) if r]
    glued = re.fullmatch(rb"(?:ST)?C?N?OFF(\d*)", rows[0][0]).group(1)
    counts, start = ([glued] if glued else []) + rows[0][1:], 1
    if not counts:
        counts, start = rows[1], 2
    nv, nf = int(counts[0]), int(counts[1])
    return sum(int(r[0]) - 2 for r in rows[start + nv : start + nv + nf])


def obj_triangles(data: bytes) -> int:
    text = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return sum(len(w) - 3 for w in (line.split(b"#")[0].split() for line in text.split(b"\n")) if w and w[0] == b"f")


def stl_triangles(data: bytes) -> int:
    head = data[:1024]
    if head.lstrip()[:5].lower() == b"solid" and not re.search(rb"[\x00-\x08\x0e-\x1f\x7f]", head):
        rows = [r.lower().split() for r in data.replace(b"\r", b"\n").split(b"\n")]
        return sum(r.count(b"facet") for r in rows if r and r[0] not in (b"solid", b"endsolid"))
    return int.from_bytes(data[80:84], "little")


_STRUCT = {"char": "b", "int8": "b", "uchar": "B", "uint8": "B", "short": "h", "int16": "h", "ushort": "H",
           "uint16": "H", "int": "i", "int32": "i", "uint": "I", "uint32": "I", "float": "f", "float32": "f",
           "double": "d", "float64": "d"}  # fmt: skip


def ply_triangles(data: bytes) -> int:
    """Triangles a PLY file describes, walking its records with struct (a simple reference)."""
    eol = b"\r\n" if data[3:5] == b"\r\n" else data[3:4]
    end = re.search(rb"(?:\r\n|\r|\n)end_header[ \t]*", data)
    body = data[end.end() :]
    body = body[len(eol) :] if body.startswith(eol) else body[2:] if body.startswith(b"\r\n") else body[1:]
    elements = []
    for line in re.split(rb"\r\n|\r|\n", data[: end.start()])[1:]:
        w = [x.decode("latin-1") for x in line.split()]
        if w and w[0] == "format":
            form = w[1]
        elif w and w[0] == "element":
            elements.append((w[1], int(w[2]), []))
        elif w and w[0] == "property":
            elements[-1][2].append(w[1:])
    total = 0
    if form == "ascii":
        rows = [r for r in (x.split() for x in re.split(rb"\r\n|\r|\n", body)) if r]
        for name, count, props in elements:
            if name == "face":
                at = next(i for i, p in enumerate(props) if p[-1] in ("vertex_indices", "vertex_index"))
                total += sum(int(r[at]) - 2 for r in rows[:count])
            rows = rows[count:]
        return total
    order = "<" if form == "binary_little_endian" else ">"
    p = 0
    for name, count, props in elements:
        for _ in range(count):
            for prop in props:
                if prop[0] == "list":
                    (n,) = struct.unpack_from(order + _STRUCT[prop[1]], body, p)
                    p += struct.calcsize(_STRUCT[prop[1]]) + n * struct.calcsize(_STRUCT[prop[2]])
                    if name == "face" and prop[3] in ("vertex_indices", "vertex_index"):
                        total += n - 2
                else:
                    p += struct.calcsize(_STRUCT[prop[0]])
    return total


def _bases() -> list[tuple[str, str, bytes]]:
    v, f = icosphere(0)
    tris = f.tolist()
    cv, quads = cube()
    with tempfile.TemporaryDirectory() as tmp:
        write_off(os.path.join(tmp, "ico.off"), v, f)
        with open(os.path.join(tmp, "ico.off"), "rb") as fh:
            shipped_writer = fh.read()
    return [
        ("off", ".off", shipped_writer),
        ("coff-quads", ".off", off_bytes(cv, quads, "COFF", colour=True)),
        ("ply-ascii", ".ply", ply_bytes(v, tris, "ascii", extra=True)),
        ("ply-le", ".ply", ply_bytes(v, tris, "binary_little_endian", coord="f4", extra=True)),
        ("ply-be-quads", ".ply", ply_bytes(cv, quads, "binary_big_endian", count="u2", index="u4")),
        ("obj-slashes", ".obj", obj_bytes(v, tris, "slashes")),
        ("obj-negative-quads", ".obj", obj_bytes(cv, quads, "negative")),
        ("stl-ascii", ".stl", stl_ascii_bytes(v, f)),
        ("stl-binary", ".stl", stl_binary_bytes(v, f)),
    ]


BASES = _bases()
TRIANGLES = {".off": off_triangles, ".ply": ply_triangles, ".obj": obj_triangles, ".stl": stl_triangles}
CHUNKS = st.one_of(
    st.binary(min_size=1, max_size=3),
    st.sampled_from([b"\n", b"\r", b" ", b"-", b"9", b"0", b"\x00", b"1e9", b"nan", b"/"]),
)
MUTATIONS = st.lists(st.tuples(st.sampled_from(["delete", "insert", "flip", "replace", "truncate"]), st.integers(0, 1 << 16), CHUNKS),
                     min_size=1, max_size=3)  # fmt: skip


def mutate(data: bytes, mutations: list[tuple[str, int, bytes]]) -> bytes:
    """Apply byte deletions, insertions, bit flips, replacements and truncations; half land in the first 64 bytes."""
    out = bytearray(data)
    for kind, where, chunk in mutations:
        i = (where // 2) % (len(out) + 1) if where % 2 else (where // 2) % min(64, len(out) + 1)
        if kind == "delete":
            del out[i : i + len(chunk)]
        elif kind == "insert":
            out[i:i] = chunk
        elif kind == "flip" and i < len(out):
            out[i] ^= 1 << (chunk[0] % 8)
        elif kind == "replace":
            out[i : i + len(chunk)] = chunk
        elif kind == "truncate":
            del out[max(i, 1) :]
    return bytes(out)


def test_fuzz_bases_are_read_exactly():
    for name, suffix, data in BASES:
        v, f = readers.parse(data, suffix, name)
        assert len(f) == TRIANGLES[suffix](data), name


@pytest.mark.parametrize(("name", "suffix", "base"), BASES, ids=[b[0] for b in BASES])
@settings(max_examples=45, deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))
@given(mutations=MUTATIONS)
def test_mutated_files_give_the_described_mesh_or_one_error_line(name, suffix, base, mutations):
    """Never another exception, never a partial mesh, and memory bounded by the file's size."""
    data = mutate(base, mutations)
    source = f"fuzz-{name}{suffix}"
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a numpy warning would be a second line on the CLI's stderr
            v, f = readers.parse(data, suffix, source)
    except GraspkitError as exc:
        message = str(exc)
        assert message.startswith(source + ": ") and "\n" not in message and "\r" not in message
        return
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < (1 << 20) + 200 * len(data), f"{peak} bytes allocated for a {len(data)}-byte file"
    assert v.dtype == np.float64 and v.shape[1:] == (3,) and np.isfinite(v).all()
    assert f.dtype == np.int64 and f.shape[1:] == (3,) and (len(f) == 0 or (f.min() >= 0 and f.max() < len(v)))
    assert len(f) == TRIANGLES[suffix](data)


WORDS = {
    ".off": [b"OFF", b"COFF", b"NOFF", b"OFF3", b"3", b"1", b"0", b"2", b"-1", b"4", b"1e400", b"nan", b"#", b"x", b"0.5"],
    ".ply": [b"ply", b"format", b"ascii", b"binary_little_endian", b"1.0", b"element", b"vertex", b"face", b"property",
             b"list", b"uchar", b"int", b"float", b"x", b"y", b"z", b"vertex_indices", b"end_header", b"0", b"1", b"3",
             b"-1", b"comment", b"\x00", b"\xff"],
    ".obj": [b"v", b"f", b"vn", b"1", b"2", b"3", b"-1", b"-4", b"0", b"1/1", b"1//1", b"1/1/1", b"/", b"#", b"0.5"],
    ".stl": [b"solid", b"endsolid", b"facet", b"normal", b"outer", b"loop", b"vertex", b"endloop", b"endfacet", b"0",
             b"1", b"x", b"\x00"],
}  # fmt: skip


@pytest.mark.parametrize("suffix", sorted(WORDS))
@settings(max_examples=100, deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_word_soup_gives_a_mesh_or_one_error_line(suffix, data):
    """Short files of the format's own words in random order: the edge cases byte mutations rarely reach."""
    words = data.draw(
        st.lists(
            st.tuples(st.sampled_from(WORDS[suffix]), st.sampled_from([b" ", b"\n", b"\r", b"\r\n", b""])), max_size=40
        )
    )
    text = b"".join(w + s for w, s in words) or b" "
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            v, f = readers.parse(text, suffix, "soup" + suffix)
        except GraspkitError as exc:
            assert "\n" not in str(exc) and "\r" not in str(exc)
            return
    assert len(f) == TRIANGLES[suffix](text) and (len(f) == 0 or (f.min() >= 0 and f.max() < len(v)))
