"""A proven upper bound on the best grasp a mesh admits: branch and bound over m-tuples of face sets.

What is bounded (the grasp space and the two objectives):

- A grasp is an unordered m-tuple of DISTINCT level-0 faces, each allowed (where the fingertip
  model fits, when collision checks are on), that passes the run's grasp filter (fingertips that
  do not overlap). Contact i is face i's midpoint p_i with its inward unit normal n_i and a k-edge
  linearised Coulomb cone; its wrenches are `quality.primitive_wrenches` about the hierarchy's
  centre of mass (the torque arm p_i - z in the normalised frame, exactly what the search uses).
- Q is graspkit's L1 quality: the smallest facet offset of the hull of the m k wrenches, 0 unless
  it exceeds `FORCE_CLOSURE_TOL` (force-closed). R is Eq. (1): the mean distance to the centroid.
- ``feasible``: max Q over the grasps with Q > tol and R <= r. ``paper``: max theta of Eq. (2),
  theta = Q - (exp(alpha (R - r)) - 1 where R > r, else 0), over every grasp.

The bound of a tuple of face sets (S_1..S_m): when the origin is inside a grasp's wrench hull, Q
equals min over unit directions v of the hull's support function h(v), and h_grasp(v) = max_i
h_{W_i}(v) <= max_i max_{f in S_i} h_f(v) =: H(v). So for ANY finite set D of unit directions,
min_{v in D} H(v) >= Q of every grasp drawn from the sets (and Q = 0 otherwise). D holds the
signed axes, the 6D sign patterns, well-spread random unit vectors and the binding facet normals of
the seed runs' grasps. A tuple holding at most DESCENT_FACES faces (DESCENT_TOP once it reaches the
top of the search, while the descents of its size class keep pruning) is bounded tighter: every grasp's
wrench hull lies inside the hull of the union of the sets' wrenches, so any support value of that
union, in any direction, bounds each grasp's Q; a descent over the union's facets
(`bounds.facet_descent`, from the direction-set minimiser) finds a low one. R has a lower bound from the sets' bounding spheres (centre c_i, radius
rho_i): for any u_i with |u_i| <= 1 and sum u_i = 0, R >= (1/m) sum_i (u_i . c_i - rho_i |u_i|),
used with u_i from the centres' centroid and with every pair of sets, and R >= R(c) - 2 mean rho. Relaxed in the bound (never
in the leaves, which are evaluated exactly): the contacts' distinctness within one set, the grasp
filter, and the coupling between the contacts' choices (each set maximises each direction alone).
A tuple of at most ENUMERATE grasps, once at the top of the search, is replaced by its grasps, each
bounded alone (exact R, the direction set for its own faces, transferred facets): there only the
grasp filter is relaxed.

The sets are the hierarchy's own: each level-l face belongs to the level-(l+1) face nearest to it
in Eq. (5)'s 6D features with the midpoint weighted 4x (compact sets, for the reach bound), so every level-0
face lies in one set per level; sets with one child are merged into it. Tuples are multisets of
sets (canonical: sorted node ids), so no grasp is met twice; splitting a set that a tuple holds c
times gives its children's c-multisets. Every leaf reached is a real grasp, evaluated with
graspkit's exact Q. The search ends when (open bound - best) / open bound <= gap, or the time
budget runs out, and reports both numbers either way.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.kernels import kernel
from graspkit.quality import FORCE_CLOSURE_TOL, L1Level, fixed_directions, primitive_wrenches
from graspkit.reachability import centroid_reach, penalty
from graspkit.settings import DEFAULTS

#: rounding allowance added to every bound (Qhull's joggle moves facet offsets by ~1e-10)
BOUND_SLACK = 1e-9
#: well-spread random unit directions in the bound's direction set (besides the fixed 76)
RANDOM_DIRECTIONS = 256
#: binding facet normals taken from each seed grasp's hull
SEED_FACETS = 192
#: binding facet normals taken from each leaf evaluated (the directions that disproved it)
LEAF_FACETS = 4
#: the direction set stops growing (by learned facet normals) at this size
MAX_DIRECTIONS = 1500
#: tuples bounded per numpy chunk (memory: chunk x m x |D| float32)
CHUNK = 4096
#: most open nodes kept; past this the search stops and says so (memory)
MAX_OPEN = 3_000_000
#: tuples holding at most this many faces get the union-hull descent on top of the direction-set bound
#: when they are made (a split's children)
DESCENT_FACES = 256
#: larger tuples, up to this many faces, get it once they reach the top of the search (lazily: near the
#: root there are many, and most never reach the top)
DESCENT_TOP = 4096
#: a size class of tuples at the top (faces within one octave: up to DESCENT_FACES, 2x, 4x, ...) keeps its
#: descents while at least this fraction of the recent ones prove their tuple no better than the best;
#: below it those tuples are split instead, which costs less there (octopus at r = 0.33: 2% of the
#: 257-512 face descents pruned, at 530 us each). Descents that prune 13-44% still pay by the bounds
#: they tighten (holyplate and the 69k bunny at r = 0.5, cow at r = 0.33: at 0.2 the first two lost)
TOP_PRUNE_RATE = 0.05
#: weight of one descent in its class's running prune rate (about the last 500 count)
TOP_RATE_MEMORY = 0.002
#: one in this many tuples of a class whose descents stopped is still descended, to keep measuring
TOP_PROBE = 16
#: pivots of one union-hull descent
DESCENT_STEPS = 200
#: weight of the midpoint against the normal when a face joins the nearest coarser face's set: with Eq. (5)'s
#: equal weights, composed over the levels, a set could span most of the object (radius 0.87 on cow), which
#: leaves the reach bound nothing to prune; 4x keeps sets compact (cow r = 0.133: open bound 0.32 against
#: 0.44 after 30 s) and still apart across a thin wall
SET_POSITION_WEIGHT = 4.0
#: tuples of at most this many grasps are enumerated: each grasp bounded by its exact R, the direction set
#: and transferred facets, those that may beat the best kept as leaves
ENUMERATE = 8192
#: leaves of each enumerated batch evaluated at once, highest bounds first (the search's better grasps)
EAGER_LEAVES = 4
#: a batch's children are descended when bounded if there are at most this many (else when they reach the top)
EAGER_DESCENTS = 20_000

OBJECTIVE_TEXT = {
    "feasible": f"max Q_mu over force-closed (Q > {FORCE_CLOSURE_TOL:g}) grasps with R <= r",
    "paper": "max theta = Q_mu - (exp(alpha (R - r)) - 1)_+ of Eq. (2)",
}
GRASP_SPACE = (
    "unordered m-tuples of distinct allowed level-0 faces passing the grasp filter; contacts at face midpoints "
    "with inward normals, k-edge linearised cones, wrenches about the centre of mass (graspkit's Q); R of Eq. (1)"
)
RELAXATIONS = (
    "Q: min over a finite direction set of the max over the sets' faces of each face's support value, and for "
    f"tuples of at most {DESCENT_TOP} faces a support value of the hull of the union of their wrenches found by a "
    "facet descent (distinct faces, grasp filter and the contacts' coupling relaxed; leaves exact)",
    f"tuples of at most {ENUMERATE} grasps: each grasp bounded alone, by its exact R and, for its own faces, the "
    "direction set and facets transferred from the tuple's best-bounded grasp (only the grasp filter relaxed)",
    "R: the largest of three lower bounds from the sets' bounding spheres (two dual bounds, R(centres) - 2 mean radius)",
)


@dataclass(frozen=True)
class Certificate:
    """The outcome: the proven bound, the best grasp met, and what was bounded."""

    upper_bound: float  #: no grasp of the space scores above this (-inf, null in JSON: none can count)
    best: float | None  #: objective of the best grasp met (None: no feasible grasp met)
    gap: float  #: (upper_bound - best) / upper_bound, 0 when proven, 1 with no best
    proven_optimal: bool  #: gap <= the requested gap
    exhausted: bool  #: every node closed: best is the optimum (up to BOUND_SLACK)
    open_nodes: int
    nodes: int  #: tuples bounded
    leaves: int  #: grasps evaluated exactly
    seconds: float
    objective: str
    requested_gap: float
    stopped: str  #: "gap", "exhausted", "time budget" or "open-node limit"
    faces: list[int] | None = None  #: faces of the best grasp (level 0; input file indices in a result)
    seed_best: float | None = None  #: objective of the best seed (default) run's grasp
    grasp_space: str = GRASP_SPACE
    bounded: str = ""
    relaxations: tuple[str, ...] = RELAXATIONS

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["relaxations"] = list(self.relaxations)
        d["upper_bound"] = _none(self.upper_bound)
        return d


@dataclass(frozen=True)
class Step:
    """Anytime progress of the branch and bound."""

    nodes: int
    open_nodes: int
    upper_bound: float
    best: float | None
    gap: float
    seconds: float


def spread_directions(count: int, seed: int = 0) -> np.ndarray:
    """`count` random unit 6D vectors (fixed seed), pushed apart by a few repulsion steps."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((count, 6))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(20):
        g = v @ v.T
        np.fill_diagonal(g, -1.0)
        nearest = np.argmax(g, axis=1)
        v -= 0.1 * v[nearest]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v


