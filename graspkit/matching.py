"""Extension between levels (Sec. IV-D, Eq. 5): nearest face in 6D (normalised midpoint, normal)."""

from __future__ import annotations

import numpy as np


class FaceMatcher:
    """A k-d tree (Open3D KDTreeFlann) over one level's 6D face features."""

    def __init__(self, features: np.ndarray) -> None:
        import open3d as o3d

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
