"""Reading, validating, cleaning and normalising triangle meshes.

The core works on plain arrays; files are read by graspkit's own checking readers
(`graspkit.readers`). A `Mesh` is always in the paper's normalised frame: centroid at the origin
and the farthest vertex at distance 1 (Sec. V), with the transform kept for reporting.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit import readers
from graspkit.arrays import unique_rows
from graspkit.errors import GraspkitError

SUPPORTED_SUFFIXES = (".off", ".ply", ".obj", ".stl")


@dataclass(frozen=True)
class Mesh:
    """A cleaned, outward-oriented triangle mesh in normalised coordinates.

    Built directly, every field is checked (`check_arrays` for the arrays): bad ones raise a
    GraspkitError naming the field, instead of a SciPy or arithmetic error deep inside a run.
    """

    vertices: np.ndarray  # (V, 3) float64, normalised
    faces: np.ndarray  # (F, 3) int64, outward (counter-clockwise seen from outside)
    closed: bool
    centroid: np.ndarray  # (3,) input-frame point mapped to the origin
    scale: float  # input units per normalised unit
    notes: tuple[str, ...] = field(default=())
    source_faces: np.ndarray | None = None  # (F,) index of each face in the input file
    #: the centre of mass when `center_of_mass(vertices, faces, closed)` is not it: closed components
    #: that intersect (`union_center_of_mass`); None otherwise
    center: np.ndarray | None = None

    def __post_init__(self) -> None:
        what = "graspkit.Mesh"
        vertices, faces = check_arrays(self.vertices, self.faces, what)
        if not isinstance(self.closed, bool | np.bool_):
            raise GraspkitError(what, f"closed must be a bool, got {type(self.closed).__name__}")
        centroid = _numeric(self.centroid, what, "centroid")
        if centroid.shape != (3,) or not np.isfinite(centroid).all():
            raise GraspkitError(what, f"centroid must be 3 finite numbers, got shape {centroid.shape}")
        if isinstance(self.scale, bool) or not isinstance(self.scale, numbers.Real):
            raise GraspkitError(what, f"scale must be a real number, got {type(self.scale).__name__}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise GraspkitError(what, f"scale must be positive and finite, got {self.scale!r}")
        if isinstance(self.notes, str) or not all(isinstance(n, str) for n in self.notes):
            raise GraspkitError(what, "notes must be a sequence of strings")
        source = self.source_faces
        if source is not None:
            source = np.asarray(source)
            if source.shape != (len(faces),) or (source.size and source.dtype.kind not in "iu"):
                raise GraspkitError(what, f"source_faces must be {len(faces)} integers, one per face")
            source = source.astype(np.int64, copy=False)
        center = self.center
        if center is not None:
            center = _numeric(center, what, "center")
            if center.shape != (3,) or not np.isfinite(center).all():
                raise GraspkitError(what, f"center must be None or 3 finite numbers, got shape {center.shape}")
        for name, value in (("vertices", vertices), ("faces", faces), ("closed", bool(self.closed)),
                            ("centroid", centroid), ("scale", float(self.scale)), ("notes", tuple(self.notes)),
                            ("source_faces", source), ("center", center)):  # fmt: skip
            object.__setattr__(self, name, value)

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
        """Volume centroid when closed (of the solid union when closed components intersect),
        area-weighted surface centroid otherwise."""
        if self.center is not None:
            return self.center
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


def directed_edges(faces: np.ndarray) -> np.ndarray:
    """The three directed edges of every face, (3F, 2): face i owns rows 3i .. 3i + 2."""
    return faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def edge_ids(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edge id of each directed edge (as `directed_edges`) and each edge's face count.

    Ids follow the lexicographic order of (lower, higher) vertex, found as one integer key per
    edge (lower * V + higher), which sorts faster than rows.
    """
    if not len(faces):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ends = np.sort(directed_edges(faces), axis=1).astype(np.int64)
    _, inverse = np.unique(ends[:, 0] * (int(ends.max()) + 1) + ends[:, 1], return_inverse=True)
    inverse = inverse.reshape(-1)
    return inverse, np.bincount(inverse)