def face_support(wrenches: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Per-face support values h_f(v) = max_j w_fj . v, (F, k, 6) x (D, 6) -> (F, D) float32 rounded up."""
    out = np.empty((len(wrenches), len(directions)), dtype=np.float32)
    for lo in range(0, len(wrenches), 8192):
        w = wrenches[lo : lo + 8192]
        h = (w.reshape(-1, 6) @ directions.T).reshape(len(w), w.shape[1], -1).max(axis=1)
        out[lo : lo + 8192] = np.nextafter(h.astype(np.float32), np.float32(np.inf))
    return out


@dataclass
class SetTree:
    """The hierarchy's face sets as a tree over level-0 faces; node f < n_faces is face f itself."""

    n_faces: int
    children: list[np.ndarray]  # per node (internal ones from n_faces on); leaves: empty
    size: np.ndarray  # (N,) allowed level-0 faces in the node
    center: np.ndarray  # (N, 3) bounding-sphere centres of the members' midpoints
    radius: np.ndarray  # (N,)
    root: int
    members: list[np.ndarray] = field(default_factory=list)  # per node: its allowed level-0 faces
    support: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.float32))  # (N, D)

    def is_leaf(self, nodes: np.ndarray) -> np.ndarray:
        return np.asarray(nodes) < self.n_faces


def _set_features(level: Any) -> np.ndarray:
    """Eq. (5)'s 6D features with the midpoint weighted SET_POSITION_WEIGHT times: what a face's set is
    chosen by."""
    return np.hstack([level.midpoints * SET_POSITION_WEIGHT, level.normals])


