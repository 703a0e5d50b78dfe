"""The paper's two baselines (Sec. V-E, V-F): best-of-batch random sampling and fingertip closing.

- `sample_batch` draws grasps of m distinct faces uniformly from the original mesh's faces,
  keeps the reachable ones (R <= r) until it has N, and returns the one with the highest Q. The
  best is found exactly but without computing N hulls: every candidate gets an upper bound on Q
  (support values, `L1Level.bound`, then transferred facets of the running best, `L1Level.refine`),
  candidates are taken in descending bound order and hulls are computed only while a bound can
  still beat the best exact Q. A bound <= FORCE_CLOSURE_TOL proves Q = 0.
- `close_grasp` is the simplified fingertip-closing policy: a virtual fingertip per contact starts
  outside the object's bounding sphere on an approach line and moves along it until it first hits
  the original mesh (Open3D `RaycastingScene`); the hit point and the hit face's inward normal are
  the contact. The approach line goes through the start face's midpoint along its inward normal
  (`approach="normal"`, the default) or towards the centre of mass (`approach="center"`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from graspkit.hierarchy import Level
from graspkit.multilevel import LevelRecord, Run
from graspkit.quality import FORCE_CLOSURE_TOL, L1Level, hull_quality, l1_quality, primitive_wrenches
from graspkit.reachability import centroid_reach, penalty
from graspkit.settings import DEFAULTS

#: rounding allowance between a bound and the exact value it bounds (as in the search)
BOUND_SLACK = 1e-9
#: most draws `draw_reachable` makes before giving up (reachable grasps too rare for this r)
MAX_DRAWS = 1_000_000_000


@dataclass
class Batch:
    """One sampled batch: its best grasp and what finding it cost."""

    faces: np.ndarray  # (m,) level-0 faces of the best grasp
    quality: float
    reachability: float
    draws: int  # grasps drawn until `size` were reachable
    size: int  # reachable grasps in the batch
    evaluations: int  # exact hulls computed
    seconds: float
    index: int = -1  # position of the best grasp in the batch (ties: the first)


def draw_reachable(
    level: Level,
    contacts: int,
    reach: float,
    size: int,
    rng: np.random.Generator,
    chunk: int = 200_000,
    allowed: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """`size` grasps (size, m) of distinct faces drawn uniformly, all with R <= reach; and the draws it took.

    Faces are drawn from `allowed` (a (F,) mask, e.g. the faces reachable from outside: a sealed
    cavity's wall is no contact), or from all faces when it is None (the same draws as before for a
    mesh whose faces are all allowed). Draws whose faces repeat count as draws and are rejected, so
    the batch is uniform over reachable grasps of distinct faces. GraspkitError-free: raises
    ValueError when reachable grasps are too rare to fill the batch within MAX_DRAWS.
    """
    if allowed is not None and np.shape(allowed) != (level.n_faces,):
        raise ValueError(f"the allowed-face mask has shape {np.shape(allowed)}, not ({level.n_faces},): one per face")
    ids = None if allowed is None or np.all(allowed) else np.flatnonzero(allowed)
    n = level.n_faces if ids is None else len(ids)
    if contacts > n:
        where = "" if ids is None else f" allowed of {level.n_faces}"
        raise ValueError(f"cannot place {contacts} contacts on {n}{where} faces")
    kept: list[np.ndarray] = []
    have, draws = 0, 0
    while have < size:
        # give up at MAX_DRAWS, or early when the acceptance rate so far says it would be reached
        if draws >= MAX_DRAWS or (draws >= 10 * chunk and (have == 0 or draws / have * size > MAX_DRAWS)):
            raise ValueError(f"only {have} of {size} reachable grasps (r = {reach}) in {draws} draws")
        rows = rng.integers(n, size=(chunk, contacts))
        if ids is not None:
            rows = ids[rows]
        draws += chunk
        s = np.sort(rows, axis=1)
        ok = np.all(s[:, 1:] != s[:, :-1], axis=1)
        ok[ok] = centroid_reach(level.midpoints[rows[ok]]) <= reach
        good = rows[ok]
        if have + len(good) >= size:
            # the draw that completed the batch: count draws only up to it
            need = size - have
            draws -= chunk - (int(np.flatnonzero(ok)[need - 1]) + 1)
            good = good[:need]
        kept.append(good)
        have += len(good)
    return np.concatenate(kept).astype(np.int64), draws


def support_bounds(evaluator: L1Level, rows: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """Cheap upper bounds min_u max_w u . w for grasps (P, m), directions from `evaluator.directions(anchor)`.

    The same bound as `L1Level.bound`, computed with one matrix product over the distinct faces
    (a batch of 50,000 random grasps touches most faces of the mesh once).
    """
    dirs = evaluator.directions(anchor)
    uniq, inverse = np.unique(rows, return_inverse=True)
    inverse = inverse.reshape(rows.shape)
    w = evaluator.wrenches[uniq]  # (U, k, 6)
    support = (w.reshape(-1, 6) @ dirs.T).reshape(len(uniq), w.shape[1], -1).max(axis=1)  # (U, D)
    out = np.empty(len(rows))
    chunk = max(1, (1 << 22) // max(1, support.shape[1] * rows.shape[1]))
    for start in range(0, len(rows), chunk):
        out[start : start + chunk] = support[inverse[start : start + chunk]].max(axis=1).min(axis=1)
    return out


def best_exact(evaluator: L1Level, rows: np.ndarray) -> tuple[int, float, int]:
    """Index of the grasp with the highest Q among rows (P, m), its Q, and the hulls computed.

    Exact: a candidate is skipped only when an upper bound proves it cannot beat the best exact Q
    found (ties go to the first row, as np.argmax over exact values would).
    """
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    n = len(rows)
    if n == 0:
        return -1, 0.0, 0
    keys = np.sort(rows, axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    uniq = rows[first]  # one row per distinct face set; its first occurrence
    ub = support_bounds(evaluator, uniq, uniq[0])  # fixed directions (uniq[0] adds its hull's normals)
    exact = np.full(len(uniq), np.nan)
    best_i, best_q, evaluations = -1, 0.0, 0
    anchor_changes = 0
    live = np.flatnonzero(ub > FORCE_CLOSURE_TOL)
    while len(live):
        live = live[np.lexsort((first[live], -ub[live]))]
        take = live[:32]
        if ub[take[0]] < best_q - BOUND_SLACK:
            break
        if best_i >= 0:
            decide = np.full(len(take), max(FORCE_CLOSURE_TOL, best_q - BOUND_SLACK))
            ub[take] = np.minimum(ub[take], evaluator.refine(uniq[take], uniq[best_i], decide))
        improved = False
        for i in take[np.lexsort((first[take], -ub[take]))].tolist():
            if ub[i] <= FORCE_CLOSURE_TOL or ub[i] < best_q - BOUND_SLACK:
                continue
            q = hull_quality(evaluator.wrenches[uniq[i]].reshape(-1, 6))
            exact[i] = q
            evaluations += 1
            if q > best_q or (q == best_q and q > 0 and first[i] < first[best_i]):
                best_i, best_q, improved = i, q, True
        done = ~np.isnan(exact[live]) | (ub[live] <= FORCE_CLOSURE_TOL) | (ub[live] < best_q - BOUND_SLACK)
        live = live[~done]
        if improved and anchor_changes < 8 and len(live) > 256:
            # the best grasp's hull facets are good directions for the cheap bound of the rest
            anchor_changes += 1
            ub[live] = np.minimum(ub[live], support_bounds(evaluator, uniq[live], uniq[best_i]))
            live = live[(ub[live] > FORCE_CLOSURE_TOL) & (ub[live] >= best_q - BOUND_SLACK)]
    if best_i < 0:  # nothing force-closed: Q = 0 for all, the first row is the argmax
        return 0, 0.0, evaluations
    # earliest row holding the best face set, or an earlier one with an equal exact Q
    ties = np.flatnonzero(exact == best_q)
    index = int(min(first[ties]))
    return index, float(best_q), evaluations


def brute_force_best(evaluator: L1Level, rows: np.ndarray) -> tuple[int, float]:
    """The reference for `best_exact`: every hull computed, np.argmax over them."""
    q = np.array([hull_quality(evaluator.wrenches[r].reshape(-1, 6)) for r in np.asarray(rows)])
    i = int(np.argmax(q))
    return i, float(q[i])


def sample_batch(
    level: Level,
    center: np.ndarray,
    contacts: int = DEFAULTS.contacts,
    reach: float = DEFAULTS.reach,
    size: int = 50_000,
    rng: np.random.Generator | None = None,
    mu: float = DEFAULTS.mu,
    edges: int = DEFAULTS.cone_edges,
    evaluator: L1Level | None = None,
    exhaustive: bool = DEFAULTS.exhaustive,
    allowed: np.ndarray | None = None,
) -> Batch:
    """Sec. V-E: draw `size` reachable grasps from `level` (the original mesh), only on the faces
    `allowed` marks when given, and keep the best."""
    t0 = time.perf_counter()
    rng = rng if rng is not None else np.random.default_rng(0)
    evaluator = evaluator or L1Level(primitive_wrenches(level.midpoints, level.normals, center, mu, edges))
    rows, draws = draw_reachable(level, contacts, reach, size, rng, allowed=allowed)
    if exhaustive:
        i, q = brute_force_best(evaluator, rows)
        evaluations = len(rows)
    else:
        i, q, evaluations = best_exact(evaluator, rows)
    faces = rows[i]
    r = float(centroid_reach(level.midpoints[faces][None])[0])
    return Batch(faces, q, r, draws, len(rows), evaluations, time.perf_counter() - t0, i)


def batch_run(batch: Batch, level: Level, seed: int, reach: float, alpha: float) -> Run:
    """A sampled batch as a `Run` (one level-0 record), so result.build gives `run`'s JSON shape."""
    theta = batch.quality - float(penalty(np.array([batch.reachability]), reach, alpha)[0])
    faces = batch.faces.tolist()
    record = LevelRecord(0, level.n_faces, [], faces, 0, batch.evaluations, batch.size, theta,
                         batch.quality, batch.reachability, [faces], batch.seconds)  # fmt: skip
    return Run(seed, [], batch.faces, theta, batch.quality, batch.reachability, [record])


