"""Face neighbourhoods N^eta(f) of Sec. IV-C and the strategies that choose eta.

N^eta(f) is the set of faces reachable from f in at most eta steps across shared vertices,
f included (Fig. 3). A neighbourhood strategy turns a grasp into one candidate set per contact;
the hill climber searches their Cartesian product (Eq. 4).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from graspkit.plugin import Option


def ring(adjacency: sp.csr_matrix, face: int, eta: int) -> np.ndarray:
    """Sorted faces within `eta` vertex-sharing steps of `face`, including it."""
    indptr, indices = adjacency.indptr, adjacency.indices
    seen = np.zeros(adjacency.shape[0], dtype=bool)
    seen[face] = True
    frontier = np.array([face])
    for _ in range(eta):
        if not len(frontier):
            break
        nxt = np.concatenate([indices[indptr[f] : indptr[f + 1]] for f in frontier])
        nxt = np.unique(nxt[~seen[nxt]])
        seen[nxt] = True
        frontier = nxt
    return np.flatnonzero(seen)


class Ring:
    """Fixed order eta for every contact and step."""

    description = "fixed eta-ring of vertex-sharing faces (Fig. 3, Eq. 4)"
    options = (Option("eta", int, 1, "neighbourhood order: faces within eta vertex-sharing steps"),)

    def __init__(self, eta: int = 1) -> None:
        if eta < 1:
            raise ValueError("eta must be at least 1")
        self.eta = int(eta)

    def __call__(self, adjacency: sp.csr_matrix, grasp: np.ndarray, force_closed: bool) -> list[np.ndarray]:
        return [ring(adjacency, int(f), self.eta) for f in grasp]


class Adaptive:
    """eta = 1 while the grasp is force-closed, raised to 2 while it is not (Sec. IV-C)."""

    description = "eta 1, raised to 2 while the grasp is not force-closed (Sec. IV-C)"
    options = (
        Option("low", int, 1, "order eta while the grasp is force-closed"),
        Option("high", int, 2, "order eta while it is not"),
    )

    def __init__(self, low: int = 1, high: int = 2) -> None:
        if low < 1 or high < 1:
            raise ValueError("low and high must be at least 1")
        self.low, self.high = int(low), int(high)

    def __call__(self, adjacency: sp.csr_matrix, grasp: np.ndarray, force_closed: bool) -> list[np.ndarray]:
        eta = self.low if force_closed else self.high
        return [ring(adjacency, int(f), eta) for f in grasp]
