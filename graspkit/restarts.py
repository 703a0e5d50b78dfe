"""Runs of one problem: one run, restarts over worker processes, and the anytime time budget.

`run_one` is one run under the strategies' objective (graspkit's default run or Alg. 1);
`run_all` runs (start, seed) tasks of it, forked after the problem's per-level data and compiled
kernels are ready; `run_budget` keeps starting them while a time budget lasts.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from graspkit.default_run import default_run, quick_run
from graspkit.errors import GraspkitError
from graspkit.multilevel import Problem, Run, refine_multilevel

_WORKER: Problem | None = None


def run_one(problem: Problem, start: np.ndarray, seed: int = 0, beam: int | None = None, quick: bool = False) -> Run:
    """One run from the top-level `start` under the strategies' objective: Alg. 1 (``"paper"``,
    `multilevel.refine_multilevel`) or the default run (`default_run.default_run`; `beam`
    overrides the strategies' width, `quick` makes it a time budget's first run,
    `default_run.quick_run`). The run says why no grasp is force-closed where that is proven."""
    if problem.strategies.objective == "paper":
        run = refine_multilevel(problem, start, seed)
    elif quick:
        run = quick_run(problem, start, seed)
    else:
        run = default_run(problem, start, seed, beam)
    return replace(run, infeasible=problem.infeasibility())


def single_threaded(open3d: bool = False) -> None:
    """Limit this process's thread pools to one thread: BLAS and OpenMP (threadpoolctl), graspkit's
    hull threads (`quality.limit_hull_threads`) and, with `open3d`, Open3D's TBB (its raycasting distances). With one process per core,
    threads on top only fight over the cores (this machine lost up to a fifth of its speed-up)
    and make one process look faster than it is. The limits hold for libraries already loaded."""
    from threadpoolctl import threadpool_limits

    from graspkit.quality import limit_hull_threads

    threadpool_limits(1)
    limit_hull_threads(1)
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


def _exit_reason(code: int | None) -> str:
    """A dead process's exit code in words: ``signal 9 (SIGKILL)``, ``exit code 3``."""
    import signal

    if code is None:
        return "no exit status"
    if code < 0:
        try:
            return f"signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def resource_fault(exc: BaseException, pool: Any = None) -> GraspkitError | None:
    """`exc` (from starting or waiting on worker processes) as the fault it is, or None when it
    is none of these: a worker that died (with its signal), too many open files, out of memory."""
    import errno
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, BrokenProcessPool):
        procs = _workers(pool)
        for proc in procs:
            proc.join(timeout=2)  # the pool terminates the others: wait for their exit codes
        codes = sorted({p.exitcode for p in procs if p.exitcode not in (None, 0, -15)}, key=str)
        why = ", ".join(_exit_reason(c) for c in codes) or "it ended abruptly"
        hint = "; signal 9 is often the out-of-memory killer: try fewer --workers" if -9 in codes else ""
        return GraspkitError("search", f"a worker process died ({why}){hint}")
    if isinstance(exc, OSError) and exc.errno in (errno.EMFILE, errno.ENFILE):
        return GraspkitError(
            "search", "too many open files starting the worker processes (raise `ulimit -n` or use fewer --workers)"
        )
    if isinstance(exc, MemoryError):
        return GraspkitError("search", "out of memory in the search (use fewer --workers or --restarts)")
    return None


def _workers(pool: Any) -> list[Any]:
    """Every process `pool` started (a `_Pool` keeps them after the executor forgets them)."""
    if pool is None:
        return []
    seen = dict(getattr(pool, "spawned", {}))
    seen.update({p.pid: p for p in (getattr(pool, "_processes", None) or {}).values()})
    return list(seen.values())


def _pool_class() -> type:
    """ProcessPoolExecutor keeping every worker process it starts, so that when one dies its
    exit code can still be read after the executor has dropped its processes."""
    from concurrent.futures import ProcessPoolExecutor

    class _Pool(ProcessPoolExecutor):
        spawned: dict[int, Any]

        def _spawn_process(self) -> None:  # CPython >= 3.9 starts each worker here
            super()._spawn_process()  # type: ignore[misc]
            self.spawned = {**getattr(self, "spawned", {}), **{p.pid: p for p in self._processes.values()}}

    return _Pool


@contextlib.contextmanager
def worker_pool(workers: int, problem: Problem) -> Iterator[Any]:
    """A ProcessPoolExecutor of `workers` forked processes set up by `_init_worker`.

    On Ctrl-C (or any other error) the queued runs are cancelled and the workers terminated at
    once instead of finishing their runs; a worker that died, too many open files or no memory
    is raised as the GraspkitError saying so (`resource_fault`).
    """
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
    pool = None
    try:
        pool = _pool_class()(workers, mp_context=ctx, initializer=_init_worker, initargs=(problem,))
        yield pool
    except BaseException as exc:
        if pool is not None:
            procs = _workers(pool)
            fault = resource_fault(exc, pool)
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                if proc.is_alive():
                    proc.terminate()
            for proc in procs:
                proc.join(timeout=5)
        else:
            fault = resource_fault(exc)
        if fault is not None:
            raise fault from exc
        raise
    pool.shutdown(wait=True)


def _init_worker(problem: Problem) -> None:
    """A `worker_pool` process: `prepare_worker`, and Ctrl-C ignored (a terminal sends it to the
    whole process group; the parent cancels and terminates its workers instead of each printing a
    KeyboardInterrupt traceback)."""
    import signal

    global _WORKER
    _WORKER = problem
    signal.signal(signal.SIGINT, signal.SIG_IGN)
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
        try:
            for task in tasks:
                runs.append(run_one(problem, *task))
                if progress:
                    progress(runs[-1])
        except MemoryError as exc:
            raise GraspkitError("search", "out of memory in the search (use a smaller mesh)") from exc
        return runs
    problem.warm()  # forked workers inherit the per-level data and the compiled kernels
    out: list[Run] = []
    with worker_pool(workers, problem) as pool:
        for run in pool.map(_run_task, tasks):
            out.append(run)
            if progress:
                progress(run)
    return out


#: seconds beyond a time budget (or a quarter of it, if more) after which every climb stops where it is
BUDGET_GRACE = 1.0


@contextlib.contextmanager
def _capped(problem: Problem, deadline: float | None) -> Iterator[None]:
    """`problem.deadline` set to `deadline` meanwhile (unchanged when None), then restored."""
    before = problem.deadline
    if deadline is not None:
        problem.deadline = deadline
    try:
        yield
    finally:
        problem.deadline = before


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
    always runs. On the real clock a run still climbing `BUDGET_GRACE` seconds (or a quarter of the
    budget) after it stops where it is (`Problem.deadline`), so a slow strategy cannot outlast the
    budget by minutes. With `quick_first` the first task is a quick run (a level-0 climb from the best of
    a chunk of random reachable grasps, `default_run.quick_run`), so that a feasible answer exists
    early; the others use the strategies' beam. Runs come back in the order they were started.
    """
    deadline = clock() + budget + max(BUDGET_GRACE, 0.25 * budget) if clock is time.monotonic else None
    with _capped(problem, deadline):  # on the real clock the budget also caps a run that would outlast it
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
        from concurrent.futures import FIRST_COMPLETED, wait

        problem.warm()
        done: list[tuple[int, Run]] = []
        with worker_pool(workers, problem) as pool:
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
