"""The default run's last steps on level 0: the repair climb and the best feasible grasp met.

A run promises a force-closed grasp within the reach bound whenever it met one: a result that is
not feasible climbs once more under the hard objective (`repair`), and the best feasible grasp
in the run's level-0 look-up table replaces the result when it is better (`best_met`).
"""

from __future__ import annotations

import numpy as np

from graspkit.multilevel import Problem, Run, ending_at
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.search import LevelObjective, hill_climb


def repair(problem: Problem, run: Run, objective: LevelObjective) -> Run:
    """`run` made feasible where one more climb on level 0 under the hard objective (force
    closure kept, every reachable grasp above every unreachable one) reaches a force-closed,
    reachable grasp; a feasible run, or one the climb cannot make feasible, as it is.
    `objective`: the run's level-0 objective, whose exact Q values the climb reuses."""
    if run.feasible:
        return run
    hard = problem.objective(0, hard=True)
    hard.table, hard.feasible_q = objective.table, objective.feasible_q  # exact Q values carry over
    climb = hill_climb(hard, problem.strategies.neighborhood, run.faces)
    objective.evaluations += hard.evaluations
    if not problem.feasible(climb.quality, climb.reachability):
        return run
    return ending_at(problem, run, climb, objective, repaired=True)


def best_met(problem: Problem, run: Run, objective: LevelObjective) -> Run:
    """`run` ending at the feasible grasp with the highest Q in `objective`'s look-up table (the
    run's level-0 objective: every grasp it compared there) when that is better than the run's
    (any feasible grasp beats an infeasible result); else the run as it is. Never worse."""
    met = _best_feasible(problem, objective)
    if met is None or (run.feasible and not met[1] > run.quality + 1e-12):
        return run
    return ending_at(problem, run, _in_slots(met[0], run.faces, objective.level.midpoints), objective, repaired=True)


def _in_slots(faces: np.ndarray, previous: np.ndarray, midpoints: np.ndarray) -> np.ndarray:
    """`faces` (a look-up table's sorted key) reordered so that slot s holds the face nearest to
    `previous[s]` (greedily, slot by slot): contacts keep their slots along a recorded path."""
    left = list(np.asarray(faces).tolist())
    out = []
    for f in np.asarray(previous).tolist():
        d = [float(np.linalg.norm(midpoints[g] - midpoints[f])) for g in left]
        out.append(left.pop(int(np.argmin(d))))
    return np.asarray(out, dtype=np.int64)


def _best_feasible(problem: Problem, objective: LevelObjective) -> tuple[np.ndarray, float] | None:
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
