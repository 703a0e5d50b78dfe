"""Grasp-matrix quality metrics for graspkit: minimum singular value and isotropy index.

For m point contacts with friction at p_i (centre of mass c), the grasp matrix is
G = [G_1 ... G_m] with G_i = [I_3; [p_i - c]_x] (6 x 3): it maps contact forces to the object
wrench. Its smallest singular value sigma_min(G) says how large a wrench the weakest direction
can resist per unit of contact force (Li and Sastry, 1988, "Task-oriented optimal grasping by
multifingered robot hands"); the isotropy index sigma_min / sigma_max says how uniformly the grasp
resists wrenches in all directions (Kim, Lee and Shim, 2004; Roa and Suarez's 2015 survey calls
them Q_MSV and Q_GII). Neither looks at friction, so by default the value is gated: 0 unless the
grasp is force-closed under graspkit's linearised Coulomb cones (the L1 metric's test).

sigma(G)^2 are the eigenvalues of G G^T = sum_i G_i G_i^T, a 6 x 6 sum of per-contact terms, so a
batch costs one gather and one batched eigvalsh; the per-level fast path precomputes G_i G_i^T for
every face, and its bound (the ungated value, or 0 where L1's bound proves no force closure) lets
the search skip almost every hull.
"""

from __future__ import annotations

import numpy as np

from graspkit.plugin import Option
from graspkit.quality import FORCE_CLOSURE_TOL, L1, contact_batch, l1_quality
from graspkit.settings import DEFAULTS

__version__ = "0.1.0"

_OPTIONS = (
    Option("mu", float, DEFAULTS.mu, "friction coefficient of the force-closure gate (set from --mu)"),
    Option("edges", int, DEFAULTS.cone_edges, "friction cone edges of the force-closure gate (set from --cone-edges)"),
    Option("gate", bool, True, "score 0 unless the grasp is force-closed (false: the raw grasp-matrix value)"),
    Option("lever", float, 1.0, "length that turns torques into forces (the mesh is normalised: 1 = object size)"),
)


def contact_grams(points: np.ndarray, center: np.ndarray, lever: float = 1.0) -> np.ndarray:
    """G_i G_i^T of contacts (..., 3) -> (..., 6, 6), G_i = [I; [p_i - c]_x / lever]."""
    r = (np.asarray(points, dtype=np.float64) - np.asarray(center, dtype=np.float64)) / lever
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    zero = np.zeros_like(x)
    skew = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )  # (..., 3, 3)
    eye = np.broadcast_to(np.eye(3), skew.shape)
    g = np.concatenate([eye, skew], axis=-2)  # (..., 6, 3)
    return g @ np.swapaxes(g, -1, -2)


def singular_values(grams: np.ndarray) -> np.ndarray:
    """Singular values of G, ascending, from summed Gram matrices (B, 6, 6) -> (B, 6)."""
    return np.sqrt(np.clip(np.linalg.eigvalsh(grams), 0.0, None))


def _score(sv: np.ndarray, kind: str) -> np.ndarray:
    if kind == "min-singular":
        return sv[:, 0]
    top = sv[:, -1]
    return np.divide(sv[:, 0], top, out=np.zeros_like(top), where=top > 0)


class _GraspMatrixMetric:
    """Shared implementation; subclasses set `kind`."""

    kind = "min-singular"
    options = _OPTIONS

    def __init__(
        self, mu: float = DEFAULTS.mu, edges: int = DEFAULTS.cone_edges, gate: bool = True, lever: float = 1.0
    ) -> None:
        L1(mu, edges)  # mu and edges are checked as graspkit's own L1 checks them
        if not lever > 0:
            raise ValueError(f"lever must be > 0, got {lever}")
        self.mu, self.edges, self.gate, self.lever = float(mu), int(edges), bool(gate), float(lever)

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        p, n = contact_batch(points, normals)
        value = _score(singular_values(contact_grams(p, center, self.lever).sum(axis=1)), self.kind)
        if self.gate and len(p):
            value = np.where(l1_quality(p, n, center, self.mu, self.edges) > FORCE_CLOSURE_TOL, value, 0.0)
        return value

    def for_level(self, midpoints: np.ndarray, normals: np.ndarray, center: np.ndarray) -> GraspMatrixLevel:
        gate = L1(self.mu, self.edges).for_level(midpoints, normals, center) if self.gate else None
        return GraspMatrixLevel(contact_grams(midpoints, center, self.lever), self.kind, gate)


class MinSingular(_GraspMatrixMetric):
    """Smallest singular value of the grasp matrix (Li and Sastry 1988), 0 unless force-closed."""

    description = "smallest singular value of the grasp matrix (Li & Sastry 1988), gated by force closure"
    kind = "min-singular"


class Isotropy(_GraspMatrixMetric):
    """Grasp isotropy index sigma_min / sigma_max of the grasp matrix, 0 unless force-closed."""

    description = "grasp isotropy index sigma_min/sigma_max of the grasp matrix, gated by force closure"
    kind = "isotropy"


class GraspMatrixLevel:
    """Per-level evaluator: per-face Gram matrices, L1's level evaluator as the force-closure gate."""

    def __init__(self, grams: np.ndarray, kind: str, gate: object | None) -> None:
        self.grams, self.kind, self.gate = grams, kind, gate  # grams (F, 6, 6)

    def ungated(self, faces: np.ndarray) -> np.ndarray:
        faces = np.asarray(faces)
        return _score(singular_values(self.grams[faces].sum(axis=1)), self.kind)

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        value = self.ungated(faces)
        if self.gate is None or not len(value):
            return value
        closed = np.zeros(len(value), dtype=bool)
        maybe = np.flatnonzero(value > FORCE_CLOSURE_TOL)
        if len(maybe):
            closed[maybe] = self.gate.evaluate(np.asarray(faces)[maybe]) > FORCE_CLOSURE_TOL
        return np.where(closed, value, 0.0)

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """The ungated value, and 0 where the L1 bound proves the grasp is not force-closed."""
        value = self.ungated(faces)
        if self.gate is None or not len(value):
            return value
        return np.where(self.gate.bound(faces, anchor) > FORCE_CLOSURE_TOL, value, 0.0)


__all__ = ["GraspMatrixLevel", "Isotropy", "MinSingular", "contact_grams", "singular_values"]
