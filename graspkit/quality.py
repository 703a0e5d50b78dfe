"""The L1 grasp quality Q_mu of Ferrari-Canny as used by Borst et al. (paper Sec. III-B).

Each contact's Coulomb cone is linearised by k edges. Contact i with inward unit normal n_i has
primitive forces f_ij = n_i + mu (cos t_j a_i + sin t_j b_i), t_j = 2 pi j / k, and wrenches
w_ij = (f_ij, (p_i - z) x f_ij). Q_mu is the radius of the largest origin-centred ball inside the
convex hull of all w_ij, and 0 when the origin is not strictly inside (not force-closed).

Tangents: a_i = normalise(n_i x e), where e is the coordinate axis least aligned with n_i (ties go
to the lower axis index), and b_i = n_i x a_i. This depends on the normal alone, so the same contact
always gets the same cone, whatever grasp it is part of.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit.bounds import (
    cone_facet_capacity,
    cone_facets,
    fixed_directions,
    gathered_support_bound,
    separated,
    support_bound,
    transferred_facet_bounds,
)
from graspkit.plugin import Option
from graspkit.settings import DEFAULTS, SPECS

if TYPE_CHECKING:
    from scipy.spatial import ConvexHull

#: Q values at or below this count as "origin on the boundary": not force-closed. It sits well
#: above Qhull's joggle (about 1e-10 on these coordinates) and well below any useful grasp.
FORCE_CLOSURE_TOL = 1e-7
#: Qhull options: joggled input (QJ) is about twice as fast as the default on cone-edge wrenches
#: and moves facet offsets by about 1e-10; it also turns flat sets into near-zero-volume hulls.
QHULL_OPTIONS = "Qx QJ"


def tangents(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic orthonormal tangents (a, b) for unit normals of shape (..., 3)."""
    n = np.asarray(normals, dtype=np.float64)
    axis = np.argmin(np.abs(n), axis=-1)
    e = np.zeros_like(n)
    np.put_along_axis(e, axis[..., None], 1.0, axis=-1)
    a = np.cross(n, e)
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b = np.cross(n, a)
    return a, b


def primitive_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULTS.mu,
    edges: int = DEFAULTS.cone_edges,
) -> np.ndarray:
    """Cone-edge wrenches of contacts: (..., 3) points and normals -> (..., edges, 6).

    Wrenches are linear in the force, so w_ij = (n, arm x n) + mu cos t_j (a, arm x a) +
    mu sin t_j (b, arm x b): three cross products per contact and one matrix product for all.
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    a, b = tangents(n)
    arm = p - np.asarray(center, dtype=np.float64)
    basis = np.stack([np.concatenate([v, np.cross(arm, v)], axis=-1) for v in (n, a, b)])  # (3, ..., 6)
    t = 2.0 * np.pi * np.arange(edges) / edges
    coeff = np.stack([np.ones(edges), mu * np.cos(t), mu * np.sin(t)], axis=1)  # (edges, 3)
    out = (coeff @ basis.reshape(3, -1)).reshape((edges,) + basis.shape[1:])  # (edges, ..., 6)
    return np.ascontiguousarray(np.moveaxis(out, 0, -2))


def _qhull() -> Any:
    """`scipy.spatial`, imported when the first hull is computed (listing plugins needs none)."""
    import scipy.spatial

    return scipy.spatial


def _low_level_qhull() -> Any:
    """SciPy's private low-level ``scipy.spatial._qhull._Qhull`` class, or None where this SciPy
    has none (then `hull_arrays` takes the public `ConvexHull`)."""
    _qhull()
    try:
        from scipy.spatial import _qhull as private
    except ImportError:
        return None
    return getattr(private, "_Qhull", None)


def convex_hull(wrenches: np.ndarray) -> ConvexHull | None:
    """Qhull's hull of one wrench set (n, 6) with the project's options; None if flat or failed."""
    try:
        return _qhull().ConvexHull(wrenches, qhull_options=QHULL_OPTIONS)
    except (_qhull().QhullError, ValueError):
        return None


def hull_arrays(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(equations, simplices) of `convex_hull(points)`, or None where it is None.

    The search's hulls go to Qhull through scipy's low-level `_Qhull` with what `ConvexHull`
    does for them (triangulated facets, the same options) but without its volume, area and
    object set-up: the same arrays (tested), 15% less time per hull. Falls back to `ConvexHull`
    if this SciPy lacks that interface.
    """
    spatial = _qhull()
    raw = _low_level_qhull()
    if raw is not None:
        try:
            qhull = raw(
                b"i", np.ascontiguousarray(points, dtype=np.float64), QHULL_OPTIONS.encode(), required_options=b"Qt"
            )
            try:
                qhull.triangulate()
                simplices, _, equations, _, _ = qhull.get_simplex_facet_array()
            finally:
                qhull.close()
            return equations, simplices
        except (spatial.QhullError, ValueError):
            return None
        except (TypeError, AttributeError):  # a SciPy whose private interface differs
            pass
    hull = convex_hull(points)
    return None if hull is None else (hull.equations, hull.simplices)


