"""The multilevel refinement metaheuristic of Alg. 1, on a prebuilt hierarchy.

Coarsening (Alg. 1's first loop) is `hierarchy.build`, done once per mesh and shared by every
start; `refine_multilevel` is the rest of Alg. 1: initialise at the top, refine, then repeatedly
extend one level down and refine again, down to the original mesh.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.matching import FaceMatcher
from graspkit.search import Climb, LevelObjective, hill_climb, level_quality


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

    @property
    def evaluations(self) -> int:
        return sum(lv.evaluations for lv in self.levels)


class Problem:
    """A hierarchy with the per-level evaluators and matchers, built lazily and reused.

    `allowed` optionally holds, per level, which faces a contact may occupy (e.g. where a
    fingertip fits); `grasp_filter(level, rows)` optionally rejects whole grasps.
    """

    def __init__(
        self,
        hierarchy: Hierarchy,
        strategies: Strategies,
        allowed: list[np.ndarray] | None = None,
        grasp_filter: Callable[[int, np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.hierarchy, self.strategies = hierarchy, strategies
        self.allowed, self.grasp_filter = allowed, grasp_filter
        self._quality: dict[int, Any] = {}
        self._matchers: dict[int, tuple[FaceMatcher, np.ndarray]] = {}

    @property
    def top(self) -> int:
        return len(self.hierarchy.levels) - 1

    def objective(self, lv: int) -> LevelObjective:
        """A fresh objective (own look-up table) for level `lv`."""
        if lv not in self._quality:
            self._quality[lv] = level_quality(self.strategies.quality, self.hierarchy.levels[lv], self.hierarchy.center)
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
        )

    def extend(self, grasp: np.ndarray, lv: int) -> np.ndarray:
        """Eq. (5): carry a grasp of level lv + 1 to level lv by 6D nearest-face matching."""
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
        """Build every level's evaluator and matcher now (e.g. before forking workers)."""
        for lv in range(self.top + 1):
            self.objective(lv)
            if lv < self.top:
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
        run.levels.append(
            LevelRecord(
                level=lv,
                faces=problem.hierarchy.levels[lv].n_faces,
                start_faces=grasp.tolist(),
                end_faces=climb.faces.tolist(),
                steps=climb.steps,
                evaluations=objective.evaluations,
                candidates=objective.candidates,
                objective=climb.theta,
                quality=climb.quality,
                reachability=climb.reach,
                path=climb.path,
                seconds=time.perf_counter() - t0,
            )
        )
        grasp = climb.faces
    last = run.levels[-1]
    run.faces, run.objective, run.quality, run.reachability = grasp, last.objective, last.quality, last.reachability
    return run


def starts_for(problem: Problem, contacts: int, seed: int) -> np.ndarray:
    """The initialiser's top-level starts (S, m) for one seed."""
    rng = np.random.default_rng(seed)
    starts = problem.strategies.initializer(
        problem.hierarchy.levels[problem.top], contacts, rng, problem.objective(problem.top)
    )
    return np.atleast_2d(np.asarray(starts, dtype=np.int64))


_WORKER: Problem | None = None


def one_thread_per_worker() -> None:
    """Limit a worker process's BLAS to one thread: with one process per core, BLAS threads on
    top of them only fight over the cores (this machine lost up to a fifth of its speed-up)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _init_worker(problem: Problem) -> None:
    global _WORKER
    _WORKER = problem
    one_thread_per_worker()


def _run_task(task: tuple[np.ndarray, int]) -> Run:
    assert _WORKER is not None
    return refine_multilevel(_WORKER, task[0], task[1])


def run_all(
    problem: Problem,
    tasks: list[tuple[np.ndarray, int]],
    workers: int = 1,
    progress: Callable[[Run], None] | None = None,
) -> list[Run]:
    """Run every (start, seed) task, over `workers` processes when more than one; input order kept."""
    workers = max(1, min(workers, len(tasks)))
    if workers == 1:
        runs = []
        for task in tasks:
            runs.append(refine_multilevel(problem, *task))
            if progress:
                progress(runs[-1])
        return runs
    import multiprocessing as mp

    problem.warm()  # forked workers inherit the per-level data and the compiled kernels
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
    out: list[Run] = []
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(problem,)) as pool:
        for run in pool.map(_run_task, tasks):
            out.append(run)
            if progress:
                progress(run)
    return out


def default_workers(n_tasks: int) -> int:
    return max(
        1, min(n_tasks, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    )
