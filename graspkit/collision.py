"""Fingertip collision checking with python-fcl: which faces a fingertip can touch.

The fingertip model
-------------------
A sphere of radius r touching the surface from outside at the contact p: centred at
c = p + r u, with u the outward unit normal. Optionally a capsule: the same sphere swept back
along u by a length L (a phalanx behind the tip), i.e. the segment [c, c + L u] thickened by r.
For the object check the fingertip is shrunk by a small tolerance (default 5% of r) so that the
contact itself, at distance r from c, does not count as a collision; intrusions shallower than the
tolerance (scan noise, tessellation of curved surfaces) are ignored with it.

What is checked
---------------
- Contact feasibility: the shrunk fingertip at a level-0 face (its midpoint and normal) must not
  collide with the fcl BVH of the original (level-0) mesh. Done once per face and cached. The
  fingertip poses are computed in numpy and a single fcl object is moved through them (python-fcl
  has no batched query). Because that loop costs ~0.1 ms per face, a vectorised prefilter first
  settles the faces whose answer is already proven by exact point-to-mesh distances of points on
  the fingertip axis (Open3D's raycasting scene): an axis point closer than the shrunk radius
  proves a collision; a lower bound of the distance along the whole axis above it proves none.
  Only the undecided remainder (a thin band near the threshold) goes to fcl; the verdicts match
  fcl on every face (`collides(prefilter=False)`; the tests and the benchmark compare them).
- Fingertip-fingertip: two fingertips of a grasp must not overlap, i.e. the distance between their
  segments (centres for spheres) must be at least 2 r (full radius, no tolerance: no contact is
  shared between fingers). Pure numpy, vectorised over candidate grasps; used as the search's
  grasp filter on every level, and starts are resampled until they pass (`FilteredInitializer`).
  The climber keeps its current grasp even when the filter rejects it, so a grasp matched down
  from a coarser level can in rare cases end with overlapping fingertips; the result flags it
  (`collision_free`).
- Clearance: for the reported grasp, the fcl distance from each shrunk fingertip to the object
  (> 0 when feasible; a contact on a clear, flat patch has clearance = tolerance), or minus the
  deepest penetration when it collides.

How coarse levels use the original-mesh check (the decision)
------------------------------------------------------------
A coarse face is *not* checked by placing a fingertip at its own midpoint: decimation moves coarse
surfaces off the original by more than the tolerance (chords sink into convex parts, bridges float
over creases), so such a check would reject good convex regions and accept narrow creases.
Instead each level-0 face is assigned to the coarse face nearest to it in the 6D
(normalised midpoint, normal) space of Eq. (5), the same metric the search uses to carry grasps
down. A coarse face is feasible when at least half of the area of the level-0 faces it represents
is feasible on level 0; a coarse face that represents no level-0 face takes the verdict of its own
6D-nearest level-0 face. So a coarse face is allowed only if most of the original surface it
stands for can take a fingertip, coarse levels cost no fcl queries, and since matching down is
restricted to allowed faces, every level-0 contact the search returns passed the fcl check itself.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy, Level
from graspkit.mesh import face_areas, face_normals
from graspkit.settings import FINGER_RADIUS

#: default fingertip radius in normalised units (the farthest vertex is at distance 1), declared with the settings
DEFAULT_RADIUS = FINGER_RADIUS
#: default shrink of the fingertip for the object check, as a fraction of its radius
DEFAULT_TOLERANCE = 0.05
#: a coarse face is feasible when at least this fraction of its level-0 area is feasible
COARSE_FRACTION = 0.5
#: seconds a `Level0Check` waits for its child beyond the hierarchy's build before checking in-process
LEVEL0_WAIT = 300.0
#: most contacts left open by the prefilter that get an fcl model of only the triangles near them
LOCAL_QUERIES = 2000


@dataclass(frozen=True)
class Fingertip:
    """A spherical (length 0) or capsule fingertip, in normalised units."""

    radius: float
    length: float = 0.0
    tolerance: float | None = None  # shrink for the object check; None: DEFAULT_TOLERANCE * radius

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"fingertip radius must be positive and finite, got {self.radius}")
        if not (np.isfinite(self.length) and self.length >= 0):
            raise ValueError(f"fingertip length must be non-negative and finite, got {self.length}")
        if not 0 <= self.shrink < self.radius:
            raise ValueError(f"tolerance must be in [0, radius), got {self.shrink}")

    @property
    def shrink(self) -> float:
        return DEFAULT_TOLERANCE * self.radius if self.tolerance is None else float(self.tolerance)

    @property
    def kind(self) -> str:
        return "capsule" if self.length > 0 else "sphere"

    def describe(self, scale: float = 1.0) -> dict[str, Any]:
        """The model for the JSON result, in input units (`scale` input units per normalised unit)."""
        return {
            "shape": self.kind,
            "radius": self.radius * scale,
            "length": self.length * scale,
            "tolerance": self.shrink * scale,
            "radius_normalised": self.radius,
            "length_normalised": self.length,
        }


# ---------------------------------------------------------------- pure numpy core


def fingertip_segments(
    points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip
) -> tuple[np.ndarray, np.ndarray]:
    """Axis ends (tip centre c = p + r u, back end c + L u) of fingertips at contacts, (N, 3) each."""
    out = -np.asarray(inward_normals, dtype=np.float64)
    tip = np.asarray(points, dtype=np.float64) + finger.radius * out
    return tip, tip + finger.length * out


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance between segments [p0, p1] and [q0, q1], broadcast over leading axes (..., 3).

    Closest points by minimising over the two segment parameters (clamped to [0, 1]); degenerate
    segments (points) and parallel segments are handled.
    """
    d1, d2, w = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    b = np.einsum("...i,...i", d1, d2)
    c = np.einsum("...i,...i", d1, w)
    f = np.einsum("...i,...i", d2, w)
    eps = 1e-18
    safe_a, safe_e = np.where(a > eps, a, 1.0), np.where(e > eps, e, 1.0)
    denom = a * e - b * b
    # s on the first segment: unconstrained optimum for non-parallel segments, else 0
    s = np.where(
        denom > eps * np.maximum(a * e, eps), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0, 1), 0.0
    )
    s = np.where(a > eps, s, 0.0)
    s = np.where((e <= eps) & (a > eps), np.clip(-c / safe_a, 0.0, 1.0), s)  # second segment is a point
    t = np.where(e > eps, (b * s + f) / safe_e, 0.0)
    # clamp t and recompute s for the clamped t
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where((t != t_c) & (a > eps), np.clip((b * t_c - c) / safe_a, 0.0, 1.0), s)
    t = t_c
    gap = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.linalg.norm(gap, axis=-1)


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points (N, 3) to the segment [a, b] (a point when a == b): (N,)."""
    d = b - a
    rel = points - a
    length2 = float(d @ d)
    if length2 > 0.0:
        t = np.clip(rel @ (d / length2), 0.0, 1.0)
        rel = rel - t[:, None] * d
    return np.sqrt(np.einsum("ij,ij->i", rel, rel))


def pairwise_gap(tips: np.ndarray, backs: np.ndarray, rows: np.ndarray, radius: float) -> np.ndarray:
    """Smallest surface separation between the fingertips of each grasp, (P, m) rows -> (P,).

    Negative means two fingertips overlap. For spheres it is |c_i - c_j| - 2 r.
    """
    rows = np.asarray(rows, dtype=np.int64)
    m = rows.shape[1]
    gap = np.full(len(rows), np.inf)
    for i in range(m):
        for j in range(i + 1, m):
            a, b = rows[:, i], rows[:, j]
            d = segment_distance(tips[a], backs[a], tips[b], backs[b])
            gap = np.minimum(gap, d - 2.0 * radius)
    return gap


def coarse_feasible(
    level0_features: np.ndarray,
    level0_feasible: np.ndarray,
    level0_area: np.ndarray,
    coarse_features: np.ndarray,
    fraction: float = COARSE_FRACTION,
) -> np.ndarray:
    """The coarse-level rule of the module docstring: (F_l,) bool from level-0 verdicts.

    Each level-0 face is represented by its 6D-nearest coarse face; a coarse face is feasible
    when the feasible share of its represented area is >= `fraction`; a coarse face representing
    nothing takes the verdict of its own 6D-nearest level-0 face.
    """
    from scipy.spatial import cKDTree

    n = len(coarse_features)
    _, rep = cKDTree(coarse_features).query(level0_features, k=1, workers=-1)  # exact on every core
    ok = np.asarray(level0_feasible, dtype=bool)
    total = np.bincount(rep, weights=level0_area, minlength=n)
    good = np.bincount(rep, weights=level0_area * ok, minlength=n)
    out = good >= fraction * total
    empty = np.flatnonzero(total <= 0)
    if len(empty):
        _, near = cKDTree(level0_features).query(coarse_features[empty], k=1)
        out[empty] = ok[near]
    return out


def axis_samples(tips: np.ndarray, backs: np.ndarray, rho: float, spacing: float = 1.0) -> tuple[np.ndarray, float]:
    """Evenly spaced points along each fingertip axis, at most `spacing` * rho apart: (N, k, 3) and their spacing."""
    length = float(np.linalg.norm(backs[0] - tips[0])) if len(tips) else 0.0
    k = 1 if length == 0 else int(np.ceil(length / (spacing * rho))) + 1
    s = np.linspace(0.0, 1.0, k) if k > 1 else np.zeros(1)
    pts = tips[:, None, :] + s[None, :, None] * (backs - tips)[:, None, :]
    return pts, (length / (k - 1) if k > 1 else 0.0)


def sure_verdicts(distances: np.ndarray, rho: float, step: float, eps: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """(decided, collides) from exact mesh distances d (N, k) of axis samples `step` apart.

    An axis point nearer than rho to the mesh proves a collision (its rho-ball is inside the
    capsule). The distance to the mesh is 1-Lipschitz, so along the axis piece between samples i
    and i + 1 it is at least (d_i + d_{i+1} - step) / 2; when that exceeds rho for every piece (or
    d_0 > rho for a sphere) no capsule point touches the mesh. `eps` absorbs the float32 rounding
    of the distance query; what lies in between is left to fcl.
    """
    hit = distances.min(axis=1) < rho - eps
    if distances.shape[1] > 1:
        low = 0.5 * (distances[:, 1:] + distances[:, :-1] - step)
    else:
        low = distances
    clear = low.min(axis=1) > rho + eps
    return hit | clear, hit


class PairFilter:
    """The search's grasp filter: rejects grasps whose fingertips overlap (numpy, picklable)."""

    def __init__(self, hierarchy: Hierarchy, finger: Fingertip) -> None:
        self.radius = finger.radius
        self.segments = [fingertip_segments(lv.midpoints, lv.normals, finger) for lv in hierarchy.levels]

    def gap(self, level: int, rows: np.ndarray) -> np.ndarray:
        tips, backs = self.segments[level]
        return pairwise_gap(tips, backs, np.atleast_2d(rows), self.radius)

    def __call__(self, level: int, rows: np.ndarray) -> np.ndarray:
        return self.gap(level, rows) >= 0.0


