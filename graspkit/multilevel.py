"""The multilevel refinement metaheuristic of Alg. 1, on a prebuilt hierarchy.

Coarsening (Alg. 1's first loop) is `hierarchy.build`, done once per mesh and shared by every
start; `refine_multilevel` is the rest of Alg. 1: initialise at the top, refine, then repeatedly
extend one level down and refine again, down to the original mesh.

Two objectives (`Strategies.objective`):

- ``"paper"``: Alg. 1 exactly as published: one descent per start, the soft penalty of Eq. (2) on
  every level, runs ranked by theta. Sec. V's experiments use it.
- ``"feasible"`` (default): a run keeps the `beam` best distinct grasps per level (the best grasps
  through the start's first face and through random faces of a level fine enough for the reach
  bound), each carried to level 0 (grasps that meet merge); while the best level-0 grasp has been
  met by one strand only, more strands follow, one at a time from other random faces, up to
  `beam_max` (a best met twice is likely what more starts would find too; one met once says the
  starts disagree); on level 0 a grasp that is not force-closed and reachable gets a repair climb
  under the hard objective
  (only force-closed grasps, every reachable one above every unreachable one), and the run returns
  the best feasible grasp it met on level 0. Before the repair, `kicks` times, the run's best
  level-0 grasp is perturbed (every contact moved 2-4 rings away, the best of a few hundred such
  grasps) and climbed again, keeping the end when it is a better feasible grasp (`kick`: iterated
  local search; the better grasps a default run misses lie a few rings from where it ends, past
  worse grasps a 1-ring climb cannot cross). Runs are ranked feasible first, then by theta.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.infeasibility import Proof, ProvenNotForceClosed, prove_no_force_closure
from graspkit.matching import FaceMatcher, match_from_table
from graspkit.neighborhood import ring
from graspkit.plugin import contracts
from graspkit.quality import FORCE_CLOSURE_TOL, L1
from graspkit.search import IMPROVEMENT, Climb, LevelObjective, hill_climb, level_quality, product

#: the objectives a run can optimise (see the module docstring)
OBJECTIVES = ("feasible", "paper")
#: most grasps a beam start is chosen from (grasps through one top-level face and faces near it)
BEAM_START_ROWS = 500
#: a strand whose level-0 theta is within this share of the best strand's confirms it (`confirmed`)
CONFIRM_TOL = 0.01
#: faces within 2r a face needs (median) on the level where the beam starts
ENTRY_NEIGHBOURS = 12
#: random reachable grasps of level 0 a time budget's quick first run starts from the best of
QUICK_SAMPLES = 2000
#: draws per attempt, and attempts, `sampled_start` makes to find QUICK_SAMPLES reachable grasps
QUICK_DRAWS, QUICK_ATTEMPTS = 8 * QUICK_SAMPLES, 8
#: ring distances (nearest, farthest) of the faces a kick moves every contact to
KICK_RINGS = (2, 4)
#: random grasps a kick draws from its shells' product; its climb starts from the best of them
KICK_SAMPLES = 300


@dataclass
class Strategies:
    """The pluggable parts of the search and the objective's constants."""

    quality: Any
    reachability: Callable[[np.ndarray], np.ndarray]
    neighborhood: Callable[..., list[np.ndarray]]
    initializer: Any
    reach: float = 0.5
    alpha: float = 4.0
    exhaustive: bool = False
    objective: str = "feasible"  # or "paper": Alg. 1 and Eq. (2) as published (module docstring)
    beam: int = 4  # grasps the "feasible" objective keeps on every level from its entry level down to level 0
    beam_max: int = 6  # most strands a "feasible" run starts: more follow the beam until its best is confirmed
    kicks: int = 6  # "feasible": level-0 perturb-and-climb rounds from the run's best grasp (`kick`)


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
    """What a run's kicks did (`kick`)."""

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


