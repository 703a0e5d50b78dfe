"""Regenerate tests/data/crashers/: damaged and hostile meshes made from the shipped meshes/bean.off.

Each file reproduces an input that crashed, hung or misled graspkit's old Open3D-based reader.
manifest.json says what a correct reader must do with each: refuse it (verdict "error", with a
phrase the one-line message must contain) or read it (verdict "ok", with the vertex and triangle
counts `read_arrays` must return and the face count after `load`). The verdicts follow from how
each file is built, not from running any reader. Run: python scripts/make_crashers.py
"""

from __future__ import annotations

import json
import os
import struct

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(REPO, "tests", "data", "crashers")


def read_bean() -> tuple[np.ndarray, np.ndarray]:
    """meshes/bean.off (plain OFF, triangles, as graspkit.shapes.write_off writes it)."""
    with open(os.path.join(REPO, "meshes", "bean.off")) as fh:
        lines = fh.read().split("\n")
    nv, nf, _ = map(int, lines[1].split())
    v = np.array([row.split() for row in lines[2 : 2 + nv]], dtype=np.float64)
    f = np.array([row.split()[1:] for row in lines[2 + nv : 2 + nv + nf]], dtype=np.int64)
    return v, f


def submesh(v: np.ndarray, f: np.ndarray, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The first n_faces faces and the vertices they use, renumbered in order of first use."""
    f = f[:n_faces]
    used, first = np.unique(f.ravel(), return_index=True)
    order = used[np.argsort(first)]
    remap = np.empty(len(v), dtype=np.int64)
    remap[order] = np.arange(len(order))
    return v[order], remap[f]


def quads(f: np.ndarray) -> list[list[int]]:
    """Pairs of triangles sharing an edge merged into quads (a, d, b, c) whose fan gives them back.

    (a, b, c) and its neighbour (b, a, d) across edge ab fan from a into (a, d, b) and (a, b, c).
    Unpaired triangles stay triangles; every input triangle appears exactly once.
    """
    owner = {}
    for i, (a, b, c) in enumerate(f.tolist()):
        for x, y in ((a, b), (b, c), (c, a)):
            owner[(x, y)] = i
    used = np.zeros(len(f), dtype=bool)
    polys = []
    for i, tri in enumerate(f.tolist()):
        if used[i]:
            continue
        used[i] = True
        for k in range(3):
            a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
            j = owner.get((b, a))
            if j is not None and not used[j]:
                d = next(x for x in f[j].tolist() if x not in (a, b))
                used[j] = True
                polys.append([a, d, b, c])
                break
        else:
            polys.append(tri)
    return polys


def off_text(v: np.ndarray, polys, header: str | None = None) -> str:
    rows = [f"{x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    rows += [" ".join(map(str, [len(p), *p])) for p in polys]
    return f"OFF\n{header or f'{len(v)} {len(polys)} 0'}\n" + "\n".join(rows) + "\n"


def ply_header(fmt: str, n_vertices: int | str, n_faces: int | str) -> bytes:
    return (
        f"ply\nformat {fmt} 1.0\ncomment from meshes/bean.off\nelement vertex {n_vertices}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()


def ply_ascii(v: np.ndarray, f: np.ndarray) -> bytes:
    rows = [f"{x!r} {y!r} {z!r}" for x, y, z in v.tolist()] + [f"3 {a} {b} {c}" for a, b, c in f.tolist()]
    return ply_header("ascii", len(v), len(f)) + ("\n".join(rows) + "\n").encode()


def ply_binary_body(v: np.ndarray, f: np.ndarray) -> bytes:
    face = np.zeros(len(f), dtype=np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    face["n"], face["i"] = 3, f
    return v.astype("<f8").tobytes() + face.tobytes()


def stl_ascii_facets(v: np.ndarray, f: np.ndarray) -> list[list[str]]:
    """The seven lines of each facet of an ASCII STL."""
    out = []
    for tri in f.tolist():
        p = v[tri]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n = (n / np.linalg.norm(n)).tolist()
        corners = [f"      vertex {x!r} {y!r} {z!r}" for x, y, z in p.tolist()]
        out.append(
            [f"  facet normal {n[0]!r} {n[1]!r} {n[2]!r}", "    outer loop", *corners, "    endloop", "  endfacet"]
        )
    return out


def stl_ascii(facets: list[list[str]]) -> bytes:
    return ("solid bean\n" + "".join("\n".join(lines) + "\n" for lines in facets) + "endsolid bean\n").encode()


def stl_binary(v: np.ndarray, f: np.ndarray, count: int | None = None) -> bytes:
    table = np.zeros(len(f), dtype=np.dtype([("normal", "<f4", 3), ("v", "<f4", 9), ("attr", "<u2")]))
    table["v"] = v[f].reshape(len(f), 9)
    header = b"binary STL from meshes/bean.off".ljust(80, b" ")
    return header + struct.pack("<I", len(f) if count is None else count) + table.tobytes()


def cases() -> list[tuple[str, bytes, dict]]:
    """(file name, contents, manifest entry) of every regression case."""
    v, f = read_bean()
    small_v, small_f = submesh(v, f, 1000)
    tiny_v, tiny_f = submesh(v, f, 200)
    out = []

    def error(name: str, data: bytes, old: str, match: str) -> None:
        out.append((name, data, {"verdict": "error", "match": match, "old_reader": old}))

    def ok(name: str, data: bytes, old: str, n_vertices: int, n_faces: int) -> None:
        entry = {"verdict": "ok", "vertices": n_vertices, "faces": n_faces, "load_faces": n_faces, "old_reader": old}
        out.append((name, data, entry))

    body = "\n".join(off_text(tiny_v, tiny_f).split("\n")[2:14]) + "\n"
    error(
        "off_header_bomb.off",
        f"OFF\n1000000000 1000000000 0\n{body}".encode(),
        "allocates for 10^9 vertices over a few bytes: 22.8 GB, OOM kill (std::bad_alloc under a limit)",
        "promises",
    )
    error(
        "off_negative_count.off",
        f"OFF\n-12 200 0\n{body}".encode(),
        "MemoryError traceback (std::bad_alloc)",
        "negative vertex count",
    )

    part = ply_binary_body(tiny_v, tiny_f)[:120]
    error(
        "ply_header_bomb.ply",
        ply_header("binary_little_endian", 10**9, len(tiny_f)) + part,
        "allocates for 10^9 vertices over 120 bytes: MemoryError traceback",
        "need",
    )
    error(
        "ply_face_bomb.ply",
        ply_header("binary_little_endian", 4, 10**9) + part,
        "refused, but only as 'has no triangles', not naming the problem",
        "cannot fit",
    )
    error(
        "ply_negative_count.ply",
        ply_header("binary_little_endian", -5, len(tiny_f)) + part,
        "refused, but only as 'has no triangles', not naming the problem",
        "negative vertex count",
    )
    error(
        "stl_binary_count_bomb.stl",
        stl_binary(tiny_v, tiny_f, count=10**9),
        "refused, but only as 'has no triangles', not naming the problem",
        "says 1000000000 triangles",
    )

    mid_v, mid_f = submesh(v, f, 3480)
    text = off_text(mid_v, mid_f).split("\n")
    error(
        "off_truncated.off",
        ("\n".join(text[: 2 + len(mid_v) + 114]) + "\n").encode(),
        "exit 0: a grasp on the 114 faces read of the 3480 promised",
        "file ends after 114 of the 3480 faces",
    )
    error(
        "off_long_body.off",
        (off_text(tiny_v, tiny_f) + "0 0 0\n").encode(),
        "exit 0: the extra line is ignored",
        "unexpected data",
    )
    polys = [list(p) for p in tiny_f.tolist()]
    polys[5] = polys[5][:2]
    error(
        "off_two_vertex_faces.off",
        off_text(tiny_v, polys).encode(),
        "exit 0: the 2-vertex face becomes a made-up triangle",
        "a face needs at least 3",
    )
    lines = off_text(tiny_v, tiny_f).split("\n")
    row = 2 + len(tiny_v) + 7
    lines[row] = "4 " + lines[row][2:]
    error(
        "off_short_face_line.off",
        "\n".join(lines).encode(),
        "exit 0: reading stops at the short line, 7 of the 200 faces",
        "count says 4",
    )

    ascii_ply = ply_ascii(small_v, small_f)
    ok("ply_cr_only.ply", ascii_ply.replace(b"\n", b"\r"), "SIGABRT", len(small_v), len(small_f))
    rows = ascii_ply.split(b"\n")
    at = sum(len(r) + 1 for r in rows[: 10 + len(small_v) + 8]) + 2  # after the count of face 9
    error(
        "ply_ascii_inserted.ply",
        ascii_ply[:at] + b"7 " + ascii_ply[at:],
        "exit 0: 10 of the 1000 faces after a 2-byte insertion",
        "face 9 of",
    )

    header = ply_header("binary_little_endian", len(small_v), len(small_f))
    body = ply_binary_body(small_v, small_f)
    cut = len(small_v) * 24 + 13 * 500 + 6  # inside face 501
    error("ply_deleted_byte.ply", header + body[:cut] + body[cut + 1 :], "SIGSEGV in Open3D", "")
    rng = np.random.default_rng(0)
    error(
        "ply_random_body.ply",
        header + rng.integers(0, 256, len(body), dtype=np.uint8).tobytes(),
        "SIGSEGV in Open3D",
        "",
    )
    lists = bytearray(body)
    lists[len(small_v) * 24 + 13 * 10] = 255
    error("ply_face_255.ply", header + bytes(lists), "SIGSEGV in Open3D", "")

    facets = stl_ascii_facets(tiny_v, tiny_f)
    cut_facets = [list(x) for x in facets]
    cut_facets[100] = cut_facets[100][:4]
    error(
        "stl_cut_facet.stl",
        stl_ascii(cut_facets),
        "refused, but only as 'has no triangles', not naming the problem",
        "expected 'vertex'",
    )
    seven = [list(x) for x in facets]
    seven[50] = seven[50][:5] + seven[50][2:5] + seven[50][2:3] + seven[50][5:]  # 7 vertex lines
    error(
        "stl_seven_vertices.stl", stl_ascii(seven), "exit 0: the extra vertex lines are ignored", "expected 'endloop'"
    )
    whole = stl_ascii(facets)
    error(
        "stl_truncated.stl",
        whole[: whole.index(b"endloop", len(whole) // 2)],
        "exit 0: 101 of the 200 facets",
        "without 'endsolid'",
    )
    error(
        "stl_binary_short.stl",
        stl_binary(tiny_v, tiny_f)[:-10],
        "refused, but only as 'has no triangles', not naming the problem",
        "says 200 triangles",
    )

    obj = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in v.tolist())
    obj += "".join("f " + " ".join(str(i + 1) for i in p) + "\n" for p in quads(f))
    ok("obj_quads.obj", obj.encode(), "exit 0: keeps the 964 triangles and drops the 2078 quads", len(v), len(f))
    ok(
        "off_offset_1e7.off",
        off_text(v + 1e7, f).encode(),
        "single precision: 2562 vertices collapse to 27 points, 46 of 5120 faces survive cleaning",
        len(v),
        len(f),
    )
    return out


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    manifest = {}
    for name, data, entry in cases():
        with open(os.path.join(OUT, name), "wb") as fh:
            fh.write(data)
        manifest[name] = entry
    with open(os.path.join(OUT, "manifest.json"), "w") as fh:
        json.dump(manifest, fh, indent=1, sort_keys=True)
        fh.write("\n")
    print(f"wrote {len(manifest)} cases and manifest.json to {os.path.relpath(OUT, REPO)}")


if __name__ == "__main__":
    main()
