"""Proofs that no grasp on a set of faces is force-closed, whatever the number of contacts m.

A grasp is force-closed when the origin lies strictly inside the convex hull of its contacts'
primitive wrenches w_ij = (f_ij, (p_i - z) x f_ij) (graspkit.quality), i.e. when their positive
span is all of R^6. Suppose a direction u in R^6 and a margin t > 0 exist with

    u . w / |u| <= -t   for every cone-edge wrench w of every candidate face.

Then every wrench of every grasp on those faces lies in the open half-space {u . w < 0}: the convex
hull of any subset stays at distance >= t from the origin, so the origin is never inside it and no
grasp, of any m and any choice of faces, is force-closed. u is a twist (velocity v, angular
velocity omega, u = (v - c x omega, omega) up to the sign convention): u . w = f . (v + omega x
(p - z)) is the power of contact force f under that rigid motion, so the proof says "this motion
moves the object away from every possible fingertip force at once".

Two special cases come first because they are cheaper and easier to read:

- force half-space (u = (v, 0)): every friction cone lies in one open half-space of force
  directions, e.g. a shallow cap or a single flat patch pushed from one side (3 LP variables);
- wrench half-space (general u): adds the torque coordinates, e.g. every force may point in
  many directions but only with torques of one sign about some axis.

Both are found by one small linear program (scipy's HiGHS): maximise t subject to
W u + t <= 0 row-wise and -1 <= u <= 1. Its answer is never trusted as such: the margin is
recomputed from u in float64 over every row and the proof holds only when it exceeds
`PROOF_MARGIN`, far above Qhull's joggle (about 1e-10) and FORCE_CLOSURE_TOL, so every exact
evaluation of such a grasp is Q = 0 as well. Cheaper necessary conditions prune the LP: the mean
of a face's k cone edges is its normal (force) and normal wrench (n, (p - z) x n), so if normals
cannot be separated the cone edges cannot either, and if a deterministic subset of the rows
cannot be separated neither can all of them. Neither shortcut ever turns a proof into a non-proof.

Before any LP, a cheaper certificate settles the usual case, a closed or nearly closed surface
whose normals point every way: weights lambda >= 0 summing to 1 with sum_i lambda_i v_i = s bound
the LP's value, since for every feasible (u, t), t <= -u . s <= |u|_inf |s|_1 <= |s|_1 (LP
duality: the value is the least |s|_1 over the convex hull of the rows). Wolfe's min-norm-point
algorithm finds such weights on at most d + 1 rows in a few dozen matrix-vector products; when
|s|_1, recomputed from the rows with a bound on its rounding error, is <= PROOF_MARGIN, no LP could
have found a proof and none is run (nor is SciPy's optimizer imported). Any other outcome falls
through to the LPs, so the certificate only ever skips LPs whose answer is "no proof".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.quality import FORCE_CLOSURE_TOL, primitive_wrenches
from graspkit.settings import DEFAULTS

#: Euclidean distance from the origin that a separating direction must keep every wrench (or
#: force) at before it counts as a proof: ten times the force-closure tolerance
PROOF_MARGIN = 10.0 * FORCE_CLOSURE_TOL
#: rows of the subset LP that screens out meshes with no chance of a proof
SCREEN_ROWS = 256
#: most major iterations of Wolfe's algorithm in `hull_certificate` before the LPs decide
CERTIFICATE_ITERATIONS = 200
#: try `hull_certificate` before the LPs (False: the LPs alone, to test that both agree)
CERTIFY = True


@dataclass(frozen=True)
class Proof:
    """A certificate that no grasp on `faces` faces is force-closed."""

    kind: str  # "force half-space" or "wrench half-space"
    direction: np.ndarray  # (3,) or (6,) unit vector u with u . w <= -margin for every cone edge w
    margin: float  # smallest distance of a cone-edge force/wrench from the separating hyperplane
    faces: int  # faces the proof covers (allowed faces of the level)
    mu: float
    edges: int

    @property
    def reason(self) -> str:
        """One sentence for people: what was proven and why."""
        if self.kind == "force half-space":
            what = "every friction cone lies in one open half-space of force directions"
        else:
            what = "every cone-edge wrench lies in one open half-space of wrench space"
        return (
            f"no force-closed grasp exists for any number of contacts: {what} "
            f"(direction {(np.round(self.direction, 4) + 0.0).tolist()}, margin {self.margin:.3g}; "
            f"{self.faces} faces, mu {self.mu:g}, {self.edges} cone edges)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "proof": self.kind,
            "reason": self.reason,
            "direction": self.direction.tolist(),
            "margin": float(self.margin),
            "faces": int(self.faces),
            "mu": float(self.mu),
            "cone_edges": int(self.edges),
        }


def separation_margin(vectors: np.ndarray, direction: np.ndarray) -> float:
    """min over rows v of -(u . v) / |u|: the margin `direction` certifies (<= 0: none)."""
    u = np.asarray(direction, dtype=np.float64)
    norm = float(np.linalg.norm(u))
    if not len(vectors) or norm == 0.0:
        return 0.0
    return float(-(np.asarray(vectors, dtype=np.float64) @ u).max() / norm)


def separating_direction(vectors: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """Max-margin strict separation of the rows of `vectors` (N, d) from the origin.

    Returns (u, margin, value): a unit u with u . v <= -margin for every row v, `margin` recomputed
    from u over all rows (not the LP's), and `value`, the LP's optimum max t s.t. u . v + t <= 0,
    |u|_inf <= 1. Any unit direction's margin is <= value (scale it to |u|_inf = 1) and the
    returned margin is >= value / sqrt(d), up to the solver's tolerance. None when
    the LP finds no strictly separating u.
    """
    v = np.asarray(vectors, dtype=np.float64)
    n, d = v.shape
    if n == 0:
        return None
    a_ub = np.hstack([v, np.ones((n, 1))])
    c = np.zeros(d + 1)
    c[-1] = -1.0
    from scipy.optimize import linprog  # imported here: `hull_certificate` settles closed meshes

    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(n), bounds=[(-1.0, 1.0)] * d + [(None, 1.0)], method="highs")
    if res.status != 0 or res.x is None or -res.fun <= 0.0:
        return None
    u = res.x[:d] / np.linalg.norm(res.x[:d])
    return u, separation_margin(v, u), float(-res.fun)


def _min_norm_weights(v: np.ndarray, stop: float, iterations: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Wolfe's min-norm-point algorithm on the convex hull of the rows of v (N, d), stopped as
    soon as the current point x has |x|_1 <= stop: (row indices, weights > 0 summing to 1), or
    None when the hull's least-norm point is farther (or the iterations or the arithmetic give out).
    """
    norms = np.einsum("ij,ij->i", v, v)
    scale = float(norms.max())
    if scale == 0.0:
        return np.zeros(1, dtype=np.int64), np.ones(1)
    support = [int(np.argmin(norms))]
    lam = np.ones(1)
    x = v[support[0]].copy()
    for _ in range(iterations):
        if np.abs(x).sum() <= stop:
            return np.asarray(support, dtype=np.int64), lam
        dots = v @ x
        j = int(np.argmin(dots))
        if float(x @ x) - float(dots[j]) <= 1e-12 * scale or j in support:
            return None  # x is (numerically) the least-norm point of the hull, and it is not the origin
        support.append(j)
        lam = np.append(lam, 0.0)
        while True:  # minor cycle: the affine minimiser of the support, or a step towards it
            p = v[support]
            k = len(support)
            a = np.ones((k + 1, k + 1))
            a[:k, :k] = p @ p.T
            a[k, k] = 0.0
            b = np.zeros(k + 1)
            b[k] = 1.0
            try:
                mu = np.linalg.solve(a, b)[:k]
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(mu)):
                return None
            if mu.min() > 0.0:
                lam = mu
                break
            drop = mu <= 0.0
            gap = lam[drop] - mu[drop]
            step = float(np.min(np.where(gap > 0.0, lam[drop] / np.where(gap > 0.0, gap, 1.0), 0.0)))
            lam = lam + step * (mu - lam)
            keep = lam > 1e-15
            keep[np.flatnonzero(drop)[np.argmin(lam[drop])]] = False  # the weight that reached 0
            if not keep.any():
                return None
            support = [s for s, kept in zip(support, keep, strict=True) if kept]
            lam = lam[keep] / lam[keep].sum()
        x = lam @ v[support]
    return None


