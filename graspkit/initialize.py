"""Initialisers: the top level's starting grasps (Alg. 1, `initialize`)."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.plugin import Option
from graspkit.quality import FORCE_CLOSURE_TOL

if TYPE_CHECKING:
    from graspkit.hierarchy import Level


class Random:
    """Uniformly random distinct faces of the top level (Sec. IV-A), one start per seed."""

    description = "uniformly random distinct faces of the top level"
    options = ()

    def __call__(self, level: Level, contacts: int, rng: np.random.Generator, objective: Any) -> np.ndarray:
        ids = allowed_faces(level, objective)
        if contacts > len(ids):
            raise ValueError(f"cannot place {contacts} contacts on {len(ids)} faces")
        return ids[rng.choice(len(ids), size=contacts, replace=False)][None, :].astype(np.int64)


def allowed_faces(level: Level, objective: Any) -> np.ndarray:
    """Indices of the faces a contact may occupy on this level (all, unless restricted)."""
    allowed = getattr(objective, "allowed", None)
    return np.arange(level.n_faces) if allowed is None else np.flatnonzero(allowed)


def kmeans(
    data: np.ndarray, k: int, rng: np.random.Generator, restarts: int = 4, iterations: int = 100
) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd's k-means with k-means++ seeding; the best of `restarts` runs by inertia.

    Returns (labels (N,), centres (k, d)). Every cluster is non-empty: a cluster that empties is
    re-seeded with the point farthest from its centre. Only `rng` is random, so the result is a
    function of the generator's state.
    """
    x = np.asarray(data, dtype=np.float64)
    n = len(x)
    if not 1 <= k <= n:
        raise ValueError(f"cannot form {k} clusters from {n} points")
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for _ in range(max(1, restarts)):
        centres = _plus_plus(x, k, rng)
        labels = np.full(n, -1)
        for _ in range(iterations):
            d2 = ((x[:, None, :] - centres[None]) ** 2).sum(axis=2)
            new = np.argmin(d2, axis=1)
            counts = np.bincount(new, minlength=k)
            for c in np.flatnonzero(counts == 0):  # re-seed empty clusters deterministically
                far = int(np.argmax(d2[np.arange(n), new]))
                new[far] = c
                d2[far] = 0.0
            if np.array_equal(new, labels):
                break
            labels = new
            centres = np.stack([x[labels == c].mean(axis=0) for c in range(k)])
        inertia = float(((x - centres[labels]) ** 2).sum())
        if best is None or inertia < best[0]:
            best = (inertia, labels, centres)
    assert best is not None
    return best[1], best[2]