@dataclass
class Closing:
    """One closed grasp: per contact the hit face, point and inward normal, and its Q and R."""

    start: np.ndarray  # (m,) top-level start faces
    faces: np.ndarray  # (m,) hit level-0 faces (-1: the fingertip missed the object)
    points: np.ndarray  # (m, 3) hit points (normalised frame)
    normals: np.ndarray  # (m, 3) inward unit normals of the hit faces
    origins: np.ndarray  # (m, 3) where the fingertips started
    directions: np.ndarray  # (m, 3) unit approach directions
    travel: np.ndarray  # (m,) distance each fingertip moved
    quality: float
    reachability: float
    objective: float
    notes: list[str] = field(default_factory=list)

    @property
    def hit(self) -> bool:
        return bool(np.all(self.faces >= 0))


class Closer:
    """Fingertip closing onto one mesh (level 0), with its ray-casting scene built once."""

    def __init__(
        self, level: Level, center: np.ndarray, mu: float = DEFAULTS.mu, edges: int = DEFAULTS.cone_edges
    ) -> None:
        import open3d as o3d

        self.level, self.center, self.mu, self.edges = level, np.asarray(center, dtype=np.float64), mu, edges
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(level.vertices.astype(np.float32)), o3d.core.Tensor(level.faces.astype(np.uint32))
        )
        # every fingertip starts outside the bounding sphere, so it is outside the object
        self.radius = float(np.linalg.norm(level.vertices - self.center, axis=1).max()) * 1.05 + 1e-6

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit of each ray: (face id or -1, distance)."""
        import open3d as o3d

        rays = np.hstack([origins, directions]).astype(np.float32)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        ids = ans["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        ids[miss] = -1
        return ids, t

    def approach(self, points: np.ndarray, normals: np.ndarray, how: str) -> tuple[np.ndarray, np.ndarray]:
        """Approach lines (origin outside the object, unit direction) through the start contacts."""
        if how == "normal":
            d = np.asarray(normals, dtype=np.float64)
        elif how == "center":
            d = self.center - points
        else:
            raise ValueError(f"unknown approach {how!r} (normal or center)")
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        # back along the line to where it leaves the sphere of radius `radius` about the centre
        rel = points - self.center
        b = np.einsum("ij,ij->i", rel, d)
        c = np.einsum("ij,ij->i", rel, rel) - self.radius**2
        s = -b - np.sqrt(np.maximum(b * b - c, 0.0))  # <= 0: the entry point behind `points`
        return points + s[:, None] * d, d

    def close(self, points: np.ndarray, normals: np.ndarray, how: str = "normal", reach: float = DEFAULTS.reach,
              alpha: float = DEFAULTS.alpha, start: np.ndarray | None = None) -> Closing:  # fmt: skip
        """Move a fingertip along each contact's approach line until it touches the mesh."""
        points, normals = np.asarray(points, dtype=np.float64), np.asarray(normals, dtype=np.float64)
        origins, dirs = self.approach(points, normals, how)
        ids, t = self.cast(origins, dirs)
        notes = []
        if how == "normal" and np.any(ids < 0):
            # a line along the normal can pass a thin part; fall back to the centre-of-mass line
            miss = ids < 0
            o2, d2 = self.approach(points[miss], normals[miss], "center")
            origins[miss], dirs[miss] = o2, d2
            ids[miss], t[miss] = self.cast(o2, d2)
            notes.append(f"{int(miss.sum())} fingertip(s) missed along the normal; closed towards the centre of mass")
        hit_points = origins + t[:, None] * dirs
        face = np.where(ids >= 0, ids, 0)
        hit_normals = self.level.normals[face]
        if np.any(ids < 0):
            notes.append(f"{int((ids < 0).sum())} fingertip(s) missed the object: not force-closed")
            q = 0.0
            hit_points = np.where(ids[:, None] >= 0, hit_points, points)
        else:
            q = float(l1_quality(hit_points[None], hit_normals[None], self.center, self.mu, self.edges)[0])
        q = q if q > FORCE_CLOSURE_TOL else 0.0
        r = float(centroid_reach(hit_points[None])[0])
        theta = q - float(penalty(np.array([r]), reach, alpha)[0])
        start = np.asarray(start if start is not None else [], dtype=np.int64)
        return Closing(start, ids, hit_points, hit_normals, origins, dirs, t, q, r, theta, notes)


def closing_run(c: Closing, seed: int, level: Level) -> Run:
    """A closed grasp as a `Run` (hit faces on level 0, one record) for result.build."""
    faces = c.faces.tolist()
    record = LevelRecord(0, level.n_faces, c.start.tolist(), faces, 0, 1, 1, c.objective, c.quality,
                         c.reachability, [faces], 0.0)  # fmt: skip
    return Run(seed, c.start.tolist(), np.where(c.faces >= 0, c.faces, 0), c.objective, c.quality, c.reachability,
               [record])  # fmt: skip
