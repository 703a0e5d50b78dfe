"""Reading, validating, cleaning and normalising triangle meshes.

The core works on plain arrays; files are read by graspkit's own checking readers
(`graspkit.readers`). A `Mesh` is always in the paper's normalised frame: centroid at the origin
and the farthest vertex at distance 1 (Sec. V), with the transform kept for reporting.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from graspkit import readers
from graspkit.errors import GraspkitError
from graspkit.kernels import kernel

SUPPORTED_SUFFIXES = (".off", ".ply", ".obj", ".stl")


@dataclass(frozen=True)
class Mesh:
    """A cleaned, outward-oriented triangle mesh in normalised coordinates."""

    vertices: np.ndarray  # (V, 3) float64, normalised
    faces: np.ndarray  # (F, 3) int64, outward (counter-clockwise seen from outside)
    closed: bool
    centroid: np.ndarray  # (3,) input-frame point mapped to the origin
    scale: float  # input units per normalised unit
    notes: tuple[str, ...] = field(default=())
    source_faces: np.ndarray | None = None  # (F,) index of each face in the input file

    @property
    def midpoints(self) -> np.ndarray:
        """Face centroids, the candidate contact points."""
        return self.vertices[self.faces].mean(axis=1)

    @property
    def inward_normals(self) -> np.ndarray:
        """Unit face normals pointing into the object."""
        return -face_normals(self.vertices, self.faces)

    @property
    def center_of_mass(self) -> np.ndarray:
        """Volume centroid when closed, area-weighted surface centroid otherwise."""
        return center_of_mass(self.vertices, self.faces, self.closed)

    def to_input(self, points: np.ndarray) -> np.ndarray:
        """Map normalised points back to the input file's coordinates."""
        return np.asarray(points) * self.scale + self.centroid


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals by the right-hand rule; zero-area faces get a zero vector."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume about the origin; positive for a closed outward-oriented mesh."""
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct rows of a 2D array in lexicographic order, each one's first index, and the inverse.

    Like np.unique(a, axis=0, return_index=True, return_inverse=True) but several times faster
    (one stable lexsort instead of a structured-dtype sort); -0.0 and 0.0 count as equal.
    """
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return s[new], order[new], inverse


def directed_edges(faces: np.ndarray) -> np.ndarray:
    """The three directed edges of every face, (3F, 2): face i owns rows 3i .. 3i + 2."""
    return faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def edge_ids(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edge id of each directed edge (as `directed_edges`) and each edge's face count."""
    _, _, inverse = unique_rows(np.sort(directed_edges(faces), axis=1))
    return inverse, np.bincount(inverse)


