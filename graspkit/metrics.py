"""Quality metrics beyond the paper's Q_mu, built on graspkit.quality's wrench machinery.

``l1-signed``: Q_mu where the grasp is force-closed; elsewhere minus the depth of the origin
outside the grasp wrench hull, measured as the largest distance of the origin beyond one of the
hull's facet planes (the smallest facet offset, negative there). That depth is a lower bound on
the origin's distance to the hull and shrinks to 0 as the grasp approaches force closure, so where
plain L1 is flat at 0 the hill climber gets a slope towards force closure; on force-closed grasps
both agree exactly. The price: every grasp that is not force-closed needs its hull, where L1 can
often dismiss it with a bound.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.quality import (
    FIXED_DIRECTIONS,
    FORCE_CLOSURE_TOL,
    L1,
    L1Level,
    contact_batch,
    hull_facets,
    primitive_wrenches,
    support_bound,
)
from graspkit.settings import DEFAULTS


def signed_from_wrench_sets(sets: np.ndarray) -> np.ndarray:
    """l1-signed of grasps given as flattened wrench sets (B, n, 6) -> (B,).

    The smallest facet offset of each hull: Q_mu when it exceeds FORCE_CLOSURE_TOL, and otherwise
    min(offset, 0); flat hulls (Qhull fails) fall back to the fixed-direction support value.
    """
    sets = np.asarray(sets, dtype=np.float64)
    if not len(sets):
        return np.zeros(0)
    out = np.minimum(support_bound(sets, FIXED_DIRECTIONS), 0.0)
    for i in range(len(sets)):
        facets = hull_facets(sets[i])
        if facets is not None:
            d = float(facets[1].min())
            out[i] = d if d > FORCE_CLOSURE_TOL else min(d, 0.0)
    return out


def signed_l1_quality(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULTS.mu,
    edges: int = DEFAULTS.cone_edges,
) -> np.ndarray:
    """l1-signed of a batch: points and inward normals (B, m, 3), centre (3,) -> (B,)."""
    p, n = contact_batch(points, normals)
    w = primitive_wrenches(p, n, center, mu, edges)
    return signed_from_wrench_sets(w.reshape(len(w), -1, 6))


class SignedL1(L1):
    """L1 quality, continued below force closure by minus the origin's depth outside the hull."""

    description = "L1 quality where force-closed, minus the origin's depth outside the wrench hull elsewhere"

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        return signed_l1_quality(points, normals, center, self.mu, self.edges)

    def for_level(self, midpoints: np.ndarray, normals: np.ndarray, center: np.ndarray) -> SignedL1Level:
        return SignedL1Level(primitive_wrenches(midpoints, normals, center, self.mu, self.edges))


class SignedL1Level(L1Level):
    """Per-level l1-signed: exact values by gather, and bounds kept above the force-closure tolerance.

    The search reads a bound (`bound` or the optional tighter `refine`) <= FORCE_CLOSURE_TOL as
    "Q is exactly 0", which would erase the negative values, so bounds are floored at twice the
    tolerance: still valid upper bounds (a grasp that is not force-closed scores <= 0), at the
    price of evaluating such grasps exactly (one hull each).
    """

    zero_unless_force_closed = False  # negative below force closure

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        faces = np.asarray(faces)
        return signed_from_wrench_sets(self.wrenches[faces].reshape(len(faces), -1, 6))

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        return np.maximum(super().bound(faces, anchor), 2.0 * FORCE_CLOSURE_TOL)

    def refine(self, faces: np.ndarray, anchor: np.ndarray, *args: Any, **kwargs: Any) -> np.ndarray:
        """L1Level's tighter bound tier (if it has one), floored like `bound`; extra arguments pass through."""
        tighter = getattr(super(), "refine", None)
        if tighter is None:
            return np.full(len(faces), np.inf)
        return np.maximum(tighter(faces, anchor, *args, **kwargs), 2.0 * FORCE_CLOSURE_TOL)