class FilteredInitializer:
    """Wraps an initialiser so that its starts also pass the grasp filter (resampling)."""

    def __init__(self, inner: Any, attempts: int = 200) -> None:
        self.inner, self.attempts = inner, attempts
        self.description = getattr(inner, "description", "")

    def __call__(self, level: Level, contacts: int, rng: np.random.Generator, objective: Any) -> np.ndarray:
        starts = np.atleast_2d(self.inner(level, contacts, rng, objective))
        check = getattr(objective, "grasp_filter", None)
        if check is None:
            return starts
        for _ in range(self.attempts):
            ok = np.asarray(check(starts), dtype=bool)
            if ok.all():
                break
            fresh = np.atleast_2d(self.inner(level, contacts, rng, objective))[: len(starts)]
            if len(fresh) < len(starts) or np.array_equal(fresh[~ok], starts[~ok]):
                break  # a deterministic initialiser: resampling cannot help; the climb must move
            starts = np.where(ok[:, None], starts, fresh)
        return starts


# ---------------------------------------------------------------- fcl edge


def _rotation_to(u: np.ndarray) -> np.ndarray:
    """A rotation matrix taking +z to the unit vector u (Rodrigues about z x u)."""
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, u), float(u @ z)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def near_faces(
    centroids: np.ndarray, radii: np.ndarray, tips: np.ndarray, backs: np.ndarray, reach: float
) -> np.ndarray:
    """(F,) True for the triangles (centroids, bounding radii about them) that may come within
    `reach` of a fingertip axis [tip, back]: every triangle point within `reach` of an axis is in.

    A shrunk fingertip is `shrink` from its own contact face, so with `reach` the fingertip
    radius no other triangle can be nearer than that face or touch it: fcl's collisions and
    distances against these triangles equal those against the whole mesh.
    """
    near = np.zeros(len(centroids), dtype=bool)
    if len(tips) <= 8:
        for tip, back in zip(tips, backs, strict=True):
            near |= point_segment_distance(centroids, tip, back) - radii <= reach
        return near
    from scipy.spatial import cKDTree

    mid, half = 0.5 * (tips + backs), 0.5 * np.linalg.norm(backs - tips, axis=1)
    slack = float(radii.max()) * (1.0 + 1e-9) + 1e-12
    for i, rows in enumerate(cKDTree(centroids).query_ball_point(mid, half + reach + slack)):
        rows = np.asarray(rows, dtype=np.int64)
        if len(rows):
            d = segment_distance(centroids[rows], centroids[rows], tips[i][None], backs[i][None])
            near[rows[d - radii[rows] <= reach]] = True
    return near


