"""The default run's kicks: iterated local search on level 0 from the run's best grasp.

A run's climbs end in a few local optima, seed after seed; better ones often lie 2-4 rings away,
behind grasps worse than the run's (a 1-ring climb cannot cross them, a 3-ring product scan can
but costs several runs). A kick jumps there and lets the climb find the peak.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from graspkit.multilevel import KickRecord, Problem, Run, ending_at
from graspkit.neighborhood import ring
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.search import IMPROVEMENT, LevelObjective, hill_climb

#: ring distances (nearest, farthest) of the faces a kick moves every contact to
KICK_RINGS = (2, 4)
#: random grasps a kick draws from its shells' product; its climb starts from the best of them
KICK_SAMPLES = 300


def kick(problem: Problem, run: Run, objective: LevelObjective, rng: np.random.Generator, kicks: int) -> Run:
    """`run` after `kicks` kicks: each draws KICK_SAMPLES grasps whose every contact lies
    KICK_RINGS rings from the best grasp's, climbs from the best of them (exact, by the pruned
    search) and keeps the end if it is feasible with a higher Q.

    `objective` is the run's level-0 objective (its look-up table gains the kicks' grasps); the
    returned run's level-0 record holds the kicks' work and its `kicks` says what they did. No
    kicks (the run as it is) when `kicks` is 0 or level 0 is proven to have no force-closed grasp.
    """
    if kicks <= 0 or problem.proof(0) is not None:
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
            best = ending_at(problem, best, climb, objective, repaired=best.repaired, jump=True)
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