def is_closed(faces: np.ndarray, edges: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """True when every undirected edge is shared by exactly two faces (`edges`: `edge_ids(faces)`)."""
    if not len(faces):
        return False
    _, uses = edges or edge_ids(faces)
    return bool(np.all(uses == 2))


def center_of_mass(vertices: np.ndarray, faces: np.ndarray, closed: bool) -> np.ndarray:
    """Centre of mass z of Sec. III-B: solid centroid if closed, else surface centroid."""
    tri = vertices[faces]
    if closed:
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        if abs(vol.sum()) > 1e-12:
            return (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()
    area = face_areas(vertices, faces)
    return (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()


def read_arrays(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read (vertices, faces) with graspkit's own checking readers; raise GraspkitError on bad input.

    `graspkit.readers` checks every count, record, arity and index against the file, so a damaged
    or hostile file gives one error line instead of a crash, a hang, a huge allocation or a
    partial mesh. Vertices are float64 in file order; polygons are fan-triangulated.
    """
    src = str(path)
    vertices, faces = readers.read_mesh(src)
    if len(faces) == 0:
        if len(vertices) == 0:
            suffix = os.path.splitext(src)[1]
            raise GraspkitError(src, f"has no triangles (empty or not a valid {suffix[1:].upper()} mesh)")
        raise GraspkitError(src, "has no triangles")
    return vertices, faces


def clean_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Merge duplicate vertices, drop zero-area and duplicate faces and unreferenced vertices.

    Returns the cleaned arrays and a list of human-readable notes of what was changed.
    """
    vertices, faces, _, notes = clean_indexed(vertices, faces)
    return vertices, faces, notes


def clean_indexed(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """`clean_arrays`, also returning each kept face's index in the input."""
    notes: list[str] = []
    uniq, _, inverse = unique_rows(vertices)
    if len(uniq) < len(vertices):
        notes.append(f"merged {len(vertices) - len(uniq)} duplicate vertices")
    faces = inverse[faces]
    extent = float(np.ptp(uniq, axis=0).max()) if len(uniq) else 0.0
    area = face_areas(uniq, faces)
    keep = area > 1e-14 * max(extent, 1e-300) ** 2
    if not keep.all():
        notes.append(f"dropped {int((~keep).sum())} degenerate (zero-area) faces")
    source = np.flatnonzero(keep)
    faces = faces[keep]
    _, first, _ = unique_rows(np.sort(faces, axis=1))
    if len(first) < len(faces):
        notes.append(f"dropped {len(faces) - len(first)} duplicate faces")
    first = np.sort(first)
    faces, source = faces[first], source[first]
    used = np.unique(faces)
    remap = np.full(len(uniq), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return uniq[used], remap[faces], source, notes


@kernel("Tuple((int8[::1], boolean))(int64[::1], int64[::1], int8[::1])")
def _orientation_flips(indptr: np.ndarray, neighbours: np.ndarray, opposed: np.ndarray) -> tuple[np.ndarray, bool]:
    """Breadth-first 2-colouring of the face graph: flip[g] = flip[f] xor opposed[f -> g].

    Each connected component keeps its lowest-index face as read. False when the constraints
    conflict (a non-orientable surface such as a Moebius strip). A numba kernel (`graspkit.kernels`).
    """
    n = len(indptr) - 1
    flip = np.full(n, -1, dtype=np.int8)
    queue = np.empty(n, dtype=np.int64)
    ok = True
    for seed in range(n):
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        head, tail = 0, 1
        queue[0] = seed
        while head < tail:
            f = queue[head]
            head += 1
            for e in range(indptr[f], indptr[f + 1]):
                g = neighbours[e]
                want = flip[f] ^ opposed[e]
                if flip[g] < 0:
                    flip[g] = want
                    queue[tail] = g
                    tail += 1
                elif flip[g] != want:
                    ok = False
    return flip, ok


def consistent_orientation(
    faces: np.ndarray, edges: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, bool]:
    """Faces re-wound so that the two faces of every manifold edge traverse it in opposite
    directions, and whether that is possible. Edges of more than two faces are ignored.
    `edges` is `edge_ids(faces)` if already known (re-winding does not change it)."""
    directed = directed_edges(faces)
    ids, uses = edges or edge_ids(faces)
    half = np.flatnonzero(uses[ids] == 2)
    half = half[np.argsort(ids[half], kind="stable")].reshape(-1, 2)  # the two uses of each edge
    forward = directed[:, 0] < directed[:, 1]
    same = (forward[half[:, 0]] == forward[half[:, 1]]).astype(np.int8)  # same direction: one flips
    src = np.concatenate([half[:, 0], half[:, 1]]) // 3
    dst = np.concatenate([half[:, 1], half[:, 0]]) // 3
    order = np.argsort(src, kind="stable")
    indptr = np.zeros(len(faces) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum(np.bincount(src, minlength=len(faces)))
    flip, ok = _orientation_flips(indptr, dst[order].astype(np.int64), np.concatenate([same, same])[order])
    if not ok:
        return faces, False
    out = faces.copy()
    out[flip == 1] = out[flip == 1][:, [0, 2, 1]]
    return out, True


def orient_outward(
    vertices: np.ndarray, faces: np.ndarray, closed: bool, edges: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, list[str]]:
    """Orient faces consistently and outward by the sign of the enclosed volume.

    For an open mesh the volume is taken about the vertex centroid, a heuristic that holds for
    scans with holes; the note says so.
    """
    notes: list[str] = []
    oriented, ok = consistent_orientation(faces, edges)
    if ok:
        flips = int(np.any(oriented != faces, axis=1).sum())
        if flips:
            notes.append(f"re-oriented {flips} faces for consistency")
        faces = oriented
    else:
        notes.append("faces cannot be oriented consistently (non-orientable surface); kept as read")
    if signed_volume(vertices - vertices.mean(axis=0), faces) < 0:
        faces = faces[:, [0, 2, 1]]
        notes.append("flipped all faces to point outward")
    if not closed:
        notes.append("mesh is open: outward side chosen by signed volume about the centroid")
    return faces, notes


def normalise(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid (vertex mean) to the origin, farthest vertex to distance 1."""
    centroid = vertices.mean(axis=0)
    shifted = vertices - centroid
    scale = float(np.linalg.norm(shifted, axis=1).max())
    if not scale > 0:
        raise ValueError("mesh has zero extent")
    return shifted / scale, centroid, scale


def prepare(vertices: np.ndarray, faces: np.ndarray, source: str = "<arrays>") -> Mesh:
    """Clean, orient and normalise raw arrays into a Mesh.

    Coordinates far from 1 in magnitude (beyond 1e100 or below 1e-100) are first scaled by a
    power of two, which is exact, so that areas and volumes neither overflow nor underflow; the
    factor goes into the reported scale and centroid.
    """
    v = np.asarray(vertices, float)
    if not np.isfinite(v).all():
        raise GraspkitError(source, "has non-finite (NaN or infinite) vertex coordinates")
    peak = float(np.abs(v).max()) if v.size else 0.0
    shift = -int(np.frexp(peak)[1]) if peak > 1e100 or 0 < peak < 1e-100 else 0
    vertices, faces, kept, notes = clean_indexed(np.ldexp(v, shift), np.asarray(faces, np.int64))
    if len(faces) == 0:
        raise GraspkitError(source, "has no triangles with non-zero area")
    edges = edge_ids(faces)
    closed = is_closed(faces, edges)
    faces, orient_notes = orient_outward(vertices, faces, closed, edges)
    normalised, centroid, scale = normalise(vertices)
    centroid, scale = np.ldexp(centroid, -shift), float(np.ldexp(scale, -shift))
    return Mesh(normalised, faces, closed, centroid, scale, tuple(notes + orient_notes), kept)


def load(path: str | os.PathLike) -> Mesh:
    """Read, validate, clean, orient and normalise a mesh file."""
    vertices, faces = read_arrays(path)
    return prepare(vertices, faces, str(path))
