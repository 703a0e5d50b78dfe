"""Alg. 1 of Hang et al. (2014), the multilevel refinement metaheuristic, on a prebuilt hierarchy.

In the paper's notation (Sec. III-A, IV): the mesh F_0 is coarsened u times into F_1 .. F_u
(Eq. 3; `hierarchy.build`, done once per mesh and shared by every start); a top-level start
C_u^0 comes from the initialiser (`starts_for`); on every level l the start C_l^0 is refined to
C_l by hill climbing over the neighbourhood N(C_l) of Eq. (4) under theta of Eq. (2) (Alg. 2,
`Problem.refine`); C_l is extended to the level below by the 6D face matching of Eq. (5)
(`Problem.extend`), and so on down to level 0. `refine_multilevel` is that loop.

This module holds what every run shares: `Problem` (the hierarchy with its per-level
objectives, matchers and infeasibility proofs), the strategies, and the records a run leaves
(`Run`, `LevelRecord`, `KickRecord`). graspkit's default run (`--objective feasible`), which
carries several grasps down these levels and repairs and kicks the level-0 result, is
`graspkit.default_run`; `restarts.run_one` runs whichever the strategies' objective names
(``"paper"``: `refine_multilevel` exactly as published, runs ranked by theta).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.infeasibility import Proof, ProvenNotForceClosed, prove_no_force_closure
from graspkit.matching import FaceMatcher, match_from_table
from graspkit.plugin import contracts
from graspkit.quality import FORCE_CLOSURE_TOL, L1
from graspkit.search import Climb, LevelObjective, hill_climb, level_quality
from graspkit.settings import DEFAULTS
from graspkit.settings import OBJECTIVES as OBJECTIVES  # the objectives a run can optimise (declared once)

#: faces within 2r a face needs (median) on the level where the default run's strands start
ENTRY_NEIGHBOURS = 12


def refine_multilevel(problem: Problem, start: np.ndarray, seed: int = 0) -> Run:
    """Alg. 1 of the paper from one top-level start, on the problem's prebuilt hierarchy::

        P_1 .. P_u = coarsen(P_0)      the hierarchy (`hierarchy.build`, Eq. 3), built once per mesh
        C_u^0 = initialize(P_u)        `start` (`starts_for`)
        C_u = refine(C_u^0, P_u)       hill climbing over the neighbourhood N(C) of Eq. (4) under
                                       theta of Eq. (2) until no neighbour is better (Alg. 2)
        for l = u - 1 .. 0:
            C_l^0 = extend(C_{l+1}, P_l)   each contact to the nearest face in 6D (Eq. 5)
            C_l = refine(C_l^0, P_l)

    The run's grasp is C_0; it keeps one `LevelRecord` per level, top first.
    """
    grasp = np.asarray(start, dtype=np.int64)
    levels = []
    for lv in range(problem.top, -1, -1):
        t0 = time.perf_counter()
        if lv < problem.top:
            grasp = problem.extend(grasp, lv)  # C_l^0 = extend(C_{l+1}, P_l)
        climb, objective = problem.refine(grasp, lv)  # C_l = refine(C_l^0, P_l)
        levels.append(level_record(problem, lv, grasp, climb, objective.evaluations, objective.candidates, t0))
        grasp = climb.faces
    return ended(problem, seed, start, grasp, levels)


def starts_for(problem: Problem, contacts: int, seed: int) -> np.ndarray:
    """The initialiser's top-level starts C_u^0 (S, m) for one seed."""
    rng = np.random.default_rng(seed)
    top = problem.hierarchy.levels[problem.top]
    starts = problem.strategies.initializer(top, contacts, rng, problem.objective(problem.top))
    allowed = None if problem.allowed is None else problem.allowed[problem.top]
    return contracts.starts(starts, contacts, top.n_faces, allowed)


