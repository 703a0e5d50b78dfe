"""Extension between levels (Sec. IV-D, Eq. 5): nearest face in 6D (normalised midpoint, normal).

Open3D's KDTreeFlann answers the queries. A hierarchy built once keeps, per level, the
`NEAREST_K` nearest finer faces of every coarser face (`nearest_table`, cached on disk with it), so
a run extends grasps by table look-up (`match_from_table`) and needs a tree only when every listed
face is excluded (fingertip mask, or taken by another contact); the result is the same either way.
"""

from __future__ import annotations

import numpy as np


class FaceMatcher:
    """A k-d tree (Open3D KDTreeFlann) over one level's 6D face features."""

    def __init__(self, features: np.ndarray) -> None:
        from graspkit._open3d import import_open3d

        o3d = import_open3d()

        self._n = len(features)
        feature = o3d.pipelines.registration.Feature()
        feature.data = np.ascontiguousarray(np.asarray(features, dtype=np.float64).T)
        self._tree = o3d.geometry.KDTreeFlann(feature)

    def nearest(self, query: np.ndarray, k: int = 1) -> np.ndarray:
        """Indices of the k nearest faces to one 6D query, nearest first."""
        _, idx, _ = self._tree.search_knn_vector_xd(np.asarray(query, dtype=np.float64), min(k, self._n))
        return np.asarray(idx, dtype=np.int64)

    def match(self, queries: np.ndarray) -> np.ndarray:
        """Eq. (5) for each contact, keeping contacts on distinct faces.

        When two contacts would land on the same face, the later one takes its nearest face
        not yet used, so the extended grasp is still a valid m-contact grasp.
        """
        used: set[int] = set()
        out = []
        for q in np.asarray(queries, dtype=np.float64):
            k = 1
            while True:
                cand = [int(i) for i in self.nearest(q, k) if int(i) not in used]
                if cand or k >= self._n:
                    break
                k = min(2 * k + len(used), self._n)
            face = cand[0]
            used.add(face)
            out.append(face)
        return np.asarray(out, dtype=np.int64)


#: finer faces listed per coarser face in a hierarchy's nearest tables
NEAREST_K = 16


def nearest_table(finer: np.ndarray, coarser: np.ndarray, k: int = NEAREST_K) -> np.ndarray:
    """(len(coarser), min(k, len(finer))) indices of the finer features nearest to each coarser one."""
    tree = FaceMatcher(finer)
    return np.stack([tree.nearest(q, k) for q in np.asarray(coarser, dtype=np.float64)]).astype(np.int64)


def match_from_table(listed: np.ndarray, allowed: np.ndarray | None) -> np.ndarray | None:
    """Eq. (5) from nearest lists (m, k): each contact takes its first listed face that is allowed
    and not used by an earlier contact, exactly as `FaceMatcher.match` over the allowed faces
    would; None when some list runs out (the caller then asks the tree)."""
    used: set[int] = set()
    out = []
    for row in np.asarray(listed).tolist():
        face = next((f for f in row if f not in used and (allowed is None or allowed[f])), None)
        if face is None:
            return None
        used.add(face)
        out.append(face)
    return np.asarray(out, dtype=np.int64)
