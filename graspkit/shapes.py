"""Meshes graspkit makes itself: analytic shapes for tests and the shipped example meshes."""

from __future__ import annotations

import numpy as np


def icosphere(subdivisions: int = 2, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A geodesic sphere: the icosahedron with each triangle split in four, `subdivisions` times."""
    t = (1.0 + 5**0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
             (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]  # fmt: skip
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]  # fmt: skip
    v = np.array(verts, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array(faces, dtype=np.int64)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)  # midpoints of edges (01, 12, 20) per face
        v = np.vstack([v, mid])
        a, b, c = f.T
        ab, bc, ca = m.T
        f = np.concatenate([np.stack(x, axis=1) for x in [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]])
    return v * radius, f


def box(size: tuple[float, float, float] = (1.0, 1.0, 1.0), divisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box centred at the origin, each side a `divisions` x `divisions` grid."""
    half = np.asarray(size, dtype=np.float64) / 2.0
    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    g = np.linspace(-1.0, 1.0, divisions + 1)
    u, w = np.meshgrid(g, g, indexing="ij")
    idx = np.arange((divisions + 1) ** 2).reshape(divisions + 1, divisions + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            a1, a2 = (axis + 1) % 3, (axis + 2) % 3
            p = np.zeros(((divisions + 1) ** 2, 3))
            p[:, axis] = sign
            p[:, a1], p[:, a2] = u.reshape(-1), w.reshape(-1)
            tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
            if sign < 0:
                tri = tri[:, [0, 2, 1]]
            faces.append(tri + sum(len(x) for x in verts))
            verts.append(p * half)
    v, f = np.vstack(verts), np.vstack(faces)
    uniq, inv = np.unique(np.round(v, 12), axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)[f]


def combine(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One (vertices, faces) mesh of several, each part's faces re-indexed into the joint vertices."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    return (
        np.vstack([np.asarray(v, dtype=np.float64) for v, _ in parts]),
        np.vstack([np.asarray(f, dtype=np.int64) + o for (_, f), o in zip(parts, offsets, strict=True)]),
    )


def inverted(part: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The same triangles with the opposite winding (normals flipped)."""
    v, f = part
    return v, np.asarray(f)[:, [0, 2, 1]]


def hollow_box(size: float = 2.0, wall: float = 0.3, divisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A closed cube of side `size` with a sealed cubic cavity, `wall` thick: two components, the
    outer shell wound outward and the cavity's wall wound to face the cavity (into its own inside)."""
    inner = size - 2.0 * wall
    if not 0 < inner < size:
        raise ValueError(f"wall {wall} does not fit a box of side {size}")
    return combine(box((size,) * 3, divisions), inverted(box((inner,) * 3, max(1, divisions - 1))))


def bean(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A closed, gently concave bean (a pinched ellipsoid), the example graspkit ships."""
    v, f = icosphere(subdivisions)
    x, y, z = v.T
    waist = 1.0 - 0.35 * np.exp(-((x / 0.35) ** 2)) * (y > 0)
    out = np.stack([1.6 * x, 0.9 * y * waist + 0.15 * x**2, 0.75 * z], axis=1)
    return out, f


def spherical_cap(angle: float = 35.0, subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """An open spherical cap: the faces of `icosphere(subdivisions)` whose centroid lies within
    `angle` degrees of +z (112 faces for the defaults). With a shallow cap every inward normal lies
    within `angle` of -z, so with friction mu < tan(90 - angle) no grasp on it is force-closed."""
    v, f = icosphere(subdivisions)
    c = v[f].mean(axis=1)
    keep = f[c[:, 2] > np.cos(np.radians(angle)) * np.linalg.norm(c, axis=1)]
    used, inv = np.unique(keep, return_inverse=True)
    return v[used], inv.reshape(keep.shape)


def write_off(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write an OFF file with full float precision."""
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(vertices)} {len(faces)} 0\n")
        np.savetxt(fh, vertices, fmt="%.17g")
        np.savetxt(fh, np.hstack([np.full((len(faces), 1), 3), faces]), fmt="%d")