def is_closed(faces: np.ndarray, edges: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """True when every undirected edge is shared by exactly two faces (`edges`: `edge_ids(faces)`)."""
    if not len(faces):
        return False
    _, uses = edges or edge_ids(faces)
    return bool(np.all(uses == 2))


def center_of_mass(vertices: np.ndarray, faces: np.ndarray, closed: bool) -> np.ndarray:
    """Centre of mass z of Sec. III-B: solid centroid if closed, else surface centroid.

    Computed about the bounding-box centre (float64), so that coordinates far from the origin do
    not cancel in the tetrahedra of the divergence theorem; a closed mesh whose volume is
    negligible against its extent (a flat, doubly covered sheet) falls back to the surface centroid.
    """
    ref = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0)) if len(vertices) else np.zeros(3)
    tri = vertices[faces] - ref
    if closed:
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        extent = float(np.ptp(tri.reshape(-1, 3), axis=0).max()) if len(tri) else 0.0
        if abs(vol.sum()) > 1e-12 * extent**3:
            return ref + (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return ref + (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()


#: grid points for the volume that intersecting closed components share (`union_center_of_mass`)
UNION_GRID_POINTS = 1 << 17


def union_center_of_mass(
    vertices: np.ndarray, faces: np.ndarray, nest: Nesting, pairs: list[tuple[int, int]] | None = None
) -> np.ndarray | None:
    """The solid centroid of the union of a closed mesh's components where some of them intersect
    (`intersecting_pairs`, or `pairs` when given: they), None where none do.

    The divergence theorem over all faces integrates the winding number w(x): a region inside two
    intersecting shells counts twice. The excess, w - [w > 0], is integrated on a grid of
    UNION_GRID_POINTS cell centres over the box the intersecting pairs' bounding boxes share (ray
    parity per component, signed by its orientation: a cavity wall counts -1) and taken off the
    volume and the first moment. Exact where that volume is a union of grid cells; otherwise its
    error is the grid's, confined to the shared volume.
    """
    if nest.count < 2 or not nest.closed.all():
        return None
    pairs = intersecting_pairs(vertices, faces, nest) if pairs is None else pairs
    if not pairs:
        return None
    ref = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    tri = vertices[faces] - ref
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    moment = (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0)
    members = groups(nest.labels, nest.count)
    low, high = _boxes(vertices, faces, members)
    shared_low = np.min([np.maximum(low[c], low[k]) for c, k in pairs], axis=0)
    shared_high = np.max([np.minimum(high[c], high[k]) for c, k in pairs], axis=0)
    size = np.maximum(shared_high - shared_low, 0.0)
    if not np.all(size > 0):
        return None
    n = _grid_shape(size, UNION_GRID_POINTS)
    axes = [shared_low[a] + (np.arange(n[a]) + 0.5) * size[a] / n[a] for a in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    winding = np.zeros(len(points), dtype=np.int64)
    for c in range(nest.count):
        if np.any(high[c] < shared_low) or np.any(low[c] > shared_high):
            continue
        used, local = np.unique(faces[members[c]], return_inverse=True)
        sign = 1 if vol[members[c]].sum() > 0 else -1
        winding += sign * inside_closed(vertices[used], local.reshape(-1, 3), points)
    excess = winding - (winding > 0)
    cell = float(np.prod(size / n))
    volume = float(vol.sum() - excess.sum() * cell)
    if volume <= 1e-12 * float(np.ptp(tri.reshape(-1, 3), axis=0).max()) ** 3:
        return None
    moment = moment - (excess[:, None] * (points - ref)).sum(axis=0) * cell
    return ref + moment / volume


def _boxes(vertices: np.ndarray, faces: np.ndarray, members: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box (low, high), each (len(members), 3), of each group of faces."""
    low = np.array([vertices[faces[m]].reshape(-1, 3).min(axis=0) for m in members])
    high = np.array([vertices[faces[m]].reshape(-1, 3).max(axis=0) for m in members])
    return low, high


def _grid_shape(size: np.ndarray, points: int) -> np.ndarray:
    """Cells per axis of a grid of about `points` cubic-ish cells over a box of `size` (> 0): an
    axis thinner than half a cell gets one cell and the others share the whole budget, so a thin
    box keeps to about `points` cells instead of spreading them over its two wide axes."""
    n = np.ones(3, dtype=int)
    free = [0, 1, 2]
    while free:
        h = float(np.prod(size[free]) / points) ** (1.0 / len(free))
        thin = [a for a in free if np.round(size[a] / h) < 1]
        if not thin:
            n[free] = np.round(size[free] / h).astype(int)
            break
        free = [a for a in free if a not in thin]
    return n


def intersecting_pairs(vertices: np.ndarray, faces: np.ndarray, nest: Nesting) -> list[tuple[int, int]]:
    """The (c, k) pairs, c < k, of closed components whose solids intersect: `nest.overlaps`, and
    the pairs whose surfaces cross though no face midpoint of either lies inside the other (coarse
    triangles: two 12-triangle boxes crossing like a plus sign), found by casting each edge of one
    along itself at the other. Pairs where one wholly holds the other (a cavity) are not crossings."""
    pairs = {(min(p), max(p)) for p in nest.overlaps if nest.closed[p[0]] and nest.closed[p[1]]}
    shut = np.flatnonzero(nest.closed)
    if len(shut) < 2:
        return sorted(pairs)
    members = groups(nest.labels, nest.count)
    low, high = _boxes(vertices, faces, [members[c] for c in shut])
    rows = max(1, (1 << 20) // len(shut))  # bounding-box tests a chunk: about 25 MB of floats
    aimed: dict[int, list[int]] = {}  # target component: the components whose edges are cast at it
    for start in range(0, len(shut), rows):
        part = slice(start, start + rows)
        # bounding boxes that share a volume, not only a plane
        meets = np.all(np.minimum(high[part, None], high[None]) > np.maximum(low[part, None], low[None]), axis=2)
        for i, j in np.argwhere(meets):
            c, k = int(shut[start + i]), int(shut[j])
            if c >= k or (c, k) in pairs or k in nest.enclosers[c] or c in nest.enclosers[k]:
                continue
            aimed.setdefault(k, []).append(c)
            aimed.setdefault(c, []).append(k)
    if aimed:
        pairs |= _crossings(vertices, faces, members, aimed)
    return sorted(pairs)


def _crossings(
    vertices: np.ndarray, faces: np.ndarray, members: list[np.ndarray], aimed: dict[int, list[int]]
) -> set[tuple[int, int]]:
    """The (c, k) pairs, c < k, where an edge of c passes through a triangle of k or one of k through
    one of c, strictly between its ends (touching at an end does not count): the edges of every
    component in `aimed[k]` cast from both ends at component k, one scene and one cast per k."""
    from graspkit._open3d import import_open3d

    o3d = import_open3d()
    edges: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    found: set[tuple[int, int]] = set()
    for k, sources in aimed.items():
        for c in sources:
            if c not in edges:
                f = faces[members[c]]
                e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
                key = np.unique(e[:, 0] * np.int64(len(vertices)) + e[:, 1])
                e = np.stack([key // len(vertices), key % len(vertices)], axis=1)
                a, b = vertices[e[:, 0]], vertices[e[:, 1]]
                length = np.linalg.norm(b - a, axis=1)
                d = (b - a) / length[:, None]
                edges[c] = (np.vstack([np.hstack([a, d]), np.hstack([b, -d])]), np.concatenate([length, length]))
        used, local = np.unique(faces[members[k]], return_inverse=True)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(np.ascontiguousarray(vertices[used], np.float32),
                            np.ascontiguousarray(local.reshape(-1, 3), np.uint32))  # fmt: skip
        rays = np.vstack([edges[c][0] for c in sources]).astype(np.float32)
        span = np.concatenate([edges[c][1] for c in sources])
        owner = np.repeat(sources, [len(edges[c][1]) for c in sources])
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        for c in np.unique(owner[(t > 1e-6 * span) & (t < (1.0 - 1e-6) * span)]):
            found.add((min(int(c), k), max(int(c), k)))
    return found


def _numeric(a: Any, source: str, what: str) -> np.ndarray:
    """`a` as a float64 array; GraspkitError unless it holds real numbers (no strings, bools, objects)."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as exc:
        raise GraspkitError(source, f"{what} must be a numeric array: {exc}") from None
    if arr.size and arr.dtype.kind not in "fiu":
        raise GraspkitError(source, f"{what} must hold real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def check_arrays(vertices: Any, faces: Any, source: str = "<arrays>") -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64, faces (F, 3) int64) of an in-memory mesh, or a GraspkitError
    naming `source` and the problem: wrong dtype (strings, bools, objects), shape, non-finite
    coordinates, no faces, or face indices outside the vertices."""
    v = _numeric(vertices, source, "vertices")
    if v.ndim != 2 or v.shape[1] != 3:
        raise GraspkitError(source, f"vertices must be a (V, 3) array, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise GraspkitError(source, "has non-finite (NaN or infinite) vertex coordinates")
    try:
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise GraspkitError(source, f"faces must be an integer array: {exc}") from None
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and f.dtype.kind not in "iu"):
        raise GraspkitError(source, f"faces must be a (F, 3) integer array, got shape {f.shape} {f.dtype}")
    if not len(f):
        raise GraspkitError(source, "has no triangles")
    if f.min() < 0 or f.max() >= len(v):
        raise GraspkitError(source, f"face indices must lie in 0..{len(v) - 1}, found {int(f.min())}..{int(f.max())}")
    return v, f.astype(np.int64, copy=False)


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


def _orientation_flips(n: int, f: np.ndarray, g: np.ndarray, same: np.ndarray) -> tuple[np.ndarray, bool]:
    """Which of n faces to flip so that flip[g] = flip[f] xor same for every pair (f, g), each
    connected component keeping its lowest-index face as read; False when the constraints conflict
    (a non-orientable surface such as a Moebius strip).

    Components of the double cover, whose node f + n s is face f flipped (s = 1) or not: a pair
    joins (f, s) to (g, s xor same). The constraints conflict where a face meets its own flip;
    otherwise face f is flipped when (f, 0) is not joined to (c, 0), c its component's lowest face.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    a = np.concatenate([f, f + n])
    b = np.concatenate([g + n * same, g + n * (1 - same)])
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(2 * n, 2 * n))
    _, label = connected_components(graph, directed=False)
    if np.any(label[:n] == label[n:]):
        return np.zeros(n, dtype=bool), False
    component = np.minimum(label[:n], label[n:])  # the same for both halves of a component
    _, lowest = np.unique(component, return_index=True)  # each component's lowest face
    seed = np.empty(2 * n, dtype=np.int64)
    seed[component[lowest]] = lowest
    return label[:n] != label[seed[component]], True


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
    same = (forward[half[:, 0]] == forward[half[:, 1]]).astype(np.int64)  # same direction: one flips
    flip, ok = _orientation_flips(len(faces), half[:, 0] // 3, half[:, 1] // 3, same)
    if not ok:
        return faces, False
    out = faces.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out, True


#: directions of the parity rays of `inside_closed` (fixed, so every run decides alike; generic, so
#: that rays along the axes and lattice directions of modelled shapes do not graze their edges)
PARITY_RAYS = np.array(
    [
        [-0.647418, -0.724653, -0.236068],
        [-0.010585, 0.849263, 0.527864],
        [0.483352, -0.514605, -0.708204],
        [-0.995634, 0.074888, 0.055728],
        [0.450235, 0.354183, 0.819660],
    ]
)


def edge_components(faces: np.ndarray, edges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(F,) component of each face: faces joined through edges shared by exactly two faces.

    Components are numbered 0, 1, ... in the order of their lowest face index.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    ids, uses = edges or edge_ids(faces)
    half = np.flatnonzero(uses[ids] == 2)
    pairs = half[np.argsort(ids[half], kind="stable")].reshape(-1, 2) // 3
    n = len(faces)
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[labels]


def closed_components(labels: np.ndarray, edges: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(C,) True for a component every edge of which is shared by exactly two faces."""
    ids, uses = edges
    bad_face = np.zeros(len(labels), dtype=bool)
    np.logical_or.at(bad_face, np.arange(len(ids)) // 3, uses[ids] != 2)
    count = int(labels.max()) + 1 if len(labels) else 0
    return np.bincount(labels, weights=bad_face, minlength=count) == 0


def inside_closed(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(P,) True for the points inside the closed surface (vertices, faces), by ray parity.

    Each point casts the five `PARITY_RAYS` (Open3D's raycasting scene counts every crossing); a
    point is inside when most rays cross the surface an odd number of times, so one ray that
    grazes an edge or a vertex (and miscounts) does not change the verdict. Winding is ignored.
    """
    if not len(points):
        return np.zeros(0, dtype=bool)
    from graspkit._open3d import import_open3d

    o3d = import_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32))
    k = len(PARITY_RAYS)
    rays = np.empty((len(points), k, 6), dtype=np.float32)
    rays[:, :, :3] = points[:, None, :]
    rays[:, :, 3:] = PARITY_RAYS[None]
    counts = scene.count_intersections(o3d.core.Tensor(rays.reshape(-1, 6))).numpy().reshape(-1, k)
    return (counts % 2).sum(axis=1) > k // 2


@dataclass(frozen=True)
class Nesting:
    """How the components of a mesh lie in each other (`nesting`).

    `labels` (F,): each face's component; `closed` (C,): which components are closed;
    `covered` (F,): faces whose midpoint lies inside a closed component other than their own
    (inside material or a sealed cavity: no fingertip reaches them from outside);
    `enclosers[c]`: the closed components that hold every face midpoint of component c;
    `overlaps`: (c, k) pairs where component c lies partly, not wholly, inside closed component k.
    """

    labels: np.ndarray
    closed: np.ndarray
    covered: np.ndarray
    enclosers: tuple[tuple[int, ...], ...]
    overlaps: tuple[tuple[int, int], ...] = ()

    @property
    def count(self) -> int:
        return len(self.closed)

    def depth(self, c: int) -> int:
        """How many closed components enclose component c (even: it bounds material from
        outside; odd: it is the wall of a cavity)."""
        return len(self.enclosers[c])


def groups(labels: np.ndarray, count: int) -> list[np.ndarray]:
    """The face indices of each of `count` components, ascending, from per-face `labels`."""
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.cumsum(np.bincount(labels, minlength=count))[:-1])


def nesting(vertices: np.ndarray, faces: np.ndarray, edges: tuple[np.ndarray, np.ndarray] | None = None) -> Nesting:
    """The components of a mesh and which face midpoints lie inside which closed component.

    A face is tested against a closed component only when its midpoint is in that component's
    bounding box, and only meshes with two or more components, one of them closed, cast rays.
    """
    edges = edges or edge_ids(faces)
    labels = edge_components(faces, edges)
    closed = closed_components(labels, edges)
    count = len(closed)
    covered = np.zeros(len(faces), dtype=bool)
    holds: dict[int, set[int]] = {c: set() for c in range(count)}
    partly: set[tuple[int, int]] = set()
    if count > 1 and closed.any():
        corners = vertices[faces]
        mid = corners.mean(axis=1)
        members = groups(labels, count)
        starts = np.cumsum([0] + [len(g) for g in members[:-1]])
        order = np.concatenate(members)
        low = np.minimum.reduceat(corners.min(axis=1)[order], starts)
        high = np.maximum.reduceat(corners.max(axis=1)[order], starts)
        shut = np.flatnonzero(closed)
        rows = max(1, (1 << 22) // count)  # bounding-box tests a chunk: about 12 MB of booleans
        for chunk in np.array_split(shut, max(1, -(-len(shut) // rows))):
            meets = np.all((low[None] <= high[chunk, None]) & (high[None] >= low[chunk, None]), axis=2)
            for k, row in zip(chunk, meets, strict=True):
                row[k] = False
                if not row.any():
                    continue
                near = np.concatenate([members[c] for c in np.flatnonzero(row)])
                cand = near[np.all((mid[near] >= low[k]) & (mid[near] <= high[k]), axis=1)]
                if len(cand):
                    _inside_component(vertices, faces, members, labels, k, cand, mid, covered, holds, partly)
    enclosers = tuple(tuple(sorted(holds[c])) for c in range(count))
    return Nesting(labels, closed, covered, enclosers, tuple(sorted(partly)))


def _inside_component(
    vertices: np.ndarray,
    faces: np.ndarray,
    members: list[np.ndarray],
    labels: np.ndarray,
    k: int,
    cand: np.ndarray,
    mid: np.ndarray,
    covered: np.ndarray,
    holds: dict[int, set[int]],
    partly: set[tuple[int, int]],
) -> None:
    """`nesting`'s step for closed component k: mark the candidate faces inside it, and record
    which components it holds wholly (`holds`) or partly (`partly`)."""
    count = len(members)
    used, local = np.unique(faces[members[k]], return_inverse=True)
    inside = cand[inside_closed(vertices[used], local.reshape(-1, 3), mid[cand])]
    covered[inside] = True
    hits = np.bincount(labels[inside], minlength=count)
    for c in np.flatnonzero(hits):
        if hits[c] == len(members[c]):
            holds[int(c)].add(int(k))
        else:
            partly.add((int(c), int(k)))


def _vote(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray) -> float:
    """Area-weighted vote of faces whose normal points away from `centre`, in [-1, 1]."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length: twice the area
    area = np.linalg.norm(n, axis=1)
    away = np.sign(np.einsum("ij,ij->i", n, tri.mean(axis=1) - centre))
    return float((area * away).sum() / max(area.sum(), 1e-300))


def _listed(components: list[int], limit: int = 8) -> str:
    """'2, 5 and 7' (1-based), or the first `limit` and how many more."""
    names = [str(c + 1) for c in components[:limit]]
    if len(components) > limit:
        return ", ".join(names) + f" and {len(components) - limit} more"
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _orientation_notes(
    nest: Nesting, inverted: list[int], cavities: list[tuple[int, bool]], opened: list[int]
) -> list[str]:
    """`orient_outward`'s notes: flipped components, cavity walls, open components, overlaps."""
    count, notes = nest.count, []
    if inverted and count == 1:
        notes.append("flipped all faces to point outward")
    elif len(inverted) == 1:
        notes.append(f"component {inverted[0] + 1} of {count} had inverted winding: flipped")
    elif inverted:
        notes.append(f"components {_listed(inverted)} of {count} had inverted winding: flipped")
    for c, flip in cavities[:8]:
        around = _listed(list(nest.enclosers[c]))
        notes.append(f"component {c + 1} of {count} lies inside component {around}: the wall of a sealed cavity, "
                     f"oriented to face the cavity{' (flipped)' if flip else ''}")  # fmt: skip
    if len(cavities) > 8:
        notes.append(f"{len(cavities) - 8} more components are walls of sealed cavities, oriented to face them")
    if opened:
        rule = "outward side chosen by an area-weighted vote of the faces facing away from its centroid"
        which = "mesh is open" if count == 1 else f"{len(opened)} of {count} components are open"
        notes.append(f"{which}: {rule}")
    return notes


def _intersection_notes(
    pairs: list[tuple[int, int]], crossing: set[tuple[int, int]], union: bool, closed: bool
) -> list[str]:
    """One note per intersecting pair of closed components (up to 8), saying what the centre of mass
    is: their union's (`union`), the surface centroid (an open mesh), or a sum over the shells."""
    if union:
        mass = "the centre of mass is their union's, the volume they share estimated on a grid"
    elif not closed:
        mass = "the mesh is open, so the centre of mass is its surface centroid"
    else:
        mass = "the centre of mass counts the volume they share once per shell"
    notes = [f"components {c + 1} and {k + 1} intersect{' (their surfaces cross)' if (c, k) in crossing else ''}: {mass}"
             for c, k in pairs[:8]]  # fmt: skip
    if len(pairs) > 8:
        notes.append(f"{len(pairs) - 8} more pairs of components intersect")
    return notes


def orient_outward(
    vertices: np.ndarray,
    faces: np.ndarray,
    closed: bool,
    edges: tuple[np.ndarray, np.ndarray] | None = None,
    nest: Nesting | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Orient every connected component on its own: consistently, then outward.

    A closed component is outward when its own signed volume is positive, unless it lies inside
    an odd number of other closed components: then it is the wall of a sealed cavity, whose
    normals face the cavity (away from the material), so its signed volume is negative (the
    even-odd rule; a solid nested in a solid cannot be told from a cavity). An open component
    is outward when most of its area faces away from its own vertex centroid (area-weighted
    vote of sign(n . (midpoint - centroid))); a tie (a flat patch) is decided about the whole
    mesh's vertex centroid, else the component is kept as read. `closed` is kept for callers;
    each component's closedness is its own. `nest`: `nesting(vertices, faces, edges)` if known.
    """
    del closed
    notes: list[str] = []
    edges = edges or edge_ids(faces)
    nest = nest or nesting(vertices, faces, edges)
    labels, count = nest.labels, nest.count
    oriented, ok = consistent_orientation(faces, edges)
    members = groups(labels, count)
    if not ok:  # orient what can be; a non-orientable component is kept as read
        oriented = faces.copy()
        for c, rows in enumerate(members):
            part, part_ok = consistent_orientation(faces[rows])
            if part_ok:
                oriented[rows] = part
            else:
                what = "faces" if count == 1 else f"component {c + 1} of {count}:"
                notes.append(f"{what} cannot be oriented consistently (non-orientable surface); kept as read")
    flips = int(np.any(oriented != faces, axis=1).sum())
    if flips:
        notes.append(f"re-oriented {flips} faces for consistency")
    faces = oriented.copy()
    opened, inverted, cavities = [], [], []
    for c, rows in enumerate(members):
        part = faces[rows]
        if nest.closed[c]:
            tri = vertices[part]
            low, high = tri.min(axis=(0, 1)), tri.max(axis=(0, 1))
            tri = tri - 0.5 * (low + high)
            volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
            want = -1.0 if nest.depth(c) % 2 else 1.0
            flip = abs(volume) > 1e-12 * float((high - low).max()) ** 3 and volume * want < 0
            if nest.depth(c) % 2:
                cavities.append((c, flip))
        else:
            opened.append(c)
            vote = _vote(vertices, part, vertices[np.unique(part)].mean(axis=0))
            if abs(vote) < 1e-9:
                vote = _vote(vertices, part, vertices.mean(axis=0))
            flip = vote < -1e-9
        if flip:
            faces[rows] = part[:, [0, 2, 1]]
            if not nest.depth(c) % 2 or not nest.closed[c]:
                inverted.append(c)
    return faces, notes + _orientation_notes(nest, inverted, cavities, opened)


def normalise(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid (vertex mean) to the origin, farthest vertex to distance 1."""
    centroid = vertices.mean(axis=0)
    shifted = vertices - centroid
    scale = float(np.linalg.norm(shifted, axis=1).max())
    if not scale > 0:
        raise ValueError("mesh has zero extent")
    return shifted / scale, centroid, scale


def local_frame(vertices: np.ndarray, source: str = "<arrays>") -> tuple[np.ndarray, np.ndarray, int, int]:
    """(local, centre, e1, e2) with vertices = (local * 2**e2 + centre) * 2**e1 and |local| < 1.

    The power-of-two factors are exact, so no coordinate scale (2^-1000 .. 2^1000) overflows or
    underflows in areas and volumes; subtracting the bounding-box centre is exact for a mesh far
    from the origin (Sterbenz), so large offsets keep every bit of the shape. GraspkitError when
    every vertex is at one point.
    """
    peak = float(np.abs(vertices).max())
    e1 = int(np.frexp(peak)[1]) if peak > 0 else 0
    scaled = np.ldexp(vertices, -e1)
    centre = 0.5 * (scaled.min(axis=0) + scaled.max(axis=0))
    offset = scaled - centre
    span = float(np.abs(offset).max())
    if not span > 0:
        raise GraspkitError(source, "has zero extent: every vertex is at one point")
    e2 = int(np.frexp(span)[1])
    return np.ldexp(offset, -e2), centre, e1, e2


def _input_frame(
    centre: np.ndarray, mean: np.ndarray, radius: float, e1: int, e2: int, source: str
) -> tuple[np.ndarray, float]:
    """(centroid, scale) of `Mesh` in input units from the local frame; GraspkitError when the
    mesh's size is not a normal float (it could not be reported in input units)."""
    tiny, huge = float(np.finfo(np.float64).tiny), float(np.finfo(np.float64).max)
    try:
        scale = math.ldexp(radius, e1 + e2)
    except OverflowError:
        scale = math.inf
    if not scale <= huge:
        raise GraspkitError(source, f"coordinates span more than the largest float ({huge:.3g}): cannot be represented")
    if scale < tiny:
        raise GraspkitError(
            source,
            f"coordinates span only {scale:.3g}, below the smallest normal float ({tiny:.3g}): cannot be represented",
        )
    return np.ldexp(centre + np.ldexp(mean, e2), e1), scale


def exterior_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) True for the faces a fingertip can reach from outside: those whose midpoint lies
    inside no closed component other than their own (`nesting`). Excluded are the walls of sealed
    cavities (a shell inside a shell, anything inside them) and the parts of a closed component
    buried in another one. Faces of open components and of a single component are all exterior."""
    return ~nesting(vertices, faces).covered


def prepare(vertices: Any, faces: Any, source: str = "<arrays>") -> Mesh:
    """Check, clean, orient and normalise raw arrays into a Mesh.

    Works in `local_frame` (exact powers of two and the bounding-box centre), so the scale and
    offset of the coordinates cost no precision; components are oriented on their own
    (`orient_outward`) and faces no fingertip can reach from outside are noted
    (`exterior_faces`). GraspkitError on bad input.
    """
    v, f = check_arrays(vertices, faces, source)
    local, centre, e1, e2 = local_frame(v, source)
    local, f, kept, notes = clean_indexed(local, f)
    if len(f) == 0:
        raise GraspkitError(source, "has no triangles with non-zero area")
    normalised, mean, radius = normalise(local)
    edges = edge_ids(f)
    closed = is_closed(f, edges)
    nest = nesting(normalised, f, edges)
    f, orient_notes = orient_outward(normalised, f, closed, edges, nest)
    notes += orient_notes
    hidden = int(nest.covered.sum())
    if hidden:
        notes.append(
            f"excluded {hidden} of {len(f)} faces from the contact candidates: they lie inside another closed "
            "component (a sealed cavity or an overlap), where no fingertip reaches"
        )
    centroid, scale = _input_frame(centre, mean, radius, e1, e2, source)
    known = sorted({(min(p), max(p)) for p in nest.overlaps if nest.closed[p[0]] and nest.closed[p[1]]})
    pairs = intersecting_pairs(normalised, f, nest) if closed else known
    center = union_center_of_mass(normalised, f, nest, pairs) if pairs else None
    notes += _intersection_notes(pairs, set(pairs) - set(known), center is not None, closed)
    return Mesh(normalised, f, closed, centroid, scale, tuple(notes), kept, center)


def load(path: str | os.PathLike) -> Mesh:
    """Read, validate, clean, orient and normalise a mesh file."""
    vertices, faces = read_arrays(path)
    return prepare(vertices, faces, str(path))
