"""The default run's strands: a beam of grasps carried down Alg. 1's levels together.

A strand is one grasp on its way down: refined on a level, extended to the next (as in Alg. 1),
refined again, down to level 0. A run's strands start on its entry level
(`Problem.entry_level`): through the first face of the initialiser's start (`face_start`) and
through random faces (`beam_starts`). Every level refines each strand and extends the distinct
ones; strands that reach the same grasp merge (`descend`), so the strands are compared on level
0, where a coarse level's ranking of them often misleads. While the best level-0 grasp has been
met by one strand only (`confirmed`), more strands follow, one at a time (`confirm`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from graspkit.multilevel import LevelRecord, Problem, Run, ended, level_record
from graspkit.search import Climb, LevelObjective, hill_climb, product

#: most grasps a strand's start is chosen from (grasps through one face and the faces nearest it)
BEAM_START_ROWS = 500
#: a strand whose level-0 theta is within this share of the best strand's confirms it (`confirmed`)
CONFIRM_TOL = 0.01

#: a grasp as a look-up key: its faces, sorted
Key = tuple[int, ...]


@dataclass
class Strand:
    """One grasp of a run's beam and the levels it came through."""

    faces: np.ndarray
    climb: Climb | None = None
    levels: list[LevelRecord] = field(default_factory=list)
    count: int = 1  # strands merged into this one on the way down, itself included (a lower bound:
    # a strand merged into one that later merged elsewhere adds to the first)


@dataclass
class Beam:
    """A run's strands and what they share: one objective (look-up table) per level, the
    grasps each level's strands reached (where later strands merge), and the random stream the
    strands' start faces are drawn from."""

    problem: Problem
    start: np.ndarray  # the initialiser's top-level start
    seed: int
    rng: np.random.Generator
    objectives: dict[int, LevelObjective]
    strands: list[Strand] = field(default_factory=list)  # the distinct level-0 ends, best first
    started: int = 0  # strands started, the merged ones included
    used: list[np.ndarray] = field(default_factory=list)  # the first strands' start grasps
    seen: dict[int, dict[Key, Strand]] = field(default_factory=dict)  # per level: grasp -> strand

    @property
    def level0(self) -> LevelObjective:
        """Level 0's objective: its look-up table holds every level-0 grasp the strands compared."""
        return self.objectives[0]

    def run(self) -> Run:
        """The run of the best strand (`start` stays the initialiser's; its level-0 record's
        start_faces show where the kept grasp began)."""
        best = self.strands[0]
        return ended(self.problem, self.seed, self.start, best.faces, list(best.levels), strands=self.started)


def from_top(problem: Problem, start: np.ndarray, seed: int) -> Beam:
    """One strand from the initialiser's start on the top level, carried to level 0: Alg. 1,
    with the level-0 look-up table kept for the repair."""
    grasp = np.asarray(start, dtype=np.int64)
    beam = _beam(problem, grasp, seed)
    return replace(beam, strands=descend(beam, [Strand(grasp)], problem.top), started=1)


def on_entry(problem: Problem, start: np.ndarray, seed: int, width: int) -> Beam:
    """`width` strands from the entry level, carried to level 0: the best grasp through the
    first face of `start` carried down to the entry level (`face_start`; cheaper and no worse
    than climbing from the random grasp itself, which starts far from force closure) and
    `width - 1` through random faces (`beam_starts`, drawn from `seed`)."""
    grasp = np.asarray(start, dtype=np.int64)
    beam = _beam(problem, grasp, seed)
    entry, objective = problem.entry_level(), beam.objectives[problem.entry_level()]
    anchor = grasp
    for lv in range(problem.top - 1, entry - 1, -1):
        anchor = problem.extend(anchor, lv)
    first = face_start(objective, len(grasp), int(anchor[0]))
    strands = [Strand(anchor if first is None else first)]
    strands += [Strand(g) for g in beam_starts(problem, len(grasp), beam.rng, width - 1, entry, objective)]
    used = [t.faces for t in strands]
    return replace(beam, strands=descend(beam, strands, entry), started=len(strands), used=used)