@dataclass
class Strategies:
    """The pluggable parts of the search and the objective's constants.

    The constants are the settings of the same names (`graspkit.settings.Settings`, where their
    defaults, ranges and meanings are declared).
    """

    quality: Any
    reachability: Callable[[np.ndarray], np.ndarray]
    neighborhood: Callable[..., list[np.ndarray]]
    initializer: Any
    reach: float = DEFAULTS.reach
    alpha: float = DEFAULTS.alpha
    exhaustive: bool = DEFAULTS.exhaustive
    objective: str = DEFAULTS.objective  # or "paper": Alg. 1 and Eq. (2) as published (module docstring)
    beam: int = DEFAULTS.beam
    beam_max: int = DEFAULTS.beam_max
    kicks: int = DEFAULTS.kicks


@dataclass
class LevelRecord:
    """What happened on one level of one run."""

    level: int
    faces: int
    start_faces: list[int]
    end_faces: list[int]
    steps: int
    evaluations: int
    candidates: int
    objective: float
    quality: float
    reachability: float
    path: list[list[int]]
    seconds: float
    jumps: list[int] = field(default_factory=list)  # indices into `path` reached by a jump, not a climb step:
    # a kick's start, or the best feasible grasp met replacing the result (level 0 only)


@dataclass
class KickRecord:
    """What a default run's kicks did (`kicks.kick`)."""

    tried: int  # fewer than asked only when a contact had no face 2-4 rings away
    improved: int  # kicks whose climb ended at a better feasible grasp, which the run then kept
    evaluations: int  # exact hulls, the sampled grasps' included (also in the level-0 record's)
    candidates: int
    seconds: float


@dataclass
class Run:
    """One start's journey from the top level to level 0."""

    seed: int
    start: list[int]
    faces: np.ndarray
    objective: float
    quality: float
    reachability: float
    levels: list[LevelRecord] = field(default_factory=list)
    feasible: bool = False  # force-closed and reachable (R <= r) on level 0
    repaired: bool = False  # the grasp came from the repair climb or the best feasible grasp met
    strands: int = 1  # strands the run started (the beam and the strands added until its best was confirmed)
    infeasible: dict[str, Any] | None = None  # Problem.infeasibility(): why no grasp is force-closed
    kicks: KickRecord | None = None  # the level-0 kicks, None when the run made none

    @property
    def evaluations(self) -> int:
        return sum(lv.evaluations for lv in self.levels)


def ranked(runs: list[Run], feasible_first: bool = True) -> list[Run]:
    """Runs best first: feasible (force-closed, reachable) before infeasible, then by theta; with
    `feasible_first` False by theta alone (the paper's order). Ties keep the run order."""
    if feasible_first:
        return sorted(runs, key=lambda r: (not r.feasible, -r.objective))
    return sorted(runs, key=lambda r: -r.objective)


