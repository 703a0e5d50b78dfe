"""Refinement by hill climbing (Sec. IV-C, Alg. 2) on one level of the hierarchy.

The climber moves to the best grasp of the Cartesian product of the contacts' neighbourhoods
(Eq. 4) until none improves theta. Two paths give the same argmax:

- exhaustive: every distinct candidate's Q is computed exactly (with the look-up table);
- pruned (default): a cheap upper bound on Q (support values in fixed and anchor-facet
  directions) orders the candidates; in growing batches the evaluator's `refine` (transferred
  facets, see bounds.py) tightens the bounds, exact hulls are computed in descending bound order,
  and the scan stops as soon as no remaining bound can reach the best exact objective. Bounds
  <= the force-closure tolerance prove Q = 0 outright.

Ties are broken by the candidate's position in the product, identically on both paths.

theta is Eq. (2) (soft penalty), or, with `LevelObjective.hard`, the feasible-only objective of
the default run's repair: a grasp that is not force-closed is -inf and every reachable grasp
scores above every unreachable one (Q - HARD_OFFSET - HARD_SLOPE (R - r) beyond the bound). Both
go through the same pruned search. Every strategy output is checked where it enters
(`graspkit.plugin.contracts`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.hierarchy import Level
from graspkit.plugin import contracts
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.reachability import penalty
from graspkit.settings import DEFAULTS

#: rounding allowance between a computed bound and the exact value it bounds
BOUND_SLACK = 1e-9
#: smallest rise of theta that counts as an improvement
IMPROVEMENT = 1e-12
#: the hard objective's penalty of an unreachable grasp: HARD_OFFSET + HARD_SLOPE (R - r), so every
#: reachable force-closed grasp (theta = Q >= 0) beats every unreachable one
HARD_OFFSET, HARD_SLOPE = 10.0, 10.0


class GenericLevelQuality:
    """Adapts any batched quality callable to the per-level interface (no bounds, no pruning)."""

    def __init__(self, quality: Callable[..., np.ndarray], level: Level, center: np.ndarray) -> None:
        self.quality, self.level, self.center = quality, level, center

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        return self.quality(self.level.midpoints[faces], self.level.normals[faces], self.center)

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        return np.full(len(faces), np.inf)


def level_quality(quality: Any, level: Level, center: np.ndarray) -> Any:
    """The quality strategy's per-level evaluator, or a generic adapter if it has none."""
    if hasattr(quality, "for_level"):
        return quality.for_level(level.midpoints, level.normals, center)
    return GenericLevelQuality(quality, level, center)


