"""Many runs of one problem: restarts over worker processes, and the anytime time budget.

`run_all` runs (start, seed) tasks of `multilevel.run_one`, forked after the problem's per-level
data and compiled kernels are ready; `run_budget` keeps starting them while a time budget lasts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from graspkit.multilevel import Problem, Run, run_one

_WORKER: Problem | None = None


def single_threaded(open3d: bool = False) -> None:
    """Limit this process's native thread pools to one thread: BLAS and OpenMP (threadpoolctl)
    and, with `open3d`, Open3D's TBB (its raycasting distances). With one process per core,
    threads on top only fight over the cores (this machine lost up to a fifth of its speed-up)
    and make one process look faster than it is. The limits hold for libraries already loaded."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if open3d:
        from graspkit._open3d import import_open3d

        o3d = import_open3d()

        set_max = getattr(o3d.utility, "set_max_threads", None)  # not in every Open3D version
        if set_max is not None:
            set_max(1)


def die_with_parent(signum: int) -> None:
    """Linux: get `signum` when the thread that forked this process dies, so a killed parent
    leaves no children behind holding its pipes (elsewhere: nothing)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signum)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def prepare_worker() -> None:
    """Set up a worker process: a SIGTERM when the parent dies (first: until it is set, a killed
    parent would leave this process behind), and single-threaded."""
    import signal

    die_with_parent(signal.SIGTERM)
    single_threaded()


def _init_worker(problem: Problem) -> None:
    global _WORKER
    _WORKER = problem
    prepare_worker()


def _run_task(task: tuple[Any, ...]) -> Run:
    assert _WORKER is not None
    return run_one(_WORKER, *task)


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
            runs.append(run_one(problem, *task))
            if progress:
                progress(runs[-1])
        return runs
    import multiprocessing as mp

    problem.warm()  # forked workers inherit the per-level data and the compiled kernels
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
    out: list[Run] = []
    from concurrent.futures import ProcessPoolExecutor  # imported by the runs that use workers

    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(problem,)) as pool:
        for run in pool.map(_run_task, tasks):
            out.append(run)
            if progress:
                progress(run)
    return out


def run_budget(
    problem: Problem,
    task: Callable[[int], list[tuple[np.ndarray, int]]],
    budget: float,
    workers: int = 1,
    progress: Callable[[Run], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    quick_first: bool = True,
) -> list[Run]:
    """Anytime search: the tasks of restart 0, 1, 2, ... (`task(i)`, (start, seed) pairs), started
    while `budget` seconds last.

    A task starts only while the time spent plus the mean time of the finished tasks fits the
    budget, so the call ends near the budget rather than a whole run after it; the first task
    always runs. With `quick_first` the first task is a quick run (a level-0 climb from the best of
    a chunk of random reachable grasps, see `refine_beam`), so that a feasible answer exists
    early; the others use the strategies' beam. Runs come back in the order they were started.
    """
    t0 = clock()
    queue: list[tuple[np.ndarray, int]] = []
    spent: list[float] = []
    restart, taken = 0, 0

    def take() -> tuple[Any, ...]:
        nonlocal restart, taken
        while not queue:
            queue.extend(task(restart))
            restart += 1
        taken += 1
        start, seed = queue.pop(0)
        return (start, seed, 1, True) if quick_first and taken == 1 else (start, seed)

    def fits() -> bool:
        return clock() - t0 + (float(np.mean(spent)) if spent else 0.0) <= budget

    runs: list[Run] = []
    if workers <= 1:
        while not runs or fits():
            t = clock()
            runs.append(run_one(problem, *take()))
            spent.append(clock() - t)
            if progress:
                progress(runs[-1])
        return runs
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, wait

    problem.warm()
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
    done: list[tuple[int, Run]] = []
    from concurrent.futures import ProcessPoolExecutor  # imported by the runs that use workers

    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(problem,)) as pool:
        running: dict[Any, tuple[int, float]] = {}
        started = 0
        while True:
            while len(running) < workers and (started == 0 or fits()):
                running[pool.submit(_run_task, take())] = (started, clock())
                started += 1
            if not running:
                break
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in finished:
                idx, began = running.pop(fut)
                spent.append(clock() - began)
                done.append((idx, fut.result()))
                if progress:
                    progress(done[-1][1])
    return [r for _, r in sorted(done, key=lambda x: x[0])]


def default_workers(n_tasks: int) -> int:
    return max(
        1, min(n_tasks, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    )
