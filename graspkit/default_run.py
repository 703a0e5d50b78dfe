"""graspkit's default run (``--objective feasible``): Alg. 1 over a beam of strands, then level 0.

`default_run` is the whole of it, step by step: strands over the levels, confirmation strands,
kicks, the repair and the best feasible grasp met (docs/algorithm.md says why each step is there).
`quick_run` is a time budget's first run, an answer early: a level-0 climb from the best of a
chunk of random reachable grasps, then the repair and the best grasp met.
"""

from __future__ import annotations

import time

import numpy as np

from graspkit import strands
from graspkit.kicks import kick
from graspkit.multilevel import Problem, Run, ended, level_record
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.repair import best_met, repair
from graspkit.search import LevelObjective, hill_climb

#: random reachable grasps of level 0 a time budget's quick first run starts from the best of
QUICK_SAMPLES = 2000
#: draws per attempt, and attempts, `sampled_start` makes to find QUICK_SAMPLES reachable grasps
QUICK_DRAWS, QUICK_ATTEMPTS = 8 * QUICK_SAMPLES, 8


def default_run(problem: Problem, start: np.ndarray, seed: int = 0, width: int | None = None) -> Run:
    """The default run from the initialiser's top-level `start`, its random draws from `seed`.

    `width` strands (default: the strategies' `beam`) start on the entry level and go down to
    level 0 together; more follow until two end at the best feasible grasp (at most `beam_max` in
    all); the best strand's grasp is kicked `kicks` times; an infeasible result gets the repair
    climb; the best feasible grasp met on level 0 replaces the result if it is better. With a
    width of 1: Alg. 1 from `start` (top level down), the repair and the best grasp met.
    """
    s = problem.strategies
    width = s.beam if width is None else width
    if width == 1:
        beam = strands.from_top(problem, start, seed)
        return best_met(problem, repair(problem, beam.run(), beam.level0), beam.level0)
    beam = strands.on_entry(problem, start, seed, width)  # strands over the levels
    beam = strands.confirm(beam, max(width, s.beam_max))  # confirmation strands
    run = kick(problem, beam.run(), beam.level0, np.random.default_rng([seed, 3]), s.kicks)
    run = repair(problem, run, beam.level0)  # the level-0 steps share the strands' look-up table
    return best_met(problem, run, beam.level0)


def quick_run(problem: Problem, start: np.ndarray, seed: int = 0) -> Run:
    """A time budget's first run: a level-0 climb from the best of QUICK_SAMPLES random reachable
    grasps (`sampled_start`; or, if it finds none force-closed, the one strand through the first
    face of `start` on the entry level), then the repair and the best feasible grasp met."""
    objective = problem.objective(0)
    t0 = time.perf_counter()
    first = sampled_start(problem, objective, len(start), np.random.default_rng([seed, 2]))
    if first is None:
        beam = strands.on_entry(problem, start, seed, 1)
        run, objective = beam.run(), beam.level0
    else:
        climb = hill_climb(objective, problem.strategies.neighborhood, first)
        # the sampled chunk's exact hulls count as this level's work
        record = level_record(problem, 0, first, climb, objective.evaluations, objective.candidates, t0)
        run = ended(problem, seed, start, climb.faces, [record])
    return best_met(problem, repair(problem, run, objective), objective)


def sampled_start(
    problem: Problem, objective: LevelObjective, contacts: int, rng: np.random.Generator, size: int = QUICK_SAMPLES
) -> np.ndarray | None:
    """The best (exact, by the pruned search) of up to `size` uniformly drawn grasps of level 0
    with distinct allowed faces, R <= r and past the grasp filter; None if none is force-closed.

    A time budget's first answer at the cost of one chunk of random sampling: on meshes where a
    full run is slow (thin parts, long climbs) it gives an answer long before the first run ends.
    """
    ids = strands.allowed_ids(objective)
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