@dataclass
class LevelObjective:
    """theta on one level, with the look-up table of evaluated grasps (unordered face sets)."""

    level: Level
    quality: Any  # per-level evaluator: evaluate(faces), bound(faces, anchor)
    reachability: Callable[[np.ndarray], np.ndarray]  # the model: (B, m, 3) points -> R (B,)
    bound: float  # the reach bound r of Eq. (2)
    alpha: float
    exhaustive: bool = DEFAULTS.exhaustive
    allowed: np.ndarray | None = None  # (F,) bool: faces a contact may occupy (None: all)
    hard: bool = False  # feasible-only theta: non-force-closed = -inf, unreachable below every reachable
    grasp_filter: Callable[[np.ndarray], np.ndarray] | None = None  # rows (P, m) -> (P,) bool feasible
    #: also resolve every reachable candidate that could be the best feasible grasp compared so far
    #: (`best`), so that the look-up table holds it whatever theta's pruning skipped
    track_feasible: bool = False
    table: dict[tuple[int, ...], float] = field(default_factory=dict)
    evaluations: int = 0
    candidates: int = 0
    #: the highest Q of a force-closed candidate within the bound that `best` evaluated
    feasible_q: float = FORCE_CLOSURE_TOL
    #: `time.monotonic()` after which a climb stops where it is (a time budget's cap; None: never)
    deadline: float | None = None

    def penalties(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reachability R and its penalty for grasps (B, m): Eq. (2), or the hard one."""
        r = contracts.values("reachability", self.reachability(self.level.midpoints[rows]), len(rows), "R", low=0.0)
        if self.hard:
            return r, np.where(r > self.bound, HARD_OFFSET + HARD_SLOPE * (r - self.bound), 0.0)
        return r, penalty(r, self.bound, self.alpha)

    @property
    def ceiling(self) -> float:
        """An upper bound on theta over every grasp of the level: inf, except on a level whose
        evaluator is `proven` to have no force-closed grasp (Q = 0, so theta = -penalty <= 0; -inf
        under the hard objective). A climb at the ceiling cannot improve and stops at once."""
        if not getattr(self.quality, "proven", False):
            return np.inf
        return -np.inf if self.hard else 0.0

    def theta(self, q: np.ndarray, pen: np.ndarray) -> np.ndarray:
        """theta from exact Q and the penalty; in hard mode a grasp that is not force-closed is -inf."""
        if self.hard:
            return np.where(q > FORCE_CLOSURE_TOL, q - pen, -np.inf)
        return q - pen

    def exact(self, keys: np.ndarray) -> np.ndarray:
        """Exact Q for canonical (sorted) grasps, through the look-up table."""
        out = np.empty(len(keys))
        missing = []
        for i, key in enumerate(map(tuple, keys.tolist())):
            q = self.table.get(key)
            if q is None:
                missing.append(i)
            else:
                out[i] = q
        if missing:
            q = contracts.values("quality", self.quality.evaluate(keys[missing]), len(missing), "Q")
            q = np.where(q > FORCE_CLOSURE_TOL, q, np.minimum(q, 0.0))
            self.evaluations += len(missing)
            for i, value in zip(missing, q.tolist(), strict=False):
                self.table[tuple(keys[i].tolist())] = value
                out[i] = value
        return out

    def score(self, grasp: np.ndarray) -> tuple[float, float, float]:
        """(theta, Q, R) of one grasp."""
        key = np.sort(np.asarray(grasp))[None]
        q = self.exact(key)
        r, pen = self.penalties(np.asarray(grasp)[None])
        return float(self.theta(q, pen)[0]), float(q[0]), float(r[0])

    def best(self, rows: np.ndarray, anchor: np.ndarray, anchor_theta: float | None = None) -> tuple[int, float]:
        """Index and theta of the best candidate grasp in `rows` (P, m), slot s near anchor[s].

        `anchor_theta`, the known theta of the anchor (which must be one of the rows), seeds the
        running best so that bounds prune from the start.
        """
        if not len(rows):
            return -1, -np.inf
        keys = np.sort(rows, axis=1)
        self.candidates += len(rows)
        r, pen = self.penalties(rows)
        if self.exhaustive:
            theta = self.theta(self.exact(keys), pen)
            i = int(np.argmax(theta))
            return (-1, -np.inf) if theta[i] == -np.inf else (i, float(theta[i]))
        state = _Best()
        evaluated: list[int] = []  # rows whose exact Q this call computed or looked up
        if anchor_theta is not None:
            at = np.flatnonzero(np.all(rows == np.asarray(anchor), axis=1))
            state.offer(at, np.full(len(at), anchor_theta))
        ub = contracts.values("quality", self.quality.bound(rows, anchor), len(rows), "the bound", allow_inf=True)
        certain = ub <= FORCE_CLOSURE_TOL  # proven not force-closed: theta = -penalty exactly
        self._offer_unclosed(state, np.flatnonzero(certain), pen)
        open_ = np.flatnonzero(~certain)
        order = open_[np.argsort(pen[open_] - ub[open_], kind="stable")]  # ties keep index order
        refine = getattr(self.quality, "refine", None)
        staged = refine is not None and hasattr(self.quality, "learn")  # refine(part=..., learned_from=...)
        learned = 0  # facets the evaluator has learned from this call's exact hulls so far
        pos, batch = 0, 16
        # cheap-bound order, in growing batches: the running best rises early, so the tight
        # bounds of later batches can stop after a few facets
        while pos < len(order) and ub[order[pos]] - pen[order[pos]] >= state.theta - BOUND_SLACK:
            take = order[pos : pos + batch]
            pos, batch = pos + batch, min(2 * batch, 1024)
            take = take[ub[take] - pen[take] >= state.theta - BOUND_SLACK]
            seen = learned
            parts = ("first", "rest") if staged else ("all",)
            for part in parts if refine is not None else ():
                # the most binding facets for the whole batch, the rest for the few they left open
                decide = np.maximum(FORCE_CLOSURE_TOL, state.theta + pen[take] - BOUND_SLACK)
                if staged:
                    tight = refine(rows[take], anchor, decide, part=part)
                else:
                    tight = refine(rows[take], anchor, decide)
                tight = contracts.values("quality", tight, len(take), "the refined bound", allow_inf=True)
                ub[take] = np.minimum(ub[take], tight)
                self._offer_unclosed(state, take[ub[take] <= FORCE_CLOSURE_TOL], pen)
                take = take[(ub[take] > FORCE_CLOSURE_TOL) & (ub[take] - pen[take] >= state.theta - BOUND_SLACK)]
            take = take[np.argsort(pen[take] - ub[take], kind="stable")]
            for i in take.tolist():
                if ub[i] - pen[i] < state.theta - BOUND_SLACK:
                    break
                if learned > seen:  # facets of hulls evaluated since this batch was refined
                    decide = np.array([max(FORCE_CLOSURE_TOL, state.theta + pen[i] - BOUND_SLACK)])
                    extra = refine(rows[i : i + 1], anchor, decide, part="none", learned_from=seen)
                    ub[i] = min(ub[i], float(extra[0]))
                    if ub[i] <= FORCE_CLOSURE_TOL:
                        self._offer_unclosed(state, np.array([i]), pen)
                        continue
                    if ub[i] - pen[i] < state.theta - BOUND_SLACK:
                        continue
                theta = self.theta(self.exact(keys[i : i + 1]), pen[i : i + 1])
                state.offer(np.array([i]), theta)
                evaluated.append(i)
                if staged:
                    learned = self.quality.learn(rows[i])
        if self.track_feasible:
            self._resolve_feasible(rows, keys, anchor, r, ub, evaluated)
        return state.index, state.theta

    def _resolve_feasible(
        self,
        rows: np.ndarray,
        keys: np.ndarray,
        anchor: np.ndarray,
        r: np.ndarray,
        ub: np.ndarray,
        evaluated: list[int],
    ) -> None:
        """Raise `feasible_q` to the best Q among the candidates within the bound, evaluating exactly
        those whose bound still exceeds it (theta's argmax can be a grasp beyond the bound that
        pruned better grasps within it; `repair.repair` returns the best feasible grasp met)."""
        done = np.zeros(len(rows), dtype=bool)
        done[evaluated] = True
        inside = done & (r <= self.bound)
        if inside.any():
            self.feasible_q = max(self.feasible_q, float(self.exact(keys[inside]).max()))
        open_ = np.flatnonzero(~done & (r <= self.bound) & (ub > self.feasible_q + BOUND_SLACK))
        if not len(open_):
            return
        refine = getattr(self.quality, "refine", None)
        if refine is not None:
            decide = np.full(len(open_), self.feasible_q + BOUND_SLACK)
            tight = contracts.values("quality", refine(rows[open_], anchor, decide), len(open_), "the refined bound",
                                     allow_inf=True)  # fmt: skip
            ub[open_] = np.minimum(ub[open_], tight)
            open_ = open_[ub[open_] > self.feasible_q + BOUND_SLACK]
        for i in open_[np.argsort(-ub[open_], kind="stable")].tolist():
            if ub[i] <= self.feasible_q + BOUND_SLACK:
                break
            self.feasible_q = max(self.feasible_q, float(self.exact(keys[i : i + 1])[0]))

    def _offer_unclosed(self, state: _Best, idx: np.ndarray, pen: np.ndarray) -> None:
        """Candidates proven not force-closed: theta = -penalty, or -inf in hard mode."""
        if not self.hard:
            state.offer(idx, -pen[idx])


@dataclass
class _Best:
    """Running argmax with ties to the lowest candidate index (as np.argmax on the full list)."""

    index: int = -1
    theta: float = -np.inf

    def offer(self, idx: np.ndarray, theta: np.ndarray) -> None:
        if not len(idx):
            return
        top = theta.max()
        i = int(idx[theta == top].min())
        if top > self.theta or (top == self.theta and i < self.index):
            self.index, self.theta = i, float(top)


def product(sets: list[np.ndarray]) -> np.ndarray:
    """Distinct grasps of the Cartesian product of per-contact face sets (Eq. 4).

    Rows that repeat a face are dropped; of rows that are the same unordered set, the first in
    product order is kept. The order of the remaining rows is product order.
    """
    grids = np.meshgrid(*sets, indexing="ij")
    rows = np.stack([g.reshape(-1) for g in grids], axis=1)
    faces = np.concatenate(sets)
    if len(np.unique(faces)) == len(faces):  # no face in two sets (and none twice in one): all distinct
        return rows
    s = np.sort(rows, axis=1)
    distinct = np.all(s[:, 1:] != s[:, :-1], axis=1)
    rows, s = rows[distinct], s[distinct]
    base = int(s.max()) + 1 if len(s) else 1
    if base ** s.shape[1] < 2**62:  # one int64 key per unordered set
        key = np.zeros(len(s), dtype=np.int64)
        for col in s.T:
            key = key * base + col
        _, first = np.unique(key, return_index=True)
    else:
        _, first = np.unique(s, axis=0, return_index=True)
    return rows[np.sort(first)]


@dataclass
class Climb:
    """Outcome of one hill climb on one level."""

    faces: np.ndarray
    theta: float
    quality: float
    reachability: float  # R of the final grasp
    steps: int
    path: list[list[int]]


def hill_climb(objective: LevelObjective, neighborhood: Callable[..., list[np.ndarray]], start: np.ndarray) -> Climb:
    """Alg. 2: move to the best grasp of N(C) until none improves theta.

    A start that the grasp filter rejects (e.g. overlapping fingertips after extension) counts as
    theta = -inf, so the climb must move to a feasible grasp if the neighbourhood has one. A grasp
    at the objective's `ceiling` stops the climb without a neighbourhood: nothing can beat it. Past
    the objective's `deadline` the climb stops at the grasp it has (a time budget's cap).
    """
    current = np.asarray(start, dtype=np.int64)
    theta, q, r = objective.score(current)
    feasible = objective.grasp_filter is None or bool(objective.grasp_filter(current[None])[0])
    path = [current.tolist()]
    steps = 0
    while objective.ceiling > (theta if feasible else -np.inf) + IMPROVEMENT:
        if objective.deadline is not None and time.monotonic() >= objective.deadline:
            break
        sets = contracts.neighbourhoods(
            neighborhood(objective.level.adjacency, current, q > 0), current, objective.level.n_faces
        )
        if objective.allowed is not None:
            sets = [s[objective.allowed[s]] for s in sets]
        rows = product(sets)
        if objective.grasp_filter is not None:
            rows = rows[objective.grasp_filter(rows)]
        i, best_t = objective.best(rows, current, theta if feasible else None)
        if not best_t > (theta if feasible else -np.inf) + IMPROVEMENT:
            break
        current, feasible = rows[i], True
        theta, q, r = objective.score(current)
        path.append(current.tolist())
        steps += 1
    return Climb(current, theta, q, r, steps, path)