class Problem:
    """A hierarchy with the per-level evaluators and matchers, built lazily and reused.

    `allowed` optionally holds, per level, which faces a contact may occupy (e.g. where a
    fingertip fits); `grasp_filter(level, rows)` optionally rejects whole grasps.

    Each level (unless `prove` is False, e.g. to time the search without it) is first tried for a proof that none of its grasps is force-closed
    (`graspkit.infeasibility`, L1-family qualities only). On a proven level the search, unless
    exhaustive, uses `ProvenNotForceClosed` (Q = 0 without a hull), which is exact: the climbs
    move by reachability alone, to the grasps the exhaustive search returns.
    """

    def __init__(
        self,
        hierarchy: Hierarchy,
        strategies: Strategies,
        allowed: list[np.ndarray] | None = None,
        grasp_filter: Callable[[int, np.ndarray], np.ndarray] | None = None,
        prove: bool = True,
    ) -> None:
        self.hierarchy, self.strategies, self.prove = hierarchy, strategies, prove
        self.allowed, self.grasp_filter = allowed, grasp_filter
        self._quality: dict[int, Any] = {}
        self._matchers: dict[int, tuple[FaceMatcher, np.ndarray]] = {}
        self._entry: int | None = None
        self._proofs: dict[int, Proof | None] = {}
        #: `time.monotonic()` after which every climb stops where it is (set by a time budget)
        self.deadline: float | None = None
        #: called with each `LevelRecord` as a run finishes a level's climb (progress within a run)
        self.on_level: Callable[[LevelRecord], None] | None = None

    @property
    def top(self) -> int:
        return len(self.hierarchy.levels) - 1

    def feasible(self, quality: float, reach: float) -> bool:
        """Force-closed and within the reach bound."""
        return quality > FORCE_CLOSURE_TOL and reach <= self.strategies.reach

    def entry_level(self) -> int:
        """The level the beam starts on: the coarsest whose faces have, at the median, at least
        ENTRY_NEIGHBOURS allowed faces within 2r (so grasps within the reach bound can be told
        apart there); the top level when r is large, a finer one for tight bounds."""
        if self._entry is None:
            from scipy.spatial import cKDTree

            self._entry = 0
            r = 2.0 * self.strategies.reach
            for lv in range(self.top, -1, -1):
                level = self.hierarchy.levels[lv]
                ids = np.arange(level.n_faces) if self.allowed is None else np.flatnonzero(self.allowed[lv])
                if not len(ids):
                    continue
                tree = cKDTree(level.midpoints[ids])
                probe = ids[np.linspace(0, len(ids) - 1, min(len(ids), 200)).astype(np.int64)]
                counts = tree.query_ball_point(level.midpoints[probe], r, return_length=True)
                if np.median(counts) >= ENTRY_NEIGHBOURS:
                    self._entry = lv
                    break
        return self._entry

    def proof(self, lv: int) -> Proof | None:
        """A proof that no grasp on level `lv`'s allowed faces is force-closed (None: none found, or
        a quality outside the L1 family, whose cones the proof is about)."""
        if lv not in self._proofs:
            q = self.strategies.quality
            proof = None
            if self.prove and isinstance(q, L1):
                level = self.hierarchy.levels[lv]
                ids = np.arange(level.n_faces) if self.allowed is None else np.flatnonzero(self.allowed[lv])
                proof = prove_no_force_closure(
                    level.midpoints[ids], level.normals[ids], self.hierarchy.center, q.mu, q.edges
                )
            self._proofs[lv] = proof
        return self._proofs[lv]

    def infeasibility(self) -> dict[str, Any] | None:
        """The result's `infeasible` entry: level 0's proof, and every level proven, or None when
        level 0 (where the answer lives) has no proof."""
        proof = self.proof(0)
        if proof is None:
            return None
        return {**proof.to_dict(), "levels": [lv for lv in range(self.top + 1) if self.proof(lv) is not None]}

    def objective(self, lv: int, hard: bool = False) -> LevelObjective:
        """A fresh objective (own look-up table) for level `lv`; `hard`: the feasible-only theta."""
        if lv not in self._quality:
            evaluator = level_quality(self.strategies.quality, self.hierarchy.levels[lv], self.hierarchy.center)
            if (
                not self.strategies.exhaustive
                and getattr(evaluator, "zero_unless_force_closed", False)
                and self.proof(lv) is not None
            ):
                allowed = None if self.allowed is None else self.allowed[lv]
                evaluator = ProvenNotForceClosed(evaluator, allowed)
            self._quality[lv] = evaluator
        s = self.strategies
        gf = self.grasp_filter
        return LevelObjective(
            self.hierarchy.levels[lv],
            self._quality[lv],
            s.reachability,
            s.reach,
            s.alpha,
            s.exhaustive,
            allowed=None if self.allowed is None else self.allowed[lv],
            grasp_filter=None if gf is None else (lambda rows: gf(lv, rows)),
            hard=hard,
            track_feasible=lv == 0 and s.objective == "feasible",
            deadline=self.deadline,
        )

    def extend(self, grasp: np.ndarray, lv: int) -> np.ndarray:
        """Eq. (5): carry a grasp of level lv + 1 to level lv by 6D nearest-face matching (the
        hierarchy's nearest tables when they decide, else the k-d tree over the allowed faces)."""
        if lv < len(self.hierarchy.nearest):
            allowed = None if self.allowed is None else self.allowed[lv]
            faces = match_from_table(self.hierarchy.nearest[lv][np.asarray(grasp)], allowed)
            if faces is not None:
                return faces
        matcher, ids = self._matcher(lv)
        return ids[matcher.match(self.hierarchy.levels[lv + 1].features[grasp])]

    def _matcher(self, lv: int) -> tuple[FaceMatcher, np.ndarray]:
        """The k-d tree over level lv's allowed faces, and their indices."""
        if lv not in self._matchers:
            ids = np.arange(self.hierarchy.levels[lv].n_faces)
            if self.allowed is not None:
                ids = np.flatnonzero(self.allowed[lv])
            self._matchers[lv] = (FaceMatcher(self.hierarchy.levels[lv].features[ids]), ids)
        return self._matchers[lv]

    def warm(self) -> None:
        """Build every level's evaluator (and matcher, without nearest tables) now, e.g. before forking workers."""
        for lv in range(self.top + 1):
            self.objective(lv)
            if lv < self.top and lv >= len(self.hierarchy.nearest):
                self._matcher(lv)
        warm_up = getattr(self._quality.get(0), "warm_up", None)
        if warm_up is not None:
            warm_up()

    def refine(self, grasp: np.ndarray, lv: int) -> tuple[Climb, LevelObjective]:
        """Alg. 2 on level lv."""
        objective = self.objective(lv)
        return hill_climb(objective, self.strategies.neighborhood, grasp), objective