def _beam(problem: Problem, start: np.ndarray, seed: int) -> Beam:
    """A beam without strands: the entry level's objective ready for the starts drawn on it."""
    rng = np.random.default_rng([seed, 1])  # independent of the initialiser's draws from `seed`
    entry = problem.entry_level()
    return Beam(problem, start, seed, rng, {entry: problem.objective(entry)})


def confirm(beam: Beam, limit: int) -> Beam:
    """More strands, one at a time from other random faces of the entry level, each carried to
    level 0, until the best grasp is `confirmed` or `limit` strands have started."""
    problem, entry = beam.problem, beam.problem.entry_level()
    objective = beam.objectives[entry]
    contacts = len(beam.start)
    extra = _extra_faces(objective, beam.rng, beam.used)
    strands, started = beam.strands, beam.started
    while started < limit and not confirmed(problem, strands):
        grasp = next((g for f in extra if (g := face_start(objective, contacts, f)) is not None), None)
        if grasp is None:
            break
        started += 1
        strands = _keep(problem, strands + descend(beam, [Strand(grasp)], entry), started)
    return replace(beam, strands=strands, started=started)


def descend(beam: Beam, strands: list[Strand], begin: int) -> list[Strand]:
    """Refine `strands` on level `begin`, then extend and refine each level down to level 0; the
    distinct ones that reach level 0, best first. A strand whose grasp after a level's climb
    another strand already had there (`beam.seen`, per level) merges into it: the climbs are
    deterministic, so it would follow that strand down."""
    problem = beam.problem
    for lv in range(begin, -1, -1):
        if lv not in beam.objectives:
            beam.objectives[lv] = problem.objective(lv)
        objective = beam.objectives[lv]
        if lv < begin:
            for strand in strands:
                strand.faces = problem.extend(strand.faces, lv)
        at = beam.seen.setdefault(lv, {})
        kept = []
        for strand in strands:
            t0 = time.perf_counter()
            ev, cand = objective.evaluations, objective.candidates
            origin = strand.faces
            strand.climb = hill_climb(objective, problem.strategies.neighborhood, origin)
            strand.faces = strand.climb.faces
            work = objective.evaluations - ev, objective.candidates - cand
            strand.levels.append(level_record(problem, lv, origin, strand.climb, *work, t0))
            key = tuple(sorted(strand.faces.tolist()))
            if key in at:
                at[key].count += strand.count
            else:
                at[key] = strand
                kept.append(strand)
        strands = kept
    return _keep(problem, strands, len(strands))


def confirmed(problem: Problem, strands: list[Strand]) -> bool:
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


def _keep(problem: Problem, strands: list[Strand], width: int) -> list[Strand]:
    """The `width` best strands with distinct grasps: feasible first, then theta; ties keep order."""
    seen: set[Key] = set()
    distinct = []
    for strand in strands:
        key = tuple(sorted(strand.faces.tolist()))
        if key not in seen:
            seen.add(key)
            distinct.append(strand)
    distinct.sort(key=lambda t: (not problem.feasible(t.climb.quality, t.climb.reachability), -t.climb.theta))
    return distinct[:width]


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
    ids = allowed_ids(objective)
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
    level, ids = objective.level, allowed_ids(objective)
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


def _extra_faces(objective: LevelObjective, rng: np.random.Generator, used: list[np.ndarray]) -> Iterator[int]:
    """The allowed faces of the entry level in a random order (from `rng`), without the faces
    the first strands' starts use: where `confirm`'s strands start."""
    ids = allowed_ids(objective)
    taken = np.unique(np.concatenate(used)) if used else np.zeros(0, dtype=np.int64)
    return iter(rng.permutation(ids[~np.isin(ids, taken)]).tolist())


def allowed_ids(objective: LevelObjective) -> np.ndarray:
    """The faces of the objective's level a contact may occupy."""
    return np.arange(objective.level.n_faces) if objective.allowed is None else np.flatnonzero(objective.allowed)