def refine_multilevel(problem: Problem, start: np.ndarray, seed: int = 0) -> Run:
    """Alg. 1 from a top-level start: refine, then extend and refine down to level 0."""
    grasp = np.asarray(start, dtype=np.int64)
    run = Run(seed, grasp.tolist(), grasp, 0.0, 0.0, 0.0)
    for lv in range(problem.top, -1, -1):
        t0 = time.perf_counter()
        if lv < problem.top:
            grasp = problem.extend(grasp, lv)
        climb, objective = problem.refine(grasp, lv)
        run.levels.append(_record(problem, lv, grasp, climb, objective.evaluations, objective.candidates, t0))
        grasp = climb.faces
    return _finish(problem, run, run.levels[-1], grasp)


def _record(
    problem: Problem, lv: int, start: np.ndarray, climb: Climb, evaluations: int, candidates: int, t0: float
) -> LevelRecord:
    return LevelRecord(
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


def _finish(problem: Problem, run: Run, last: LevelRecord, grasp: np.ndarray) -> Run:
    run.faces, run.objective, run.quality, run.reachability = grasp, last.objective, last.quality, last.reachability
    run.feasible = problem.feasible(run.quality, run.reachability)
    return run


@dataclass
class _Strand:
    """One grasp of a run's beam and the levels it came through."""

    faces: np.ndarray
    climb: Climb | None = None
    levels: list[LevelRecord] = field(default_factory=list)
    count: int = 1  # strands merged into this one on the way down, itself included (a lower bound:
    # a strand merged into one that later merged elsewhere adds to the first)


def beam_starts(
    problem: Problem,
    contacts: int,
    rng: np.random.Generator,
    count: int,
    lv: int,
    objective: LevelObjective | None = None,
) -> np.ndarray:
    """Up to `count` starts (S, m) on level `lv`: `face_start` through each of `count` random
    allowed faces. `objective`: the level's objective whose look-up table the climbs from these
    starts will use."""
    if count <= 0:
        return np.zeros((0, contacts), dtype=np.int64)
    objective = objective or problem.objective(lv)
    ids = _allowed_ids(objective)
    if len(ids) < contacts:
        return np.zeros((0, contacts), dtype=np.int64)
    out = []
    for f in rng.choice(ids, size=min(count, len(ids)), replace=False).tolist():
        grasp = face_start(objective, contacts, f)
        if grasp is not None:
            out.append(grasp)
    return np.asarray(out, dtype=np.int64).reshape(-1, contacts)


def face_start(objective: LevelObjective, contacts: int, face: int) -> np.ndarray | None:
    """The grasp through `face` with the highest theta (exact, by the pruned search) among grasps
    of `face` and the allowed faces nearest to it (as many as keep the product below
    BEAM_START_ROWS grasps); None if the grasp filter rejects them all. A start that is near
    force closure and within reach, so its climb is short (a random start climbs far)."""
    level, ids = objective.level, _allowed_ids(objective)
    near = len(ids) - 1
    while near > contacts - 1 and math.comb(near, contacts - 1) > BEAM_START_ROWS:
        near -= 1
    d = np.linalg.norm(level.midpoints[ids] - level.midpoints[face], axis=1)
    others = ids[np.argsort(d, kind="stable")]
    others = others[others != face][:near]
    rows = product([np.array([face])] + [others] * (contacts - 1))
    if objective.grasp_filter is not None:
        rows = rows[objective.grasp_filter(rows)]
    if not len(rows):
        return None
    i, _ = objective.best(rows, rows[0])
    return rows[i] if i >= 0 else None


def _allowed_ids(objective: LevelObjective) -> np.ndarray:
    """The faces of the objective's level a contact may occupy."""
    return np.arange(objective.level.n_faces) if objective.allowed is None else np.flatnonzero(objective.allowed)


def sampled_start(
    problem: Problem, objective: LevelObjective, contacts: int, rng: np.random.Generator, size: int = QUICK_SAMPLES
) -> np.ndarray | None:
    """The best (exact, by the pruned search) of up to `size` uniformly drawn grasps of level 0
    with distinct allowed faces, R <= r and past the grasp filter; None if none is force-closed.

    A time budget's first answer at the cost of one chunk of random sampling: on meshes where a
    full run is slow (thin parts, long climbs) it gives an answer long before the first run ends.
    """
    ids = _allowed_ids(objective)
    if len(ids) < contacts:
        return None
    kept: list[np.ndarray] = []
    have = 0
    for _ in range(QUICK_ATTEMPTS):
        rows = ids[rng.integers(len(ids), size=(QUICK_DRAWS, contacts))]
        srt = np.sort(rows, axis=1)
        rows = rows[np.all(srt[:, 1:] != srt[:, :-1], axis=1)]
        rows = rows[objective.penalties(rows)[0] <= problem.strategies.reach]
        if objective.grasp_filter is not None and len(rows):
            rows = rows[objective.grasp_filter(rows)]
        kept.append(rows[: size - have])
        have += len(kept[-1])
        if have >= size:
            break
    rows = np.concatenate(kept)
    if not len(rows):
        return None
    i, theta = objective.best(rows, rows[0])
    return rows[i] if i >= 0 and theta > FORCE_CLOSURE_TOL else None


def refine_beam(
    problem: Problem, start: np.ndarray, seed: int = 0, beam: int | None = None, quick: bool = False
) -> Run:
    """graspkit's default run: Alg. 1 over a beam of grasps, then the level-0 repair (module docstring).

    The beam starts on the entry level with `face_start` through the first face of `start` (the
    initialiser's grasp carried down to the entry level; cheaper and no worse than climbing from
    the random grasp itself, which starts far from force closure) and `beam_starts` through
    `beam - 1` random faces (drawn from `seed`); every level refines each kept grasp and every
    distinct one goes down (two strands that reach the same grasp merge), so the run compares its
    strands on level 0, where a coarse level's ranking of them often misleads. Until two strands
    end at (or within CONFIRM_TOL of) the best feasible grasp, one more strand is started from
    another random face of the entry level, up to the strategies' `beam_max` strands in all
    (`confirmed`; `Run.strands` says how many ran). Then the strategies' `kicks` (`kick`).
    `beam` defaults to the strategies'; with 1 this is Alg. 1 from `start` plus the repair. `quick` (the first run of a time budget): a level-0
    climb from the best of a chunk of random reachable grasps (`sampled_start`), or, if that finds
    none force-closed, the single strand from `face_start` on the entry level.
    """
    s = problem.strategies
    width = s.beam if beam is None else beam
    grasp = np.asarray(start, dtype=np.int64)
    if quick:
        run = _quick(problem, grasp, seed)
        if run is not None:
            return run
        width = 1
    contacts = len(grasp)
    rng = np.random.default_rng([seed, 1])  # independent of the initialiser's draws from `seed`
    entry = problem.entry_level()
    objectives = {entry: problem.objective(entry)}  # one look-up table per level, shared by the beam and its starts
    if width == 1 and not quick:  # Alg. 1 from `start`, one strand from the top
        strands, begin = [_Strand(grasp)], problem.top
    else:
        anchor = grasp
        for lv in range(problem.top - 1, entry - 1, -1):
            anchor = problem.extend(anchor, lv)
        first = face_start(objectives[entry], contacts, int(anchor[0]))
        strands, begin = [_Strand(anchor if first is None else first)], entry
        strands += [_Strand(g) for g in beam_starts(problem, contacts, rng, width - 1, entry, objectives[entry])]
    seen: dict[int, dict[tuple[int, ...], _Strand]] = {}
    started, used = len(strands), [t.faces for t in strands]
    strands = _descend(problem, strands, begin, objectives, seen)
    if width > 1 and not quick:
        extra = _extra_faces(objectives[entry], rng, used)
        limit = max(width, s.beam_max)
        while started < limit and not confirmed(problem, strands):
            grasp_f = next((g for f in extra if (g := face_start(objectives[entry], contacts, f)) is not None), None)
            if grasp_f is None:
                break
            started += 1
            strands = _keep(problem, strands + _descend(problem, [_Strand(grasp_f)], entry, objectives, seen), started)
    best = strands[0]
    # `start` stays the initialiser's; levels[0].start_faces shows where the kept grasp began
    run = Run(seed, grasp.tolist(), best.faces, 0.0, 0.0, 0.0, levels=best.levels, strands=started)
    _finish(problem, run, best.levels[-1], best.faces)
    if width > 1 and not quick and s.kicks > 0:
        run = kick(problem, run, objectives[0], np.random.default_rng([seed, 3]), s.kicks)
    return repair(problem, run, objectives[0])


def _descend(
    problem: Problem,
    strands: list[_Strand],
    begin: int,
    objectives: dict[int, LevelObjective],
    seen: dict[int, dict[tuple[int, ...], _Strand]],
) -> list[_Strand]:
    """Refine `strands` on level `begin`, then extend and refine each level down to level 0; the
    distinct ones that reach level 0, best first. A strand whose grasp after a level's climb
    another strand already had there (`seen`, per level) merges into it: the climbs are
    deterministic, so it would follow that strand down."""
    s = problem.strategies
    for lv in range(begin, -1, -1):
        if lv not in objectives:
            objectives[lv] = problem.objective(lv)
        objective = objectives[lv]
        if lv < begin:
            for strand in strands:
                strand.faces = problem.extend(strand.faces, lv)
        at = seen.setdefault(lv, {})
        kept = []
        for strand in strands:
            t0 = time.perf_counter()
            ev, cand = objective.evaluations, objective.candidates
            origin = strand.faces
            strand.climb = hill_climb(objective, s.neighborhood, origin)
            strand.faces = strand.climb.faces
            strand.levels.append(
                _record(problem, lv, origin, strand.climb, objective.evaluations - ev, objective.candidates - cand, t0)
            )
            key = tuple(sorted(strand.faces.tolist()))
            if key in at:
                at[key].count += strand.count
            else:
                at[key] = strand
                kept.append(strand)
        strands = kept
    return _keep(problem, strands, len(strands))


def confirmed(problem: Problem, strands: list[_Strand]) -> bool:
    """Whether the best of `strands` (level 0, best first) is feasible and at least two strands
    ended at it or within CONFIRM_TOL of its theta: a best grasp met by one strand only is
    evidence that other starts would find other, possibly better, grasps."""
    best = strands[0].climb
    if best is None or not problem.feasible(best.quality, best.reachability):
        return False
    floor = best.theta - CONFIRM_TOL * abs(best.theta)
    close = [
        t.count for t in strands if problem.feasible(t.climb.quality, t.climb.reachability) and t.climb.theta >= floor
    ]
    return sum(close) >= 2


def _extra_faces(objective: LevelObjective, rng: np.random.Generator, used: list[np.ndarray]) -> Iterator[int]:
    """The allowed faces of the entry level in a random order (from `rng`), without the faces
    the beam's starts already use: where the strands added by `refine_beam` start."""
    ids = _allowed_ids(objective)
    taken = np.unique(np.concatenate(used)) if used else np.zeros(0, dtype=np.int64)
    return iter(rng.permutation(ids[~np.isin(ids, taken)]).tolist())


def kick(problem: Problem, run: Run, objective: LevelObjective, rng: np.random.Generator, kicks: int) -> Run:
    """Iterated local search on level 0 from the run's grasp: `kicks` times, draw KICK_SAMPLES
    grasps whose every contact lies KICK_RINGS rings from the best grasp's, climb from the best of
    them (exact, by the pruned search) and keep the end if it is feasible with a higher Q.

    The run's climbs end in a few local optima, seed after seed; better ones often lie 2-4 rings
    away, behind grasps worse than the run's (a 1-ring climb cannot cross them, a 3-ring product
    scan can but costs several runs). A kick jumps there and lets the climb find the peak.
    `objective` is the run's level-0 objective (its look-up table gains the kicks' grasps).
    A level proven to have no force-closed grasp has nothing to find: no kicks.
    """
    if problem.proof(0) is not None:
        return run
    t0 = time.perf_counter()
    ev, cand = objective.evaluations, objective.candidates
    near, far = KICK_RINGS
    adjacency = objective.level.adjacency
    best = run
    tried = improved = 0
    for _ in range(kicks):
        shells = []
        for f in best.faces.tolist():
            shell = np.setdiff1d(ring(adjacency, f, far), ring(adjacency, f, near - 1), assume_unique=True)
            shells.append(shell if objective.allowed is None else shell[objective.allowed[shell]])
        if any(len(shell) == 0 for shell in shells):
            break
        tried += 1
        rows = np.stack([rng.choice(shell, size=KICK_SAMPLES) for shell in shells], axis=1)
        srt = np.sort(rows, axis=1)
        rows = rows[np.all(srt[:, 1:] != srt[:, :-1], axis=1)]
        if objective.grasp_filter is not None and len(rows):
            rows = rows[objective.grasp_filter(rows)]
        i, theta = objective.best(rows, best.faces)
        if i < 0 or not theta > FORCE_CLOSURE_TOL:
            continue
        climb = hill_climb(objective, problem.strategies.neighborhood, rows[i])
        if problem.feasible(climb.quality, climb.reachability) and (
            not best.feasible or climb.quality > best.quality + IMPROVEMENT
        ):
            best = _replace(problem, best, climb, objective, repaired=best.repaired, jump=True)
            improved += 1
    work = KickRecord(
        tried, improved, objective.evaluations - ev, objective.candidates - cand, time.perf_counter() - t0
    )
    levels = list(best.levels)  # a new list: the strand's own records stay as they were
    if levels and levels[-1].level == 0:  # level 0's record holds the kicks' work
        last = levels[-1]
        levels[-1] = replace(last, evaluations=last.evaluations + work.evaluations,
                             candidates=last.candidates + work.candidates, seconds=last.seconds + work.seconds)  # fmt: skip
    return replace(best, levels=levels, kicks=work)


def _quick(problem: Problem, start: np.ndarray, seed: int) -> Run | None:
    """A time budget's first run: a level-0 climb from the best of QUICK_SAMPLES random reachable
    grasps (`sampled_start`), then the repair; None when sampling finds no force-closed grasp."""
    objective = problem.objective(0)
    t0 = time.perf_counter()
    first = sampled_start(problem, objective, len(start), np.random.default_rng([seed, 2]))
    if first is None:
        return None
    climb = hill_climb(objective, problem.strategies.neighborhood, first)
    # the sampled chunk's exact hulls count as this level's work
    record = _record(problem, 0, first, climb, objective.evaluations, objective.candidates, t0)
    run = Run(seed, np.asarray(start).tolist(), climb.faces, 0.0, 0.0, 0.0, levels=[record])
    _finish(problem, run, record, climb.faces)
    return repair(problem, run, objective)


def _keep(problem: Problem, strands: list[_Strand], width: int) -> list[_Strand]:
    """The `width` best strands with distinct grasps: feasible first, then theta; ties keep order."""
    seen: set[tuple[int, ...]] = set()
    distinct = []
    for strand in strands:
        key = tuple(sorted(strand.faces.tolist()))
        if key not in seen:
            seen.add(key)
            distinct.append(strand)
    distinct.sort(key=lambda t: (not problem.feasible(t.climb.quality, t.climb.reachability), -t.climb.theta))
    return distinct[:width]


def repair(problem: Problem, run: Run, objective: LevelObjective | None = None) -> Run:
    """Make an infeasible level-0 result feasible where the search allows it.

    A run that ends not force-closed or beyond the reach bound climbs once more on level 0 under
    the hard objective (force closure kept, every reachable grasp above every unreachable one).
    Then the best feasible grasp met on level 0 (the look-up table of `objective`, the level-0
    objective the run used) replaces the result if it is better. A feasible run is never made worse.
    """
    if objective is None:
        objective = problem.objective(0)
    best = run
    if not run.feasible:
        hard = problem.objective(0, hard=True)
        hard.table, hard.feasible_q = objective.table, objective.feasible_q  # exact Q values carry over
        climb = hill_climb(hard, problem.strategies.neighborhood, run.faces)
        objective.evaluations += hard.evaluations
        q, reach = climb.quality, climb.reachability
        if problem.feasible(q, reach):
            best = _replace(problem, run, climb, objective)
    met = _best_feasible_met(problem, objective)
    if met is not None and (not best.feasible or met[1] > best.quality + 1e-12):
        best = _replace(problem, run, _in_slots(met[0], best.faces, objective.level.midpoints), objective)
    return best


def _replace(
    problem: Problem,
    run: Run,
    to: Climb | np.ndarray,
    objective: LevelObjective,
    repaired: bool = True,
    jump: bool = False,
) -> Run:
    """`run` ending on level 0 at `to` instead: a climb from the run's grasp (the repair's), a
    climb from elsewhere (`jump`: a kick's, whose start is a jump) or a grasp reached by a jump (the
    best feasible grasp met). Its level-0 record ends there too,
    so reports and the viewer show the grasp returned: the climb's moves are appended to the
    record's path and steps, a jump's landing to its `jumps`."""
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
    out = Run(run.seed, run.start, faces, theta, q, reach, levels=levels, repaired=repaired, strands=run.strands,
              kicks=run.kicks)  # fmt: skip
    out.feasible = problem.feasible(q, reach)
    return out


def _in_slots(faces: np.ndarray, previous: np.ndarray, midpoints: np.ndarray) -> np.ndarray:
    """`faces` (a look-up table's sorted key) reordered so that slot s holds the face nearest to
    `previous[s]` (greedily, slot by slot): contacts keep their slots along a recorded path."""
    left = list(np.asarray(faces).tolist())
    out = []
    for f in np.asarray(previous).tolist():
        d = [float(np.linalg.norm(midpoints[g] - midpoints[f])) for g in left]
        out.append(left.pop(int(np.argmin(d))))
    return np.asarray(out, dtype=np.int64)


def _best_feasible_met(problem: Problem, objective: LevelObjective) -> tuple[np.ndarray, float] | None:
    """The feasible grasp with the highest Q in a level's look-up table (None if there is none)."""
    if not objective.table:
        return None
    keys = np.array(list(objective.table.keys()), dtype=np.int64)
    q = np.array(list(objective.table.values()))
    ok = q > FORCE_CLOSURE_TOL
    if not ok.any():
        return None
    keys, q = keys[ok], q[ok]
    reach, _ = objective.penalties(keys)
    ok = reach <= problem.strategies.reach
    if objective.allowed is not None:
        ok &= objective.allowed[keys].all(axis=1)
    if objective.grasp_filter is not None and ok.any():
        ok[ok] = objective.grasp_filter(keys[ok])
    if not ok.any():
        return None
    i = int(np.flatnonzero(ok)[np.argmax(q[ok])])
    return keys[i], float(q[i])


def run_one(problem: Problem, start: np.ndarray, seed: int = 0, beam: int | None = None, quick: bool = False) -> Run:
    """One run under the strategies' objective: `refine_beam` ("feasible"; `beam` overrides the
    strategies' width, `quick` is a time budget's first run) or Alg. 1 ("paper")."""
    if problem.strategies.objective == "paper":
        run = refine_multilevel(problem, start, seed)
    else:
        run = refine_beam(problem, start, seed, beam, quick)
    run.infeasible = problem.infeasibility()
    return run


def starts_for(problem: Problem, contacts: int, seed: int) -> np.ndarray:
    """The initialiser's top-level starts (S, m) for one seed."""
    rng = np.random.default_rng(seed)
    top = problem.hierarchy.levels[problem.top]
    starts = problem.strategies.initializer(top, contacts, rng, problem.objective(problem.top))
    allowed = None if problem.allowed is None else problem.allowed[problem.top]
    return contracts.starts(starts, contacts, top.n_faces, allowed)