def level_record(
    problem: Problem, lv: int, start: np.ndarray, climb: Climb, evaluations: int, candidates: int, t0: float
) -> LevelRecord:
    """The record of a climb on level `lv` from `start` (its work: `evaluations`, `candidates`);
    `problem.on_level(record)`, when set, hears of it (progress within a run)."""
    record = LevelRecord(
        level=lv,
        faces=problem.hierarchy.levels[lv].n_faces,
        start_faces=np.asarray(start).tolist(),
        end_faces=climb.faces.tolist(),
        steps=climb.steps,
        evaluations=evaluations,
        candidates=candidates,
        objective=climb.theta,
        quality=climb.quality,
        reachability=climb.reachability,
        path=climb.path,
        seconds=time.perf_counter() - t0,
    )
    if problem.on_level is not None:
        problem.on_level(record)
    return record


def ended(
    problem: Problem, seed: int, start: np.ndarray, faces: np.ndarray, levels: list[LevelRecord], **more: Any
) -> Run:
    """The run from `start` whose grasp is `faces`, where its last level record ends; `more`: the
    default run's fields (`strands`)."""
    last = levels[-1]
    q, reach = last.quality, last.reachability
    return Run(seed, np.asarray(start).tolist(), faces, last.objective, q, reach, levels=levels,
               feasible=problem.feasible(q, reach), **more)  # fmt: skip


def ending_at(
    problem: Problem, run: Run, to: Climb | np.ndarray, objective: LevelObjective, repaired: bool, jump: bool = False
) -> Run:
    """`run` ending on level 0 at `to` instead: a climb from the run's grasp (the repair's), a
    climb from elsewhere (`jump`: a kick's, whose start is a jump) or a grasp reached by a jump
    (the best feasible grasp met). Its level-0 record ends there too, so reports and the viewer
    show the grasp returned: the climb's moves are appended to the record's path and steps, a
    jump's landing to its `jumps`. `objective`: the run's level-0 objective, which scores `to`."""
    levels = list(run.levels)
    last = levels[-1] if levels and levels[-1].level == 0 else None
    if isinstance(to, Climb):
        faces, walk, steps = to.faces, to.path if jump else to.path[1:], to.steps
        jumps = [len(last.path)] if jump and last is not None else []
    else:
        faces, steps = np.asarray(to, dtype=np.int64), 0
        walk, jumps = [faces.tolist()], [len(last.path)] if last is not None else []
    theta, q, reach = objective.score(faces)
    if last is not None:
        levels[-1] = replace(last, end_faces=faces.tolist(), objective=theta, quality=q, reachability=reach,
                             path=last.path + walk, steps=last.steps + steps, jumps=last.jumps + jumps)  # fmt: skip
    return replace(run, faces=faces, objective=theta, quality=q, reachability=reach, levels=levels,
                   feasible=problem.feasible(q, reach), repaired=repaired)  # fmt: skip