def set_tree(hierarchy: Hierarchy, allowed: np.ndarray | None) -> SetTree:
    """Compose the levels into a tree: each level-l face's parent is the level-(l+1) face nearest in
    Eq. (5)'s 6D features, the midpoint weighted SET_POSITION_WEIGHT times; empty sets are dropped,
    single-child sets merged into the child."""
    from scipy.spatial import cKDTree

    levels = hierarchy.levels
    n = levels[0].n_faces
    mid = levels[0].midpoints
    ok = np.ones(n, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    children: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * n
    members: list[np.ndarray] = [np.array([f]) for f in range(n)]
    node_of = np.where(ok, np.arange(n), -1)  # the node standing for each face of the current level
    for lv in range(len(levels) - 1):
        parent = cKDTree(_set_features(levels[lv + 1])).query(_set_features(levels[lv]))[1]
        present = np.flatnonzero(node_of >= 0)
        nxt = np.full(levels[lv + 1].n_faces, -1, dtype=np.int64)
        order = present[np.argsort(parent[present], kind="stable")]
        groups = np.split(order, np.flatnonzero(np.diff(parent[order])) + 1) if len(order) else []
        for g in groups:
            kids = node_of[g]
            if len(kids) == 1:
                nxt[parent[g[0]]] = kids[0]
                continue
            nxt[parent[g[0]]] = len(children)
            children.append(kids.astype(np.int64))
            members.append(np.concatenate([members[k] for k in kids]))
        node_of = nxt
    top = node_of[node_of >= 0]
    if len(top) == 1:
        root = int(top[0])
    else:
        root = len(children)
        children.append(top.astype(np.int64))
        members.append(np.concatenate([members[k] for k in top]))
    size = np.array([len(m) for m in members], dtype=np.int64)
    size[:n] = ok
    center = np.empty((len(members), 3))
    radius = np.zeros(len(members))
    center[:n] = mid
    for i in range(n, len(members)):
        p = mid[members[i]]
        c = 0.5 * (p.min(axis=0) + p.max(axis=0))
        center[i], radius[i] = c, np.linalg.norm(p - c, axis=1).max() * (1 + 1e-12) + 1e-15
    members[:n] = [np.array([f]) if ok[f] else np.zeros(0, dtype=np.int64) for f in range(n)]
    return SetTree(n, children, size, center, radius, root, members)


def tree_support(tree: SetTree, face_values: np.ndarray) -> np.ndarray:
    """(N, D) per-node support maxima: faces' own rows, each set the max over its children."""
    out = np.empty((len(tree.children), face_values.shape[1]), dtype=np.float32)
    out[: tree.n_faces] = face_values
    for i in range(tree.n_faces, len(tree.children)):  # children always have smaller ids
        out[i] = out[tree.children[i]].max(axis=0)
    return out


def quality_bound(support: np.ndarray, tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds on Q for tuples of nodes (B, m): min over the directions of the max over the
    tuple's sets, and the direction attaining it (its index)."""
    out = np.empty(len(tuples))
    arg = np.empty(len(tuples), dtype=np.int64)
    for lo in range(0, len(tuples), CHUNK):
        t = tuples[lo : lo + CHUNK]
        h = support[t[:, 0]].copy()
        for j in range(1, t.shape[1]):
            np.maximum(h, support[t[:, j]], out=h)
        arg[lo : lo + CHUNK] = a = h.argmin(axis=1)
        out[lo : lo + CHUNK] = h[np.arange(len(t)), a]
    return out, arg


def union_descent(wrenches: np.ndarray, faces: np.ndarray, start: np.ndarray, decide: float) -> float:
    """An upper bound on Q of every grasp whose faces lie in `faces`: a local minimum of the facet
    offsets of the hull of all their wrenches (`bounds.facet_descent` from `start`), stopped once
    below `decide`. Every grasp's hull lies inside that union's hull, so each support value of the
    union (which is what the descent returns) bounds each grasp's Q."""
    from graspkit.bounds import facet_descent

    pts = np.ascontiguousarray(wrenches[faces].reshape(-1, 6))
    work = np.empty((len(pts) + 15, 6))
    lines = np.empty((2, len(pts)))
    return float(facet_descent(pts, np.ascontiguousarray(start, dtype=np.float64), decide, DESCENT_STEPS, work, lines))


@kernel(
    "int64(int64[::1], int64[::1], boolean[::1], float32[:, ::1], float64[:, ::1], float64, boolean, float64, float64,"
    " float64, float64, float64, int64[::1], int64[:, ::1], float64[::1])"
)
def enumerate_grasps(
    members: np.ndarray,
    offsets: np.ndarray,
    same: np.ndarray,
    support: np.ndarray,
    points: np.ndarray,
    reach: float,
    paper: bool,
    alpha: float,
    scale: float,
    slack: float,
    tol: float,
    above: float,
    order: np.ndarray,
    rows: np.ndarray,
    bounds: np.ndarray,
) -> int:
    """The grasps of one tuple of face sets whose bound may beat `above`, written to rows/bounds.

    Slot i's faces are members[offsets[i]:offsets[i + 1]]; same[i]: slot i holds the same set as
    slot i - 1 (then only index pairs in increasing order: each unordered pair once, distinct
    faces). Each grasp gets its exact R (Eq. 1, from `points`) and the direction-set bound on Q:
    min over the directions d of max over its faces of support[f, d], walked in `order`, the
    direction that ruled out the previous grasp first (moved to the front). A grasp is dropped once
    one direction proves its objective (feasible: Q with R <= reach; paper: theta of Eq. 2, with
    `alpha`; feasible also needs Q > `tol`) <= `above`, with the bounder's `scale` and rounding
    allowance `slack` (`Bounder._value`). Returns how many grasps were written (rows must hold the
    product of the sets' sizes).
    """
    m = offsets.shape[0] - 1
    n_dirs = order.shape[0]
    idx = np.empty(m, dtype=np.int64)
    face = np.empty(m, dtype=np.int64)
    for i in range(m):
        idx[i] = 0
        if offsets[i + 1] <= offsets[i]:
            return 0
    limit = max(above, tol)  # a feasible grasp is force-closed
    count = 0
    while True:
        ok = True
        for i in range(1, m):
            if same[i] and idx[i] <= idx[i - 1]:
                ok = False
                break
        if ok:
            cx, cy, cz = 0.0, 0.0, 0.0
            for i in range(m):
                f = members[offsets[i] + idx[i]]
                for j in range(i):
                    if face[j] == f:  # distinct faces (sets that are not the same are disjoint in the search)
                        ok = False
                face[i] = f
                cx += points[f, 0]
                cy += points[f, 1]
                cz += points[f, 2]
            cx, cy, cz = cx / m, cy / m, cz / m
            r = 0.0
            for i in range(m):
                f = face[i]
                dx, dy, dz = points[f, 0] - cx, points[f, 1] - cy, points[f, 2] - cz
                r += math.sqrt(dx * dx + dy * dy + dz * dz)
            r /= m
            pen = 0.0
            if ok and r > reach + 1e-12:
                if not paper:
                    ok = False
                else:
                    pen = math.expm1(alpha * (r - reach))
        if ok:
            low = np.inf
            for pos in range(n_dirs):
                d = order[pos]
                v = support[face[0], d]
                for i in range(1, m):
                    v = max(v, support[face[i], d])
                q = max(v * scale + slack, 0.0)
                if (paper and q - pen <= above) or (not paper and q <= limit):
                    for back in range(pos, 0, -1):
                        order[back] = order[back - 1]
                    order[0] = d
                    ok = False
                    break
                low = min(low, q)
            if ok:
                for i in range(m):
                    rows[count, i] = face[i]
                bounds[count] = low - pen
                count += 1
        i = m - 1
        while i >= 0:
            idx[i] += 1
            if idx[i] < offsets[i + 1] - offsets[i]:
                break
            idx[i] = 0
            i -= 1
        if i < 0:
            return count


def reach_lower_bound(center: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Lower bounds on Eq. (1)'s R for contacts in balls (B, m, 3), (B, m): the largest of three bounds.

    For |u_i| <= 1 with sum u_i = 0: R = mean |p_i - cbar| >= mean u_i . (p_i - cbar) = mean u_i . p_i
    >= mean (u_i . c_i - rho_i |u_i|). Used with u_i = unit(c_i - mean c) centred and rescaled, and
    with u = +-e_ij on each pair (i, j), averaged over pairs; and R(centres) - 2 mean rho (exact for
    points), since each contact and the centroid move by at most rho_i and mean rho.
    """
    m = center.shape[1]
    d = center - center.mean(axis=1, keepdims=True)
    u = d / np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-300)
    u -= u.mean(axis=1, keepdims=True)
    un = np.linalg.norm(u, axis=2)
    s = 1.0 / np.maximum(1.0, un.max(axis=1, keepdims=True))
    radial = ((u * center).sum(axis=2) * s - radius * un * s).sum(axis=1) / m
    pairs = np.zeros(len(center))
    for i, j in itertools.combinations(range(m), 2):
        pairs += np.maximum(0.0, np.linalg.norm(center[:, i] - center[:, j], axis=1) - radius[:, i] - radius[:, j])
    pairs /= m * (m - 1)
    # |p_i - cbar(p)| >= |c_i - cbar(c)| - rho_i - mean rho (the centroid moves by at most mean rho)
    shifted = centroid_reach(center) - 2.0 * radius.mean(axis=1)
    return np.maximum(np.maximum(np.maximum(radial, pairs), shifted) * (1 - 1e-12) - 1e-12, 0.0)


class Bounder:
    """Bounds and exact values of the objective for tuples of `SetTree` nodes."""

    def __init__(self, tree: SetTree, wrenches: np.ndarray, objective: str, reach: float, alpha: float,
                 scale: float = 1.0, directions: np.ndarray | None = None, descend: bool = True) -> None:  # fmt: skip
        self.tree, self.objective, self.reach, self.alpha = tree, objective, reach, alpha
        self.scale = scale  # 1.0; a test-only tightening (the mutant) below 1
        self.wrenches = wrenches
        self.directions = directions  # the support table's directions (rows of tree.support's columns)
        self.descend = descend

    def _value(self, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        q = np.maximum(q * self.scale + BOUND_SLACK, 0.0)
        if self.objective == "paper":
            return q - penalty(r, self.reach, self.alpha)
        return np.where((r <= self.reach) & (q > FORCE_CLOSURE_TOL), q, -np.inf)

    def bound(self, tuples: np.ndarray, above: float = -np.inf, descend: bool = True,
              faces: int | None = None) -> np.ndarray:  # fmt: skip
        """Upper bound on the objective over every grasp in each tuple of sets; -inf where none can count.

        With `descend`, tuples whose direction-set bound exceeds `above` and that hold at most
        `faces` (default DESCENT_FACES) faces get the tighter union-hull descent (`union_descent`),
        stopped once they are proven <= `above`.
        """
        tuples = np.ascontiguousarray(tuples, dtype=np.int64)
        q, arg = quality_bound(self.tree.support, tuples)
        r = reach_lower_bound(self.tree.center[tuples], self.tree.radius[tuples])
        value = self._value(q, r)
        if not (descend and self.descend) or self.directions is None:
            return value
        todo = np.flatnonzero((value > above) & self.descendable(tuples, faces))
        pen = penalty(r[todo], self.reach, self.alpha) if self.objective == "paper" else np.zeros(len(todo))
        members = self.tree.members
        for b, extra in zip(todo.tolist(), pen.tolist(), strict=True):
            inside = np.concatenate([members[x] for x in tuples[b]])
            decide = (above + extra - BOUND_SLACK) / self.scale if np.isfinite(above) else -np.inf
            q[b] = min(q[b], union_descent(self.wrenches, inside, self.directions[arg[b]], decide))
        value[todo] = self._value(q[todo], r[todo])
        return value

    def descendable(self, tuples: np.ndarray, faces: int | None = None) -> np.ndarray:
        """Tuples the union-hull descent is for: at most `faces` (DESCENT_FACES) faces, not a single grasp (a
        leaf is evaluated exactly instead)."""
        tuples = np.asarray(tuples)
        small = self.tree.size[tuples].sum(axis=1) <= (DESCENT_FACES if faces is None else faces)
        return small & ~self.tree.is_leaf(tuples).all(axis=1) if self.descend else np.zeros(len(tuples), dtype=bool)


def _objective_values(q: np.ndarray, r: np.ndarray, objective: str, reach: float, alpha: float) -> np.ndarray:
    """The objective of exact (Q, R): theta of Eq. (2), or Q where feasible and -inf elsewhere."""
    if objective == "paper":
        return q - penalty(r, reach, alpha)
    return np.where((q > FORCE_CLOSURE_TOL) & (r <= reach), q, -np.inf)


@dataclass
class Space:
    """The grasp space and objective certified: one mesh's hierarchy, the contact model and the masks."""

    hierarchy: Hierarchy
    contacts: int
    mu: float
    edges: int
    reach: float
    alpha: float
    objective: str = DEFAULTS.objective
    allowed: np.ndarray | None = None  # (F0,) bool
    grasp_filter: Callable[[np.ndarray], np.ndarray] | None = None  # level-0 rows (B, m) -> (B,) bool


class BranchAndBound:
    """Best-first branch and bound over multisets of `SetTree` nodes."""

    def __init__(self, space: Space, seeds: list[np.ndarray] | None = None, scale: float = 1.0,
                 directions: np.ndarray | None = None, learn: bool = True, descend: bool = True) -> None:  # fmt: skip
        """`scale` < 1 tightens every bound (the tests' mutant); `directions` replaces the default set;
        `learn`: add the binding facet normals of each new best grasp and of the leaves evaluated to
        the directions (until MAX_DIRECTIONS); `descend`: tighten small tuples' bounds by the
        union-hull descent."""
        p = space
        self.space = p
        level = p.hierarchy.levels[0]
        self.wrenches = primitive_wrenches(level.midpoints, level.normals, p.hierarchy.center, p.mu, p.edges)
        self.exact_q = L1Level(self.wrenches)
        self.midpoints = level.midpoints
        self.tree = set_tree(p.hierarchy, p.allowed)
        self.best, self.best_faces = -np.inf, None
        self.leaves = 0
        seeds = [np.asarray(s, dtype=np.int64) for s in (seeds or [])]
        if directions is None:
            directions = self.directions(seeds)
        self.directions_used = directions
        self.tree.support = tree_support(self.tree, face_support(self.wrenches, directions))
        self.learn = learn
        self._pending: list[np.ndarray] = []  # facet normals waiting to join the directions
        self.bounder = Bounder(self.tree, self.wrenches, p.objective, p.reach, p.alpha, scale, directions, descend)
        self._rows, self._bounds = np.empty((0, p.contacts), dtype=np.int64), np.empty(0)  # enumerate's output
        self._order = np.arange(len(directions))  # enumerate's direction order (move to front)
        self._points = np.ascontiguousarray(self.midpoints, dtype=np.float64)  # enumerate's midpoints
        classes = int(np.ceil(np.log2(DESCENT_TOP / DESCENT_FACES))) + 1 if DESCENT_TOP > DESCENT_FACES else 1
        self._top_rate = np.ones(max(classes, 1))  # per size class, the running prune rate of descents at the top
        self._top_skipped = np.zeros(len(self._top_rate), dtype=np.int64)
        if seeds:
            self.evaluate(np.stack(seeds))
            self._pending = []  # the seeds' facets are in the directions already
        self.seed_best = _none(self.best)

    def directions(self, seeds: list[np.ndarray]) -> np.ndarray:
        """The bound's direction set: fixed, spread and the seed grasps' most binding facet normals."""
        parts = [fixed_directions(), spread_directions(RANDOM_DIRECTIONS)]
        parts += [self.facet_normals(s, SEED_FACETS) for s in seeds]
        return np.ascontiguousarray(np.concatenate(parts))

    def facet_normals(self, grasp: np.ndarray, count: int) -> np.ndarray:
        """Unit normals of the `count` most binding facets (smallest offsets) of a grasp's wrench hull."""
        entry = self.exact_q._hull(tuple(sorted(int(f) for f in grasp)))  # cached when just evaluated
        if entry is None:
            return np.zeros((0, 6))
        eq = entry[0]
        n = eq[np.argsort(-eq[:, -1], kind="stable")[:count], :-1]
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def evaluate(self, rows: np.ndarray) -> np.ndarray:
        """Exact objective of level-0 grasps (B, m); grasps outside the space get -inf. Updates the best."""
        rows = np.asarray(rows, dtype=np.int64)
        p = self.space
        values = np.full(len(rows), -np.inf)
        s = np.sort(rows, axis=1)
        ok = np.all(s[:, 1:] != s[:, :-1], axis=1)
        if p.allowed is not None:
            ok &= p.allowed[rows].all(axis=1)
        if p.grasp_filter is not None and ok.any():
            ok[ok] = np.asarray(p.grasp_filter(rows[ok]), dtype=bool)
        if ok.any():
            q = self.exact_q.evaluate(rows[ok])
            r = centroid_reach(self.midpoints[rows[ok]])
            values[ok] = _objective_values(q, r, p.objective, p.reach, p.alpha)
            self.leaves += int(ok.sum())
        i = int(np.argmax(values)) if len(values) else -1
        if i >= 0 and values[i] > self.best:
            self.best, self.best_faces = float(values[i]), rows[i].copy()
            self._pending.append(self.facet_normals(self.best_faces, SEED_FACETS))
        return values

    def close(self, rows: np.ndarray) -> None:
        """Evaluate leaves exactly (the best may rise) and learn the facets that disproved them: they
        disprove tuples near them too."""
        if not len(rows):
            return
        self.evaluate(rows)
        if self.learn:
            self._pending += [self.facet_normals(t, LEAF_FACETS) for t in rows]
            if sum(map(len, self._pending)) >= 64:
                self.add_directions()

    def add_directions(self) -> None:
        """Add the pending facet normals (new best grasps', leaves') to the directions; bounds met before
        stay valid, only looser than they could now be."""
        extra = np.concatenate(self._pending) if self._pending else np.zeros((0, 6))
        self._pending = []
        if not len(extra) or len(self.directions_used) >= MAX_DIRECTIONS:
            return
        self.directions_used = np.concatenate([self.directions_used, extra])
        more = tree_support(self.tree, face_support(self.wrenches, extra))
        self.tree.support = np.ascontiguousarray(np.concatenate([self.tree.support, more], axis=1))
        self.bounder.directions = self.directions_used
        self._order = np.r_[self._order, np.arange(len(self._order), len(self.directions_used))]

    def children(self, t: np.ndarray) -> np.ndarray:
        """The child tuples of one tuple (sorted node ids): its split set's c-multisets of children."""
        tree = self.tree
        inner = t[~tree.is_leaf(t)]
        h = tree.support[t]
        d = int(np.argmin(h.max(axis=0)))
        binding = t[(h[:, d] == h[:, d].max()) & ~tree.is_leaf(t)]
        pool = binding if len(binding) else inner
        x = int(pool[np.argmax(tree.size[pool])])
        c = int((t == x).sum())
        rest = t[t != x]
        kids = tree.children[x]
        combos = np.array(list(itertools.combinations_with_replacement(range(len(kids)), c)), dtype=np.int64)
        chosen = kids[combos]  # (C, c)
        if c > 1:  # a set chosen j times needs j allowed faces
            keep = np.ones(len(chosen), dtype=bool)
            for j in range(c):
                count = (chosen == chosen[:, j : j + 1]).sum(axis=1)
                keep &= count <= tree.size[chosen[:, j]]
            chosen = chosen[keep]
        out = np.concatenate([np.broadcast_to(rest, (len(chosen), len(rest))), chosen], axis=1)
        return np.sort(out, axis=1)

    def _top_descents(self, tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which tuples at the top get their descent (their size class's recent prune rate is at least
        TOP_PRUNE_RATE, or it is their class's probe), and each one's size class."""
        faces = self.tree.size[tuples].sum(axis=1)
        size = np.maximum(0, np.ceil(np.log2(np.maximum(faces, 1) / DESCENT_FACES))).astype(np.int64)
        size = np.minimum(size, len(self._top_rate) - 1)
        go = self._top_rate[size] >= TOP_PRUNE_RATE
        for i in np.flatnonzero(~go).tolist():
            self._top_skipped[size[i]] += 1
            go[i] = self._top_skipped[size[i]] % TOP_PROBE == 0
        return go, size

    def _learn_top(self, size: np.ndarray, pruned: np.ndarray) -> None:
        """Move each size class's running prune rate toward the outcomes of its descents."""
        for c, p in zip(size.tolist(), pruned.tolist(), strict=True):
            self._top_rate[c] += TOP_RATE_MEMORY * (float(p) - self._top_rate[c])

    def grasp_count(self, tuples: np.ndarray) -> np.ndarray:
        """How many m-tuples of faces each tuple of sets holds (an upper bound on its distinct grasps)."""
        return np.prod(self.tree.size[tuples].astype(np.float64), axis=1)

    def enumerate(self, tuples: np.ndarray, above: float) -> tuple[np.ndarray, np.ndarray]:
        """Every grasp of small tuples of sets that may beat `above`, and its upper bound.

        A tuple's grasps are its sets' products (distinct faces; a set held twice gives each pair
        once), each bounded on its own, so the contacts' coupling is no longer relaxed: R exactly and
        Q by the direction set (`enumerate_grasps`), then by facets transferred from the tuple's most
        promising grasp (`L1Level.refine`, with its descent). Returns sorted face rows (G, m),
        leaves of the search, and their bounds."""
        m = tuples.shape[1]
        p, b = self.space, self.bounder
        out_rows, out_bounds = [], []
        for t in tuples:
            lists = [self.tree.members[x] for x in t]
            need = int(np.prod([len(f) for f in lists]))
            if len(self._rows) < need:
                self._rows, self._bounds = np.empty((need, m), dtype=np.int64), np.empty(need)
            same = np.r_[False, t[1:] == t[:-1]]
            offsets = np.cumsum([0] + [len(f) for f in lists])
            faces = np.concatenate(lists).astype(np.int64)
            n = enumerate_grasps(faces, offsets, same, self.tree.support, self._points, p.reach, p.objective == "paper",
                                 p.alpha, b.scale, BOUND_SLACK, FORCE_CLOSURE_TOL, above, self._order, self._rows,
                                 self._bounds)  # fmt: skip
            if not n:
                continue
            g, value = self._rows[:n].copy(), self._bounds[:n].copy()
            r = centroid_reach(self.midpoints[g])
            pen = penalty(r, p.reach, p.alpha) if p.objective == "paper" else 0.0
            decide = np.broadcast_to((above + pen - BOUND_SLACK) / b.scale, (n,)).astype(np.float64)
            q = self.exact_q.refine(g, g[int(np.argmax(value))], decide)
            value = np.minimum(value, b._value(q, r))
            live = np.flatnonzero(value > above)
            out_rows.append(np.sort(g[live], axis=1))
            out_bounds.append(value[live])
        if not out_rows:
            return np.zeros((0, m), dtype=np.int64), np.zeros(0)
        return np.concatenate(out_rows), np.concatenate(out_bounds)

    def run(self, gap: float = 0.01, time_budget: float | None = None, progress: Callable[[Step], None] | None = None,
            batch: int = 64, every: float = 1.0, clock: Callable[[], float] = time.perf_counter) -> Certificate:  # fmt: skip
        """Search until the gap is at most `gap` (or every node is closed) or `time_budget` seconds of
        `clock` pass."""
        t0 = clock()
        m = self.space.contacts
        heap: list[tuple[float, int, tuple[int, ...], bool]] = []
        self.open = heap  # (-bound, order, tuple, tightened) of the open nodes, a heap: what is left to prove
        counter = itertools.count()
        root = np.full((1, m), self.tree.root, dtype=np.int64)
        nodes = 1
        stopped = "exhausted"
        if self.tree.size[self.tree.root] >= m:
            b = float(self.bounder.bound(root)[0])
            if b > self.best + BOUND_SLACK:
                heapq.heappush(heap, (-b, next(counter), tuple(root[0].tolist()), True))
        last = t0

        def state() -> tuple[float, float]:
            top = -heap[0][0] if heap else -np.inf
            upper = max(top, self.best)
            return upper, _gap(upper, self.best)

        while heap:
            upper, g = state()
            if g <= gap:
                stopped = "gap"
                break
            now = clock()
            if time_budget is not None and now - t0 >= time_budget:
                stopped = "time budget"
                break
            if len(heap) > MAX_OPEN:
                stopped = "open-node limit"
                break
            if progress is not None and now - last >= every:
                last = now
                progress(Step(nodes, len(heap), upper, _none(self.best), g, now - t0))
            popped, parent_bounds, fresh, fresh_bounds = [], [], [], []
            while heap and len(popped) + len(fresh) < batch:
                nb, _, t, tightened = heapq.heappop(heap)
                if -nb <= self.best + BOUND_SLACK:
                    continue
                if tightened:
                    popped.append(t)
                    parent_bounds.append(-nb)
                else:
                    fresh.append(t)
                    fresh_bounds.append(-nb)
            if fresh:  # the union-hull descent, for the tuples that reached the top only (lazily)
                arr, bounds = np.array(fresh, dtype=np.int64), np.array(fresh_bounds)
                go, size = self._top_descents(arr)
                if go.any():
                    low = self.bounder.bound(arr[go], self.best + BOUND_SLACK, faces=DESCENT_TOP)
                    bounds[go] = np.minimum(low, bounds[go])
                    self._learn_top(size[go], bounds[go] <= self.best + BOUND_SLACK)
                for b, t in zip(bounds.tolist(), fresh, strict=True):  # the others are split when popped
                    if b > self.best + BOUND_SLACK:
                        heapq.heappush(heap, (-b, next(counter), t, True))
            if not popped:
                continue
            arr = np.array(popped, dtype=np.int64)
            leaf = self.tree.is_leaf(arr).all(axis=1)
            if leaf.any():
                self.close(arr[leaf])
            few = ~leaf & (self.grasp_count(arr) <= ENUMERATE)
            if few.any():  # small tuples at the top: their grasps, each bounded alone, become leaves
                rows, leaf_bounds = self.enumerate(arr[few], self.best + BOUND_SLACK)
                nodes += len(rows)
                now = np.argsort(-leaf_bounds, kind="stable")[:EAGER_LEAVES]
                self.close(rows[now])
                later = np.setdiff1d(np.arange(len(rows)), now)
                for b, t in zip(leaf_bounds[later].tolist(), rows[later].tolist(), strict=True):
                    if b > self.best + BOUND_SLACK:
                        heapq.heappush(heap, (-b, next(counter), tuple(t), True))
            inner, above = arr[~leaf & ~few], np.asarray(parent_bounds)[~leaf & ~few]
            if not len(inner):
                continue
            split = [self.children(t) for t in inner]
            kids = np.concatenate(split)
            nodes += len(kids)
            # a child's grasps are its parent's: the parent's bound holds for it too
            above = np.repeat(above, [len(k) for k in split])
            # children are descended now, unless a split made very many (a coarse set's multisets): those
            # wait until they reach the top of the heap
            eager = len(kids) <= EAGER_DESCENTS
            bounds = np.minimum(self.bounder.bound(kids, self.best + BOUND_SLACK, descend=eager), above)
            keep = np.flatnonzero(bounds > self.best + BOUND_SLACK)
            lazy = self.bounder.descendable(kids[keep], DESCENT_TOP)  # descended when at the top
            if eager:
                lazy &= ~self.bounder.descendable(kids[keep])
            done = ~lazy
            for b, t, d in zip(bounds[keep].tolist(), kids[keep].tolist(), done.tolist(), strict=True):
                heapq.heappush(heap, (-b, next(counter), tuple(t), d))
        upper, g = state()
        exhausted = not heap or -heap[0][0] <= self.best + BOUND_SLACK  # nothing open can beat the best
        if exhausted:
            stopped = "exhausted"
        seconds = clock() - t0
        if progress is not None:
            progress(Step(nodes, len(heap), upper, _none(self.best), g, seconds))
        return Certificate(
            upper_bound=float(upper),
            best=_none(self.best),
            gap=float(g),
            proven_optimal=bool(g <= gap),
            exhausted=exhausted,
            open_nodes=len(heap),
            nodes=nodes,
            leaves=self.leaves,
            seconds=seconds,
            objective=self.space.objective,
            requested_gap=float(gap),
            stopped=stopped,
            faces=None if self.best_faces is None else [int(f) for f in self.best_faces],
            seed_best=self.seed_best,
            bounded=OBJECTIVE_TEXT[self.space.objective],
        )


def _none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _gap(upper: float, best: float) -> float:
    """(upper - best) / |upper|; 0 when nothing open exceeds the best, 1 with no best grasp."""
    if not np.isfinite(best):
        return 0.0 if upper == -np.inf else 1.0
    if upper <= best:
        return 0.0
    return float((upper - best) / max(abs(upper), 1e-300))


def certify(
    source: Any = None,
    settings: Any = None,
    *,
    gap: float = 0.01,
    time_budget: float | None = None,
    progress: Callable[[Step], None] | None = None,
    log: Callable[[str], None] | None = None,
    name: str | None = None,
    clock: Callable[[], float] | None = None,
    **changes: Any,
) -> Any:
    """Certify the best grasp of a mesh: a default run (`settings.restarts` starts) seeds a branch and
    bound that proves an upper bound on the objective; returns `synthesize`'s `Result` with
    ``doc["certificate"]`` (`Certificate.as_dict`) and, if it beat the seed runs, the best grasp met.

    `gap`: stop once (bound - best) / bound <= gap; `time_budget`: seconds of branch and bound
    (after the seed runs); `progress(Step)` about once a second; `clock`: what the budget and the
    certificate's seconds count (wall time, `time.perf_counter`, unless given: `time.process_time`
    counts this process's CPU time, which other jobs on a shared machine do not shorten). Only the
    L1 quality and the centroid reachability (Eq. 1) are bounded; other strategies are a
    GraspkitError.
    """
    import math

    from graspkit import api, restarts
    from graspkit.errors import GraspkitError
    from graspkit.multilevel import LevelRecord, Run
    from graspkit.settings import Settings, strategy_name

    s = (settings or Settings()).replace(**changes)
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not (0.0 <= gap < 1.0):
        raise GraspkitError("gap", f"must be a number in [0, 1), got {gap!r}")
    if time_budget is not None and (
        isinstance(time_budget, bool) or not isinstance(time_budget, int | float) or not math.isfinite(time_budget)
        or time_budget <= 0
    ):  # fmt: skip
        raise GraspkitError("time_budget", f"must be a finite number of seconds > 0, got {time_budget!r}")
    for attr, want in (("quality", "l1"), ("reachability", "centroid")):
        if strategy_name(getattr(s, attr)) != want:
            raise GraspkitError(
                attr, f"certify bounds only the {want!r} {attr}, got {strategy_name(getattr(s, attr))!r}"
            )
    if s.time_budget is not None:
        raise GraspkitError("time_budget", "certify's time budget is its own keyword (the seed runs use restarts)")
    if clock is not None and not callable(clock):
        raise GraspkitError("clock", f"must be a function returning seconds (e.g. time.process_time), got {clock!r}")
    prep = api.prepare(api.default_mesh() if source is None else source, s, log, name)
    t0 = time.perf_counter()
    tasks = [t for i in range(s.restarts) for t in prep.tasks(i)]
    try:
        runs = restarts.run_all(prep.problem, tasks, s.workers or restarts.default_workers(len(tasks)))
    except GraspkitError:
        raise
    except Exception as exc:  # a strategy failed in the seed runs: the one-line error synthesize gives
        raise GraspkitError(prep.path, f"seed run failed: {type(exc).__name__}: {exc}") from exc
    t1 = time.perf_counter()
    feas = prep.feas
    space = Space(
        prep.hierarchy, s.contacts, s.mu, s.cone_edges, s.reach, s.alpha, s.objective,
        allowed=None if feas is None else feas.allowed[0],
        grasp_filter=None if feas is None else (lambda rows: feas.grasp_filter(0, rows)),
    )  # fmt: skip
    bb = BranchAndBound(space, [r.faces for r in runs])
    if log is not None:
        log(f"graspkit: certify: {prep.path}: {len(bb.tree.children) - bb.tree.n_faces} face sets over "
            f"{int(bb.tree.size[bb.tree.root])} allowed faces, {len(bb.directions_used)} directions; seed best "
            f"{_text(bb.best)}")  # fmt: skip
    cert = bb.run(gap, time_budget, progress, clock=clock or time.perf_counter)
    if bb.best_faces is not None and not any(
        sorted(np.asarray(r.faces).tolist()) == sorted(bb.best_faces.tolist()) for r in runs
    ):
        f = bb.best_faces
        q = float(bb.exact_q.evaluate(f[None])[0])
        r = float(centroid_reach(bb.midpoints[f][None])[0])
        theta = float(_objective_values(np.array([q]), np.array([r]), "paper", s.reach, s.alpha)[0])
        objective = theta if s.objective == "paper" else q
        met = LevelRecord(0, len(bb.midpoints), f.tolist(), f.tolist(), 0, 1, 1, objective, q, r, [f.tolist()],
                          cert.seconds)  # fmt: skip
        run = Run(s.seed, f.tolist(), f, objective, q, r, levels=[met])  # the branch and bound's leaf, on level 0
        run.feasible = prep.problem.feasible(q, r)
        runs = [run, *runs]
    timings = {**api._timings(prep), "search_s": t1 - t0, "certify_s": cert.seconds}
    res = api.finish(prep, runs, timings, method="certify", gap=gap, certify_time_budget=time_budget)
    res.doc["certificate"] = cert.as_dict()
    if cert.faces is not None and prep.model.source_faces is not None:  # input file indices, as the grasp's
        res.doc["certificate"]["faces"] = prep.model.source_faces[cert.faces].tolist()
    return res


def _text(x: float) -> str:
    return f"{x:.4f}" if np.isfinite(x) else "none"
