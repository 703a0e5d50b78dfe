"""Small numpy helpers shared by the mesh readers and the mesh cleaning (no graspkit imports)."""

from __future__ import annotations

import numpy as np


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