class ObjectModel:
    """The level-0 mesh as an fcl BVH (built when first queried), queried by fingertips placed at contacts."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        import fcl

        self._fcl = fcl
        self._vertices, self._faces = np.asarray(vertices), np.asarray(faces)
        self._object: Any = None
        self._scene: Any = None
        self.fcl_queries = 0  # fcl queries made by the last `collides`

    @property
    def built(self) -> bool:
        """Whether the BVH of the whole mesh exists (queries after the first cost no build)."""
        return self._object is not None

    @property
    def object(self) -> Any:
        """The fcl collision object of the whole mesh."""
        if self._object is None:
            fcl = self._fcl
            bvh = fcl.BVHModel()
            bvh.beginModel(len(self._vertices), len(self._faces))
            bvh.addSubModel(
                np.ascontiguousarray(self._vertices, dtype=np.float64),
                np.ascontiguousarray(self._faces, dtype=np.int32),
            )
            bvh.endModel()
            self._object = fcl.CollisionObject(bvh, fcl.Transform())
        return self._object

    def local(self, points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip) -> ObjectModel:
        """A model of just the triangles that can matter to fingertips at these contacts
        (`near_faces`: same collisions and distances), or this one when most of them can."""
        corners = self._vertices[self._faces]
        centroids = corners.mean(axis=1)
        radii = np.linalg.norm(corners - centroids[:, None], axis=2).max(axis=1)
        tips, backs = fingertip_segments(points, inward_normals, finger)
        near = near_faces(centroids, radii, tips, backs, finger.radius * (1.0 + 1e-9) + 1e-12)
        if self.built or near.mean() > 0.5:
            return self
        used, inverse = np.unique(self._faces[near], return_inverse=True)
        return ObjectModel(self._vertices[used], inverse.reshape(-1, 3))

    def _fingertip(self, finger: Fingertip) -> Any:
        fcl = self._fcl
        r = finger.radius - finger.shrink
        geom = fcl.Capsule(r, finger.length) if finger.length > 0 else fcl.Sphere(r)
        return fcl.CollisionObject(geom, fcl.Transform())

    def _poses(self, points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip) -> list[Any]:
        """fcl transforms of the fingertip geometry (a capsule is centred on its axis' midpoint)."""
        tip, back = fingertip_segments(points, inward_normals, finger)
        if finger.length == 0:
            return list(tip)
        centre = 0.5 * (tip + back)
        out = -np.asarray(inward_normals, dtype=np.float64)
        return [self._fcl.Transform(_rotation_to(u), c) for u, c in zip(out, centre, strict=True)]

    def _place(self, obj: Any, pose: Any) -> None:
        if isinstance(pose, np.ndarray):
            obj.setTranslation(pose)
        else:
            obj.setTransform(pose)

    def distances(self, query: np.ndarray) -> np.ndarray:
        """Exact unsigned distances of points (Q, 3) to the mesh (Open3D's raycasting scene, float32)."""
        if self._scene is None:
            from graspkit._open3d import import_open3d

            o3d = import_open3d()
            self._scene = o3d.t.geometry.RaycastingScene()
            self._scene.add_triangles(self._vertices.astype(np.float32), self._faces.astype(np.uint32))
        q = np.ascontiguousarray(query, dtype=np.float32)
        return self._scene.compute_distance(q).numpy().astype(np.float64)

    def collides(
        self, points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip, prefilter: bool = True
    ) -> np.ndarray:
        """(N,) True where the shrunk fingertip at the contact collides with the object.

        With `prefilter`, contacts whose verdict is already proven by exact point-to-mesh
        distances (`sure_verdicts`) skip fcl; the rest, and all of them without it, are fcl queries.
        """
        points, inward_normals = np.asarray(points, dtype=np.float64), np.asarray(inward_normals, dtype=np.float64)
        out = np.zeros(len(points), dtype=bool)
        todo = np.arange(len(points))
        if prefilter and len(points):
            rho = finger.radius - finger.shrink
            samples, step = axis_samples(*fingertip_segments(points, inward_normals, finger), rho)
            dist = self.distances(samples.reshape(-1, 3)).reshape(len(points), -1)
            decided, hit = sure_verdicts(dist, rho, step)
            out[decided] = hit[decided]
            todo = np.flatnonzero(~decided)
        self.fcl_queries = len(todo)
        if len(todo):
            # the few contacts the prefilter leaves open need only the triangles near them
            local = prefilter and not self.built and len(todo) <= LOCAL_QUERIES
            model = self.local(points[todo], inward_normals[todo], finger) if local else self
            out[todo] = model._fcl_collides(points[todo], inward_normals[todo], finger)
        return out

    def _fcl_collides(self, points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip) -> np.ndarray:
        fcl = self._fcl
        tipobj, request = self._fingertip(finger), fcl.CollisionRequest()
        out = np.zeros(len(points), dtype=bool)
        for i, pose in enumerate(self._poses(points, inward_normals, finger)):
            self._place(tipobj, pose)
            out[i] = fcl.collide(tipobj, self.object, request, fcl.CollisionResult()) > 0
        return out

    def clearance(self, points: np.ndarray, inward_normals: np.ndarray, finger: Fingertip) -> np.ndarray:
        """(N,) fcl distance of each shrunk fingertip to the object; minus the deepest penetration if it collides."""
        fcl = self._fcl
        tipobj = self._fingertip(finger)
        out = np.empty(len(points))
        contact_req = fcl.CollisionRequest(num_max_contacts=1000, enable_contact=True)
        for i, pose in enumerate(self._poses(points, inward_normals, finger)):
            self._place(tipobj, pose)
            hit = fcl.CollisionResult()
            if fcl.collide(tipobj, self.object, contact_req, hit) > 0:
                out[i] = -max((abs(c.penetration_depth) for c in hit.contacts), default=0.0)
            else:
                out[i] = fcl.distance(tipobj, self.object, fcl.DistanceRequest(), fcl.DistanceResult())
        return out


@dataclass
class Feasibility:
    """Per-level allowed-face masks and the grasp filter for `multilevel.Problem`; `model` (the
    fcl object, for the clearances of returned grasps) is built when first needed."""

    finger: Fingertip
    allowed: list[np.ndarray]
    grasp_filter: PairFilter
    level0: tuple[np.ndarray, np.ndarray]  # (vertices, faces) of level 0
    seconds: list[float]
    cached: bool = False  # the masks came from the on-disk cache
    _model: ObjectModel | None = None

    _spheres: tuple[np.ndarray, np.ndarray] | None = None  # level-0 triangles' centroids and bounding radii

    @property
    def model(self) -> ObjectModel:
        """The fcl model of the whole level 0 (built on first use)."""
        if self._model is None:
            self._model = ObjectModel(*self.level0)
        return self._model

    def local_model(self, points: np.ndarray, inward_normals: np.ndarray) -> ObjectModel:
        """An fcl model of just the level-0 triangles that can matter to fingertips at these contacts.

        A shrunk fingertip is `shrink` from its own contact face, so no triangle farther than the
        fingertip radius from its axis can be nearer than that face or touch it: fcl's distances
        and collisions against these triangles equal those against the whole mesh, and building
        their model costs a fraction of the whole one's.
        """
        vertices, faces = self.level0
        if self._spheres is None:
            corners = vertices[faces]
            centroids = corners.mean(axis=1)
            self._spheres = (centroids, np.linalg.norm(corners - centroids[:, None], axis=2).max(axis=1))
        centroids, radii = self._spheres
        tips, backs = fingertip_segments(points, inward_normals, self.finger)
        near = near_faces(centroids, radii, tips, backs, self.finger.radius * (1.0 + 1e-9) + 1e-12)
        if near.mean() > 0.5 or (self._model is not None and self._model.built):
            return self.model
        used, inverse = np.unique(faces[near], return_inverse=True)
        return ObjectModel(vertices[used], inverse.reshape(-1, 3))

    @property
    def infeasible_per_level(self) -> list[int]:
        return [int((~a).sum()) for a in self.allowed]


def _level0_child(send: Any, vertices: np.ndarray, faces: np.ndarray, finger: Fingertip) -> None:
    """`Level0Check`'s child: the level-0 verdicts and their seconds down the pipe (None on failure)."""
    import time

    try:
        if sys.platform.startswith("linux"):  # a SIGTERM when the parent dies: no orphan holding its pipe
            import ctypes
            import signal

            try:
                ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
            except (OSError, AttributeError):
                pass
        t0 = time.perf_counter()
        points, normals = level0_contacts(vertices, faces)
        ok = ~ObjectModel(vertices, faces).collides(points, normals, finger)
        send.send((ok, time.perf_counter() - t0))
    except Exception:
        send.send(None)
    finally:
        send.close()


def level0_contacts(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Level 0's contacts as `hierarchy.make_level` derives them: face midpoints, inward normals."""
    return vertices[faces].mean(axis=1), -face_normals(vertices, faces)


class Level0Check:
    """The level-0 fingertip check of a mesh, run in a forked child process while this one builds
    the hierarchy (decimation and the level-0 check each take about half a second on a large
    mesh). `result(level)` returns the verdicts for `level`, or None when the child failed or
    checked other contacts, and the caller checks in-process as before: same verdicts either way.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, finger: Fingertip) -> None:
        import multiprocessing as mp

        from graspkit._open3d import import_open3d

        import_open3d()  # imported once, here: the hierarchy's decimation needs it next, the child inherits it
        self.finger = finger
        self.points, self.normals = level0_contacts(vertices, faces)
        ctx = mp.get_context("fork")
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_level0_child, args=(send, vertices, faces, finger), daemon=True)
        self._proc.start()
        send.close()

    def result(self, level: Level, finger: Fingertip) -> tuple[np.ndarray, float] | None:
        """(level-0 verdicts, seconds) if the child checked exactly these contacts with this finger."""
        import time

        out = None
        deadline = time.monotonic() + LEVEL0_WAIT
        try:
            while True:  # a child that died, or hangs, is replaced by the in-process check
                if self._recv.poll(0.5):
                    out = self._recv.recv()
                    break
                if not self._proc.is_alive() or time.monotonic() > deadline:
                    out = self._recv.recv() if self._recv.poll(0) else None
                    break
        except (EOFError, OSError):
            out = None
        self.close()
        if out is None or finger != self.finger:
            return None
        if not (np.array_equal(self.points, level.midpoints) and np.array_equal(self.normals, level.normals)):
            return None
        return out

    def close(self) -> None:
        """Stop the child (if still running) and release the pipe."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._recv.close()


def level_masks(
    hierarchy: Hierarchy,
    finger: Fingertip,
    model: ObjectModel | None = None,
    clock: Callable[[], float] | None = None,
    allowed: list[np.ndarray] | None = None,
    level0: tuple[np.ndarray, float] | None = None,
    exterior: np.ndarray | None = None,
) -> Feasibility:
    """Check every level-0 face with fcl once, derive the coarse levels' masks, build the filter;
    with `allowed` (masks computed before, e.g. cached) only the filter is built; with `level0`
    ((verdicts, seconds), e.g. from a `Level0Check`) the level-0 check is not repeated.
    `exterior` (level-0 faces reachable from outside, `mesh.exterior_faces`) is and-ed into the
    level-0 verdicts before the coarse levels are derived from them."""
    import time

    clock = clock or time.perf_counter
    lv0 = hierarchy.levels[0]
    if allowed is not None:
        zeros = [0.0] * len(allowed)
        return Feasibility(
            finger, allowed, PairFilter(hierarchy, finger), (lv0.vertices, lv0.faces), zeros, True, model
        )
    if level0 is not None:
        ok0, seconds = np.asarray(level0[0], dtype=bool), [float(level0[1])]
    else:
        t0 = clock()
        model = model or ObjectModel(lv0.vertices, lv0.faces)
        ok0 = ~model.collides(lv0.midpoints, lv0.normals, finger)
        seconds = [clock() - t0]
    if exterior is not None:
        ok0 = ok0 & exterior
    allowed = [ok0]
    area0 = face_areas(lv0.vertices, lv0.faces)
    for lv in hierarchy.levels[1:]:
        t = clock()
        allowed.append(coarse_feasible(lv0.features, ok0, area0, lv.features))
        seconds.append(clock() - t)
    return Feasibility(finger, allowed, PairFilter(hierarchy, finger), (lv0.vertices, lv0.faces), seconds, False, model)


def derived_masks(hierarchy: Hierarchy, ok0: np.ndarray) -> list[np.ndarray]:
    """Per-level allowed masks from level-0 verdicts `ok0`, coarse levels by `coarse_feasible`."""
    lv0 = hierarchy.levels[0]
    area0 = face_areas(lv0.vertices, lv0.faces)
    ok0 = np.asarray(ok0, dtype=bool)
    return [ok0, *(coarse_feasible(lv0.features, ok0, area0, lv.features) for lv in hierarchy.levels[1:])]


def grasp_report(feas: Feasibility, hierarchy: Hierarchy, faces: np.ndarray, scale: float) -> dict[str, Any]:
    """Per-contact clearance (input units) and fingertip separation of a level-0 grasp."""
    lv0 = hierarchy.levels[0]
    faces = np.asarray(faces, dtype=np.int64)
    points, normals = lv0.midpoints[faces], lv0.normals[faces]
    clear = feas.local_model(points, normals).clearance(points, normals, feas.finger)
    gap = float(feas.grasp_filter.gap(0, faces[None])[0])
    return {
        "clearance": (clear * scale).tolist(),
        "fingertip_gap": gap * scale,
        "collision_free": bool(np.all(clear > 0) and gap >= 0),
    }