def cone_hull(wrenches: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(equations, simplices) of one grasp's wrench hull, wrenches (m, k, 6) from
    `primitive_wrenches`, as `hull_arrays` gives them for the search.

    Three contacts (the paper's m) go to `bounds.cone_facets`, which enumerates the hull's facets
    from the cone polygons' structure, exactly and about 7x faster than Qhull, and untriangulated
    (a facet through a whole polygon is one row, not Qhull's several); other grasps, and inputs
    not in general position, go to Qhull.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    m, k = w.shape[0], w.shape[1]
    points = np.ascontiguousarray(w.reshape(-1, 6))
    if m == 3 and k >= 3:
        scale = max(1.0, float(np.abs(points).max()))
        eq = np.empty((cone_facet_capacity(k), 7))
        simplices = np.empty((len(eq), 6), dtype=np.int64)
        count = cone_facets(points, k, 1e-9 * scale, eq, simplices)
        if count > 0:
            return eq[:count].copy(), simplices[:count].copy()
    return hull_arrays(points)


def hull_facets(wrenches: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Unit outward facet normals and offsets d (n . x <= d inside) of one wrench set, or None.

    None means the hull is flat or Qhull could not build it.
    """
    hull = convex_hull(wrenches)
    if hull is None:
        return None
    eq = hull.equations
    return eq[:, :-1], -eq[:, -1]


def hull_quality(wrenches: np.ndarray) -> float:
    """Exact Q of one wrench set (n, 6): the smallest facet offset, or 0 if not force-closed."""
    facets = hull_facets(wrenches)
    if facets is None:
        return 0.0
    depth = float(facets[1].min())
    return depth if depth > FORCE_CLOSURE_TOL else 0.0


def wrench_set_quality(wrenches: np.ndarray) -> np.ndarray:
    """Exact Q of a batch of grasps given as wrench sets (B, m, k, 6) -> (B,).

    Grasps proven not force-closed (a support bound <= 0, or a separating direction found by
    `bounds.separated`) get 0 without a hull; the rest get Qhull, over a small thread pool
    (Qhull releases the GIL for much of its work).
    """
    w = np.asarray(wrenches, dtype=np.float64)
    if w.shape[0] == 0:
        return np.zeros(0)
    flat = np.ascontiguousarray(w.reshape(w.shape[0], -1, 6))
    out = np.zeros(len(flat))
    todo = np.flatnonzero(support_bound(flat, FIXED_DIRECTIONS) > FORCE_CLOSURE_TOL)
    todo = todo[~separated(flat[todo], FORCE_CLOSURE_TOL)]
    if len(todo) >= 64 and _THREADS > 1:
        with ThreadPoolExecutor(_THREADS) as pool:
            out[todo] = list(pool.map(hull_quality, flat[todo], chunksize=32))
    else:
        out[todo] = [hull_quality(s) for s in flat[todo]]
    return out


_THREADS = min(2, os.cpu_count() or 1)


def limit_hull_threads(n: int) -> None:
    """Compute Qhull's hulls on at most `n` threads in this process (default: 2, or the cores).

    A process that shares the cores with others of its kind (one search per core: the forked
    restarts, batch's searches, the service's workers) should use 1, so that the processes, not
    threads inside each, take the cores."""
    global _THREADS
    _THREADS = max(1, min(int(n), os.cpu_count() or 1))


def l1_quality(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULTS.mu,
    edges: int = DEFAULTS.cone_edges,
) -> np.ndarray:
    """Q_mu of a batch of grasps: points and inward normals (B, m, 3), centre of mass (3,) -> (B,).

    A (m, 3) input is treated as a batch of one.
    """
    p, n = contact_batch(points, normals)
    return wrench_set_quality(primitive_wrenches(p, n, center, mu, edges))


def contact_batch(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate a batch of contacts for a quality metric: (B, m, 3) float arrays, (m, 3) as B = 1."""
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.ndim == 2:
        p, n = p[None], n[None]
    if p.shape != n.shape or p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"points and normals must both have shape (B, m, 3); got {p.shape}, {n.shape}")
    return p, n


FIXED_DIRECTIONS = fixed_directions()


class L1:
    """The paper's Q_mu as a strategy, with a per-level fast path for the search.

    Its defaults and ranges are the settings' (`Settings.mu`, `Settings.cone_edges`), which the
    search passes in (``--mu``, ``--cone-edges``).
    """

    description = "L1 (Ferrari-Canny) epsilon quality of the linearised friction cones (Sec. III-B)"
    options = (
        Option("mu", float, DEFAULTS.mu, "Coulomb friction coefficient (set from --mu)"),
        Option("edges", int, DEFAULTS.cone_edges, "edges k of the linearised friction cone (set from --cone-edges)"),
    )

    def __init__(self, mu: float = DEFAULTS.mu, edges: int = DEFAULTS.cone_edges) -> None:
        for name, value, setting in (("mu", mu, "mu"), ("edges", edges, "cone_edges")):
            problem = SPECS[setting].problem(value)
            if problem is not None:
                raise ValueError(f"{name} {problem}")
        self.mu, self.edges = float(mu), int(edges)

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        return l1_quality(points, normals, center, self.mu, self.edges)

    def for_level(self, midpoints: np.ndarray, normals: np.ndarray, center: np.ndarray) -> L1Level:
        return L1Level(primitive_wrenches(midpoints, normals, center, self.mu, self.edges))


class L1Level:
    """Exact Q and cheap upper bounds for grasps given as face indices of one level.

    Every face's k primitive wrenches are computed once, so a grasp's wrench set is a gather.
    Bounds come in two tiers, both valid for any grasp (any unit direction u gives Q <= h(u)):

    - `bound`: support values in fixed directions and the anchor hull's binding facet normals;
      one matrix product per face, so it is cheap for a whole neighbourhood.
    - `refine`: "transferred facets". Each binding facet of the anchor's hull is spanned by six
      wrenches (contact slot, cone edge). The candidate's wrenches with the same (slot, edge)
      span a hyperplane whose normal is, for a neighbour, almost exactly one of its own facet
      normals, so the bound is almost exact where the cheap one is loose.

    A neighbour's hull can have binding facets the anchor's lacks. `learn` adds the most binding
    facets of a candidate just evaluated exactly to the transferred set (walked first), so the
    candidates after it that share such a facet are pruned without a hull of their own.
    """

    #: cap on how many facet normals of the anchor grasp's hull serve as cheap bound directions
    max_anchor_directions = 96
    #: how many of the anchor's binding facets are transferred to candidates (all, in practice)
    transferred_facets = 4096
    #: anchor facets walked in a batch's cheap pass (`refine(..., part="first")`)
    first_facets = 16
    #: the parts of `refine` in which a candidate still undecided after `descend_after` facets of
    #: its walk descends over its own facets (`bounds.facet_descent`), then walks on if undecided:
    #: the batch passes and the check before a hull
    descend_parts: tuple[str, ...] = ("first", "rest", "none")
    descend_after = 2
    #: how many of an evaluated candidate's most binding facets `learn` adds
    learned_facets = 8
    #: at most this many evaluated hulls are kept for `learn` and for the next anchor
    kept_hulls = 256
    #: `evaluate` is exactly 0 on every grasp that is not force-closed, so a proof that a level has
    #: no force-closed grasp (graspkit.infeasibility) gives every Q there without a hull
    zero_unless_force_closed = True

    def __init__(self, wrenches: np.ndarray) -> None:
        self.wrenches = np.ascontiguousarray(wrenches, dtype=np.float64)  # (F, k, 6)
        self._anchor_key: tuple[int, ...] | None = None
        self._directions = FIXED_DIRECTIONS
        self._simplices = np.zeros((0, 6), dtype=np.int64)
        self._learned = np.zeros((0, 6), dtype=np.int64)
        self._hulls: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray] | None] = {}

    def _hull(self, key: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray] | None:
        """The hull's (equations, simplices) of the grasp `key` (sorted faces, `cone_hull`), None if
        flat or failed.

        Hulls computed since the anchor last changed are kept, for `learn` and the next anchor.
        """
        if key in self._hulls:
            return self._hulls[key]
        entry = cone_hull(self.wrenches[list(key)])
        if len(self._hulls) >= self.kept_hulls:
            self._hulls.clear()
        self._hulls[key] = entry
        return entry

    def _binding(self, key: tuple[int, ...], row: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The `count` most binding facet normals of the hull of `key`, and the spanning simplices
        of up to `count` most binding usable facets.

        Simplices are flat indices slot * k + edge in the slot order of `row` (the same faces as
        `key`). A real facet takes at most 3 wrenches of one contact (they lie in a 2D affine
        plane); more come only from Qhull's joggle and would span a singular system, so such
        simplices are dropped (their normals are still valid bound directions).
        """
        entry = self._hull(key)
        if entry is None:
            return np.zeros((0, 6)), np.zeros((0, 6), dtype=np.int64)
        equations, all_simplices = entry
        k = self.wrenches.shape[1]
        offsets = equations[:, -1]
        # a few (learn's 8 of ~700): sort only the 4 x count most binding, unless too few are usable
        for head in (4 * count, len(offsets)) if 4 * count < len(offsets) else (len(offsets),):
            if head < len(offsets):
                top = np.argpartition(-offsets, head)[:head]
                order = top[np.lexsort((top, -offsets[top]))]  # as the stable sort of all, up to ties at the cut
            else:
                order = np.argsort(-offsets, kind="stable")
            simplices = all_simplices[order].astype(np.int64)
            per_slot = (simplices[:, :, None] // k == np.arange(len(key))).sum(axis=1)
            simplices = simplices[per_slot.max(axis=1) <= 3][:count]
            if len(simplices) == min(count, len(offsets)):
                break
        perm = np.argsort(row, kind="stable")  # key slot j holds row slot perm[j]
        return equations[order[:count], :-1], perm[simplices // k] * k + simplices % k

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        """Exact Q for grasps (B, m) of face indices: the smallest facet offset, 0 if not force-closed."""
        out = np.zeros(len(faces))
        for i, row in enumerate(np.sort(np.asarray(faces), axis=1).tolist()):
            entry = self._hull(tuple(row))
            if entry is not None:
                depth = float(-entry[0][:, -1].max())
                out[i] = depth if depth > FORCE_CLOSURE_TOL else 0.0
        return out

    def warm_up(self) -> None:
        """Load the compiled bound kernels now rather than inside the first search step."""
        rows = np.arange(min(3, len(self.wrenches)), dtype=np.int64)[None]
        self.bound(rows, rows[0])
        self.refine(rows, rows[0])

    def _set_anchor(self, anchor: np.ndarray) -> None:
        """Cache the anchor hull's binding facets: normals and spanning (slot, edge) indices."""
        key = tuple(int(f) for f in anchor)
        if key == self._anchor_key:
            return
        self._anchor_key = key
        self._learned = np.zeros((0, 6), dtype=np.int64)
        self._directions, self._simplices = FIXED_DIRECTIONS, np.zeros((0, 6), dtype=np.int64)
        sorted_key = tuple(sorted(key))
        entry = self._hull(sorted_key)
        self._hulls = {sorted_key: entry}
        if entry is None:
            return
        normals, self._simplices = self._binding(sorted_key, np.asarray(key), self.transferred_facets)
        self._directions = np.concatenate([normals[: self.max_anchor_directions], FIXED_DIRECTIONS])

    def learn(self, row: np.ndarray) -> int:
        """Add the most binding facets of `row` (slot order of the anchor, evaluated exactly) to the
        transferred set; returns how many facets the set now holds beyond the anchor's own."""
        key = tuple(sorted(int(f) for f in row))
        if key in self._hulls and self._anchor_key is not None:
            new = self._binding(key, np.asarray(row), self.learned_facets)[1]
            self._learned = np.concatenate([self._learned, new])
        return len(self._learned)

    def directions(self, anchor: np.ndarray) -> np.ndarray:
        """Cheap-bound directions for grasps near `anchor`."""
        self._set_anchor(anchor)
        return self._directions

    def bound(self, rows: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Cheap upper bounds on Q for grasps (B, m): support values per face and direction."""
        rows = np.asarray(rows)
        dirs = self.directions(anchor)
        uniq, inverse = np.unique(rows, return_inverse=True)
        inverse = inverse.reshape(rows.shape)
        k = self.wrenches.shape[1]
        support = (self.wrenches[uniq].reshape(-1, 6) @ dirs.T).reshape(len(uniq), k, -1).max(axis=1)  # (U, D)
        return gathered_support_bound(np.ascontiguousarray(support), np.ascontiguousarray(inverse, dtype=np.int64))

    def refine(
        self,
        rows: np.ndarray,
        anchor: np.ndarray,
        decide: np.ndarray | None = None,
        part: str = "all",
        learned_from: int = 0,
    ) -> np.ndarray:
        """Tight upper bounds for grasps (B, m) whose slot s lies near anchor[s] (transferred facets).

        The facets walked, in this order: the learned ones from `learned_from` on (except for
        `part` "rest"), then the anchor's own: all of them ("all"), the `first_facets` most
        binding ("first", the pass over a whole batch), the others ("rest", for the candidates
        that pass left open; the learned ones were walked by "first") or none ("none"). A
        candidate's walk stops once its bound falls below `decide` (default: never); in the
        `descend_parts`, a candidate undecided after `descend_after` facets descends from its
        most binding facet over its own facets (often to its exact Q) before walking on.
        """
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        self._set_anchor(anchor)
        own = {
            "all": slice(None),
            "first": slice(self.first_facets),
            "rest": slice(self.first_facets, None),
            "none": slice(0),
        }[part]
        first = self._learned[learned_from if part != "rest" else len(self._learned) :]
        then = self._simplices[own]
        if not (len(first) or len(then)) or not len(rows):
            return np.full(len(rows), np.inf)
        if decide is None:
            decide = np.full(len(rows), -np.inf)
        descend = self.descend_after if part in self.descend_parts else -1
        return transferred_facet_bounds(
            self.wrenches, rows, first, then, np.asarray(decide, dtype=np.float64), True, descend
        )
