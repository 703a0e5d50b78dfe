"""Reading, validating, cleaning and normalising triangle meshes.

The core works on plain arrays; Open3D is used only to read files and for its fast cleaning
primitives. A `Mesh` is always in the paper's normalised frame: centroid at the origin and the
farthest vertex at distance 1 (Sec. V), with the transform kept for reporting.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from graspkit.errors import GraspkitError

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


def is_closed(faces: np.ndarray) -> bool:
    """True when every undirected edge is shared by exactly two faces."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool(len(counts) and np.all(counts == 2))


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
    """Read (vertices, faces) with Open3D and validate them; raise GraspkitError on bad input."""
    import open3d as o3d

    src = str(path)
    if not os.path.exists(src):
        raise GraspkitError(src, "no such file")
    if os.path.isdir(src):
        raise GraspkitError(src, "is a directory, not a mesh file")
    suffix = os.path.splitext(src)[1].lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise GraspkitError(src, f"unsupported format {suffix or '(none)'}; use one of {', '.join(SUPPORTED_SUFFIXES)}")
    if os.path.getsize(src) == 0:
        raise GraspkitError(src, "file is empty")
    try:
        with open(src, "rb"):
            pass
    except OSError as exc:
        raise GraspkitError(src, f"cannot be read ({exc.strerror})") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    with _quiet_stderr():  # Open3D's readers print their own complaints; we report one line
        mesh = o3d.io.read_triangle_mesh(src, enable_post_processing=False, print_progress=False)
    vertices = np.asarray(mesh.vertices, dtype=np.float64).copy()
    faces = np.asarray(mesh.triangles, dtype=np.int64).copy()
    if len(faces) == 0:
        if _mentions_non_finite(src):
            raise GraspkitError(src, "coordinates contain NaN or infinite values")
        if len(vertices) == 0:
            raise GraspkitError(src, f"has no triangles (empty or not a valid {suffix[1:].upper()} mesh)")
        raise GraspkitError(src, "has no triangles")
    if not np.all(np.isfinite(vertices)):
        raise GraspkitError(src, "coordinates contain NaN or infinite values")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise GraspkitError(
            src, f"face indices out of range (valid 0..{len(vertices) - 1}, found {faces.min()}..{faces.max()})"
        )
    return vertices, faces


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C-level stderr (file descriptor 2) for the duration of the block."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _mentions_non_finite(path: str) -> bool:
    """Open3D silently drops text meshes with NaN; look for such tokens to name the problem."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 22).decode("latin-1").lower()
    except OSError:
        return False
    return re.search(r"(?<![a-z])(nan|[+-]?inf(inity)?)(?![a-z])", head) is not None


def clean_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Merge duplicate vertices, drop zero-area and duplicate faces and unreferenced vertices.

    Returns the cleaned arrays and a list of human-readable notes of what was changed.
    """
    vertices, faces, _, notes = clean_indexed(vertices, faces)
    return vertices, faces, notes


def clean_indexed(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """`clean_arrays`, also returning each kept face's index in the input."""
    notes: list[str] = []
    uniq, inverse = np.unique(vertices, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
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
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    if len(first) < len(faces):
        notes.append(f"dropped {len(faces) - len(first)} duplicate faces")
    first = np.sort(first)
    faces, source = faces[first], source[first]
    used = np.unique(faces)
    remap = np.full(len(uniq), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return uniq[used], remap[faces], source, notes


def orient_outward(vertices: np.ndarray, faces: np.ndarray, closed: bool) -> tuple[np.ndarray, list[str]]:
    """Orient faces consistently (Open3D) and outward by the sign of the enclosed volume.

    For an open mesh the volume is taken about the vertex centroid, a heuristic that holds for
    scans with holes; the note says so.
    """
    import open3d as o3d

    notes: list[str] = []
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces.astype(np.int32))
    )
    if mesh.orient_triangles():
        oriented = np.asarray(mesh.triangles, dtype=np.int64)
        flips = int(np.any(oriented != faces, axis=1).sum())
        if flips:
            notes.append(f"re-oriented {flips} faces for consistency")
        faces = oriented
    else:
        notes.append("faces cannot be oriented consistently (non-orientable or non-manifold); kept as read")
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
    """Clean, orient and normalise raw arrays into a Mesh."""
    vertices, faces, kept, notes = clean_indexed(np.asarray(vertices, float), np.asarray(faces, np.int64))
    if len(faces) == 0:
        raise GraspkitError(source, "has no triangles with non-zero area")
    closed = is_closed(faces)
    faces, orient_notes = orient_outward(vertices, faces, closed)
    normalised, centroid, scale = normalise(vertices)
    return Mesh(normalised, faces, closed, centroid, scale, tuple(notes + orient_notes), kept)


def load(path: str | os.PathLike) -> Mesh:
    """Read, validate, clean, orient and normalise a mesh file."""
    vertices, faces = read_arrays(path)
    return prepare(vertices, faces, str(path))