def hull_certificate(vectors: np.ndarray, margin: float = PROOF_MARGIN) -> tuple[np.ndarray, np.ndarray] | None:
    """Weights on rows of `vectors` (N, d) proving that no direction u with |u|_inf <= 1 separates
    them from the origin by more than `margin` (module docstring): (row indices, weights >= 0
    summing to 1) with |sum_i w_i v_i|_1 plus its worst rounding error <= margin, checked here
    from the rows themselves, or None when none was found (which proves nothing either way).
    """
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 2 or not len(v) or not np.isfinite(v).all():
        return None
    found = _min_norm_weights(v, 0.25 * margin, CERTIFICATE_ITERATIONS)
    if found is None:
        return None
    rows, weights = found
    weights = np.maximum(weights, 0.0)
    total = float(weights.sum())
    if total <= 0.0:
        return None
    terms = weights[:, None] * v[rows]
    residual = float(np.abs(terms.sum(axis=0)).sum()) / total
    rounding = 4.0 * (len(rows) + 2) * np.finfo(np.float64).eps * float(np.abs(terms).sum()) / total
    if residual + rounding > margin:
        return None
    return rows, weights / total


def _separable(vectors: Callable[[], np.ndarray], necessary: np.ndarray) -> tuple[np.ndarray, float] | None:
    """A direction separating the rows of `vectors()` from the origin by more than PROOF_MARGIN, or None.

    `necessary` must be separable (by the same u, with at least the same margin) whenever the
    vectors are. A direction with Euclidean margin t > PROOF_MARGIN, scaled to |u|_inf = 1, has an
    LP value >= t on every subset of the rows, so screening a subset of `necessary`, then all of
    it, by LP value loses no proof; only the final answer needs the recomputed margin. `vectors`
    is called only when both screens pass. A `hull_certificate` for `necessary` (value <= PROOF_MARGIN
    on all of it, so the second screen would fail) ends the search before any LP.
    """
    if CERTIFY and hull_certificate(necessary) is not None:
        return None
    for rows in (necessary[:: max(1, len(necessary) // SCREEN_ROWS)], necessary):
        found = separating_direction(rows)
        if found is None or found[2] <= PROOF_MARGIN:
            return None
    found = separating_direction(vectors())
    if found is None or found[1] <= PROOF_MARGIN:
        return None
    return found[0], found[1]


def prove_no_force_closure(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULTS.mu,
    edges: int = DEFAULTS.cone_edges,
) -> Proof | None:
    """A proof that no grasp on these contacts (face midpoints and inward normals (F, 3), centre of
    mass (3,)) is force-closed under the L1 cone model (mu, k edges), or None if none is found.

    Pure: depends only on its arguments. None never claims the opposite; it means the two
    half-space arguments of the module docstring do not apply.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if not len(p):
        return None
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    c = np.asarray(center, dtype=np.float64)

    def cone_edges() -> np.ndarray:  # (F k, 6), built only for a level that passes a screen
        return primitive_wrenches(p, n, c, mu, edges).reshape(-1, 6)

    found = _separable(lambda: cone_edges()[:, :3], n)
    kind = "force half-space"
    if found is None:
        found = _separable(cone_edges, np.concatenate([n, np.cross(p - c, n)], axis=1))
        kind = "wrench half-space"
    if found is None:
        return None
    return Proof(kind, found[0], found[1], len(p), float(mu), int(edges))


class ProvenNotForceClosed:
    """The per-level evaluator of a level with a `Proof`: Q = 0 for every grasp on allowed faces.

    The proof puts every wrench of every such grasp at distance > PROOF_MARGIN from the origin,
    so the wrapped evaluator (one whose Q is exactly 0 below force closure) would return 0 for
    each of them after a hull; here the bound and the value are 0 at once, which the search reads
    as "not force-closed, theta = -penalty" without a hull. Grasps touching a face outside
    `allowed` (which the search never offers) go to the wrapped evaluator.
    """

    #: tells the search that Q = 0 on every grasp it offers (`LevelObjective.ceiling`)
    proven = True

    def __init__(self, inner: Any, allowed: np.ndarray | None = None) -> None:
        self.inner, self.allowed = inner, allowed

    def _covered(self, faces: np.ndarray) -> np.ndarray:
        faces = np.asarray(faces, dtype=np.int64)
        if self.allowed is None:
            return np.ones(len(faces), dtype=bool)
        return self.allowed[faces].all(axis=1)

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        """Exact Q for grasps (B, m): 0 where the proof covers the grasp."""
        faces = np.asarray(faces, dtype=np.int64)
        out = np.zeros(len(faces))
        other = ~self._covered(faces)
        if other.any():
            out[other] = self.inner.evaluate(faces[other])
        return out

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Upper bounds on Q: 0 where the proof covers the grasp."""
        faces = np.asarray(faces, dtype=np.int64)
        out = np.zeros(len(faces))
        other = ~self._covered(faces)
        if other.any():
            out[other] = self.inner.bound(faces[other], anchor)
        return out