def _plus_plus(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: each new centre drawn with probability proportional to squared distance."""
    centres = [x[rng.integers(len(x))]]
    d2 = ((x - centres[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        total = d2.sum()
        i = int(rng.choice(len(x), p=d2 / total)) if total > 0 else int(rng.integers(len(x)))
        centres.append(x[i])
        d2 = np.minimum(d2, ((x - x[i]) ** 2).sum(axis=1))
    return np.stack(centres)


class KMeans:
    """Sec. V-F: k-means of the top level's 6D (midpoint, normal) vectors, best grasp per cluster combination.

    The allowed faces of the top level are clustered into `clusters` sets (6 in the paper) by
    their features (normalised midpoint, inward normal), the vectors Eq. (5) matches faces by.
    Every combination of m distinct clusters (C(6, 3) = 20 for m = 3) contributes one start: the
    grasp with one face from each of its clusters that has the highest Q (ties: lower reachability
    penalty, then sampling order). The product of the clusters is searched whole when it holds at
    most `samples` grasps, otherwise `samples` of its grasps drawn uniformly with the run's
    generator; Q comes from the objective's look-up table, best upper bound first, so each start
    costs at most `samples` (usually far fewer) exact evaluations. Same seed, same starts.
    With a grasp filter on the objective (e.g. fingertip collisions) only passing grasps compete,
    and a combination none of whose sampled grasps passes gives no start (unless none passes at
    all: then every combination's best is used and the climb has to move away).
    """

    description = "Sec. V-F: k-means of top-level (midpoint, normal) into 6 sets, best grasp of each m-combination"
    options = (
        Option("clusters", int, 6, "number of k-means clusters (6 in the paper)"),
        Option("samples", int, 256, "grasps evaluated per combination of clusters (all, if fewer)"),
        Option("restarts", int, 4, "k-means++ restarts; the clustering with the lowest inertia is kept"),
    )

    def __init__(self, clusters: int = 6, samples: int = 256, restarts: int = 4) -> None:
        if clusters < 1 or samples < 1 or restarts < 1:
            raise ValueError("clusters, samples and restarts must be at least 1")
        self.clusters, self.samples, self.restarts = int(clusters), int(samples), int(restarts)

    def cluster(self, level: Level, objective: Any, rng: np.random.Generator) -> list[np.ndarray]:
        """The allowed faces split into `clusters` non-empty sets of face indices."""
        ids = allowed_faces(level, objective)
        if len(ids) < self.clusters:
            raise GraspkitError(
                "init", f"kmeans: {len(ids)} allowed top-level faces, fewer than {self.clusters} clusters"
            )
        labels, _ = kmeans(level.features[ids], self.clusters, rng, self.restarts)
        return [ids[labels == c] for c in range(self.clusters)]

    def __call__(self, level: Level, contacts: int, rng: np.random.Generator, objective: Any) -> np.ndarray:
        if contacts > self.clusters:
            raise GraspkitError(
                "init", f"kmeans: {contacts} contacts need at least {contacts} clusters (clusters={self.clusters})"
            )
        sets = self.cluster(level, objective, rng)
        feasible = getattr(objective, "grasp_filter", None)
        starts, fallback = [], []
        for combo in itertools.combinations(range(self.clusters), contacts):
            rows = self.candidates([sets[c] for c in combo], rng)
            if feasible is not None:
                ok = np.asarray(feasible(rows), dtype=bool)
                if not ok.any():  # no sampled grasp of this combination passes: leave it out
                    fallback.append(self.best(rows, objective))
                    continue
                rows = rows[ok]
            starts.append(self.best(rows, objective))
        return np.array(starts or fallback, dtype=np.int64)

    def candidates(self, sets: list[np.ndarray], rng: np.random.Generator) -> np.ndarray:
        """All grasps of the clusters' product, or `samples` of them drawn uniformly."""
        sizes = [len(s) for s in sets]
        total = int(np.prod(sizes))
        if total <= self.samples:
            flat = np.arange(total)
        else:
            flat = np.sort(rng.choice(total, size=self.samples, replace=False))
        idx = np.unravel_index(flat, sizes)
        return np.stack([s[i] for s, i in zip(sets, idx, strict=True)], axis=1)

    @staticmethod
    def best(rows: np.ndarray, objective: Any) -> np.ndarray:
        """The row with the highest Q; ties go to the lower penalty, then the earlier row.

        Exact Q is computed best bound first and stops once no remaining bound can reach the best
        value (the same pruning as the search); a bound <= FORCE_CLOSURE_TOL proves Q = 0.
        """
        keys = np.sort(rows, axis=1)
        bound = getattr(objective.quality, "bound", None)
        ub = np.full(len(rows), np.inf) if bound is None else np.asarray(bound(rows, rows[0]), dtype=np.float64)
        q = np.where(ub <= FORCE_CLOSURE_TOL, 0.0, -np.inf)
        open_ = np.flatnonzero(ub > FORCE_CLOSURE_TOL)
        order = open_[np.argsort(-ub[open_], kind="stable")]
        best_q = -np.inf if len(open_) == len(rows) else 0.0
        for start in range(0, len(order), 16):
            take = order[start : start + 16]
            take = take[ub[take] >= best_q - 1e-9]
            if not len(take):
                break
            q[take] = objective.exact(keys[take])
            best_q = max(best_q, float(q[take].max()))
        _, pen = objective.penalties(rows)
        pick = np.lexsort((np.arange(len(rows)), pen, -q))
        return rows[pick[0]]
