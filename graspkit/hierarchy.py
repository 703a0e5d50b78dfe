"""The coarsening hierarchy of Sec. IV-B: quadric decimation with a constant face ratio (Eq. 3).

With u coarsening steps and o faces wanted at the top, gamma = (o / |F_0|)^(1/u) and
|F_{l+1}| = gamma |F_l|. Every level stays in level 0's normalised frame, so its midpoints are the
normalised midpoints of Eq. (5) and the same centre of mass applies at every level.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from graspkit._open3d import import_open3d
from graspkit.mesh import Mesh, clean_arrays, face_normals
from graspkit.settings import DEFAULTS


@dataclass(frozen=True)
class Level:
    """One level's candidate contacts and their face adjacency."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    midpoints: np.ndarray  # (F, 3) candidate contact points
    normals: np.ndarray  # (F, 3) inward unit normals
    adjacency: sp.csr_matrix  # (F, F) faces sharing at least one vertex, no self loops

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def features(self) -> np.ndarray:
        """The 6D vectors (normalised midpoint, normal) of Eq. (5)."""
        return np.hstack([self.midpoints, self.normals])


@dataclass(frozen=True)
class Hierarchy:
    """Levels 0 (the input) .. L (the coarsest), the centre of mass and what was done."""

    levels: tuple[Level, ...]
    center: np.ndarray
    notes: tuple[str, ...] = field(default=())
    #: nearest[l]: (|F_{l+1}|, k) level-l faces nearest in 6D to each level-(l+1) face (Eq. 5), or ()
    nearest: tuple[np.ndarray, ...] = field(default=())

    @property
    def faces_per_level(self) -> list[int]:
        return [lv.n_faces for lv in self.levels]


def make_level(vertices: np.ndarray, faces: np.ndarray) -> Level:
    """Derive a level's contacts (midpoints, inward normals) and vertex-sharing adjacency."""
    n_faces = len(faces)
    incidence = sp.csr_matrix(
        (np.ones(3 * n_faces), (np.repeat(np.arange(n_faces), 3), faces.reshape(-1))),
        shape=(n_faces, len(vertices)),
    )
    adjacency = (incidence @ incidence.T).tocsr()
    adjacency.setdiag(0)
    adjacency.eliminate_zeros()
    adjacency.data[:] = 1
    adjacency.sort_indices()
    return Level(
        vertices=vertices,
        faces=faces,
        midpoints=vertices[faces].mean(axis=1),
        normals=-face_normals(vertices, faces),
        adjacency=adjacency,
    )


def level_sizes(n_faces: int, steps: int, top_faces: int) -> list[int]:
    """Target face counts |F_0| gamma^l of Eq. (3) for l = 0..steps."""
    if steps <= 0 or n_faces <= top_faces:
        return [n_faces]
    gamma = (top_faces / n_faces) ** (1.0 / steps)
    return [n_faces] + [max(1, round(n_faces * gamma**lv)) for lv in range(1, steps + 1)]


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D quadric edge-collapse decimation (Garland-Heckbert) to about `target` faces."""
    o3d = import_open3d()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces.astype(np.int32))
    )
    out = mesh.simplify_quadric_decimation(int(target))
    return np.asarray(out.vertices, dtype=np.float64), np.asarray(out.triangles, dtype=np.int64)


def build(
    mesh: Mesh, steps: int = DEFAULTS.levels, top_faces: int = DEFAULTS.top_faces, min_faces: int = 8
) -> Hierarchy:
    """Coarsen `mesh` recursively; stop early, and say so, when a level would degenerate."""
    notes: list[str] = []
    levels = [make_level(mesh.vertices, mesh.faces)]
    targets = level_sizes(len(mesh.faces), steps, top_faces)
    if steps > 0 and len(targets) == 1:
        notes.append(
            f"mesh has {len(mesh.faces)} faces, not more than the {top_faces} wanted at the top: no coarsening"
        )
    for lv, target in enumerate(targets[1:], start=1):
        prev = levels[-1]
        v, f = decimate(prev.vertices, prev.faces, target)
        if len(f):
            v, f, _ = clean_arrays(v, f)
        if len(f) < min_faces or len(f) >= prev.n_faces or np.any(np.all(face_normals(v, f) == 0, axis=1)):
            notes.append(
                f"level {lv} degenerated (decimation to {target} faces gave {len(f)}): using {lv - 1} coarsening steps"
            )
            break
        levels.append(make_level(v, f))
    return Hierarchy(tuple(levels), mesh.center_of_mass, tuple(notes), nearest_tables(levels))


def nearest_tables(levels: list[Level] | tuple[Level, ...]) -> tuple[np.ndarray, ...]:
    """Per level l < L, the level-l faces nearest to each level-(l+1) face (see `graspkit.matching`)."""
    from graspkit.matching import nearest_table

    return tuple(nearest_table(levels[lv].features, levels[lv + 1].features) for lv in range(len(levels) - 1))
