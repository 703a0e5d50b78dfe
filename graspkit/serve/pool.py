"""The service's pool of worker processes and its tasks (a request's or a job's search).

Each worker (`graspkit.serve.worker.main`) is a long-lived spawned process that holds its own
memory cache of meshes. A task goes to a free worker, preferring one that searched the same mesh
(by content hash) recently. A task that is cancelled or runs over its time limit has its worker
killed; a worker that dies fails only its task. Either way a fresh worker takes the place.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

#: the states of a task, as `GET /v1/jobs/{id}` reports them
QUEUED, RUNNING, DONE, FAILED, CANCELLED = "queued", "running", "done", "failed", "cancelled"
#: how many mesh hashes a worker remembers for routing
AFFINITY = 16
#: seconds between checks of a running task for cancellation, time limit and its worker's death
POLL_S = 0.02


@dataclass
class Task:
    """One search: its input, state, progress and outcome (`result` JSON text, or `status_code`
    and `error` as ``(source, problem)``)."""

    source: dict[str, Any]
    settings: dict[str, Any]
    timeout: float | None = None
    kind: str = "grasps"  # "grasps" (a search) or "certify" (a certified bound, `graspkit.certify`)
    options: dict[str, Any] = field(default_factory=dict)  # certify: gap, time_budget
    id: str = field(default_factory=lambda: uuid.uuid4().hex)
    status: str = QUEUED
    done: int = 0
    total: int | None = None
    best_q: float | None = None
    result: str | None = None
    status_code: int = 200
    error: tuple[str, str] | None = None
    worker_pid: int | None = None
    created: float = field(default_factory=time.time)
    cleanup: Any = None  # called once the task is over (e.g. removes an uploaded file)
    finished: threading.Event = field(default_factory=threading.Event)
    cancel_requested: bool = False

    def fail(self, status: str, code: int, source: str, problem: str) -> None:
        self.status, self.status_code, self.error = status, code, (source, problem)

    def state(self) -> dict[str, Any]:
        """The task's status and progress, without the result."""
        out: dict[str, Any] = {"id": self.id, "status": self.status,
                               "progress": {"runs_done": self.done, "runs_total": self.total, "best_q": self.best_q}}  # fmt: skip
        if self.error is not None:
            out.update(error=f"{self.error[0]}: {self.error[1]}", source=self.error[0], problem=self.error[1])
        return out


class NoWorkers(Exception):
    """Every worker is gone and none is starting: a task cannot run."""


class Worker:
    """A worker process and the server's end of its pipe."""

    def __init__(self, ctx: Any, cache_bytes: int) -> None:
        from graspkit.serve import worker

        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=worker.main, args=(child, cache_bytes), daemon=True,
                                   name="graspkit-serve-worker")  # fmt: skip
        self.process.start()
        child.close()
        self.pid: int = self.process.pid
        self.busy = False
        self.recent: OrderedDict[str, None] = OrderedDict()

    def wait_ready(self, timeout: float) -> None:
        """Block until the worker has warmed up; RuntimeError if it fails or dies first."""
        if not self.conn.poll(timeout):
            raise RuntimeError(f"worker {self.pid} did not warm up within {timeout:g} s")
        try:
            message = self.conn.recv()
        except EOFError:
            raise RuntimeError(f"worker {self.pid} died while warming up") from None
        if message[0] != "ready":
            raise RuntimeError(f"worker {self.pid}: {message[1]}")

    def remember(self, digest: str) -> None:
        self.recent[digest] = None
        self.recent.move_to_end(digest)
        while len(self.recent) > AFFINITY:
            self.recent.popitem(last=False)

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(5)
        self.conn.close()


class Pool:
    """`n` warm worker processes; `run(task)` searches a task in one of them (blocking)."""

    def __init__(self, n: int, cache_bytes: int, start_timeout: float = 300.0) -> None:
        self.ctx = mp.get_context("spawn")
        self.n, self.cache_bytes, self.start_timeout = n, cache_bytes, start_timeout
        self.workers: list[Worker] = []
        self.cond = threading.Condition()
        self.closing = False
        self.stop_at: float | None = None  # set by `stop`: searches still running then are cancelled
        self.replaced = 0
        self.starting = 0  # replacements warming up

    def start(self) -> None:
        """Start and warm every worker (in parallel); RuntimeError if one cannot start."""
        workers = [Worker(self.ctx, self.cache_bytes) for _ in range(self.n)]
        try:
            for w in workers:
                w.wait_ready(self.start_timeout)
        except RuntimeError:
            for w in workers:
                w.kill()
            raise
        with self.cond:
            self.workers = workers
            self.cond.notify_all()

    def pids(self) -> list[dict[str, Any]]:
        with self.cond:
            return [{"pid": w.pid, "busy": w.busy, "meshes": len(w.recent)} for w in self.workers]

    @property
    def stopping(self) -> bool:
        """Whether the pool is shutting down: no search starts any more."""
        return self.closing or self.stop_at is not None

    def stop(self, grace: float) -> None:
        """Begin a shutdown: queued tasks are cancelled now, running ones after `grace` seconds.

        Safe to call from a signal handler (it only sets a time the tasks' threads look at).
        """
        if self.stop_at is None:
            self.stop_at = time.monotonic() + grace

    def _acquire(self, task: Task) -> Worker | None:
        """A free worker for `task` (one that knows its mesh first); None if it was cancelled first."""
        digest = task.source["hash"]
        with self.cond:
            while True:
                if self.stopping or task.cancel_requested:
                    return None
                if not self.workers and not self.starting:
                    raise NoWorkers
                free = [w for w in self.workers if not w.busy]
                if free:
                    chosen = next((w for w in free if digest in w.recent), free[0])
                    chosen.busy = True
                    return chosen
                self.cond.wait(0.5)

    def _release(self, worker: Worker) -> None:
        with self.cond:
            worker.busy = False
            self.cond.notify_all()

    def _replace(self, worker: Worker) -> None:
        """Kill `worker` and start a fresh one in its place (in the background; it joins when warm)."""
        with self.cond:  # one step, so that no task sees the pool empty with nothing starting
            if worker in self.workers:
                self.workers.remove(worker)
            self.replaced += 1
            if not self.stopping:
                self.starting += 1
        worker.kill()
        if self.stopping:
            return

        def start() -> None:
            fresh = None
            try:
                fresh = Worker(self.ctx, self.cache_bytes)
                fresh.wait_ready(self.start_timeout)
            except Exception:
                if fresh is not None:
                    fresh.kill()
                with self.cond:
                    self.starting -= 1
                    self.cond.notify_all()
                return
            with self.cond:
                self.starting -= 1
                if self.closing:
                    fresh.kill()
                    return
                self.workers.append(fresh)
                self.cond.notify_all()

        threading.Thread(target=start, name="graspkit-serve-replace", daemon=True).start()

    def run(self, task: Task) -> None:
        """Search `task` in a worker until it is done, failed, over its time limit or cancelled."""
        try:
            try:
                worker = self._acquire(task)
            except NoWorkers:
                task.fail(FAILED, 503, "service", "no worker process is running: replacements failed to start")
                return
            if worker is None:
                if self.stopping:
                    task.fail(CANCELLED, 503, "request", "cancelled: the service is shutting down")
                else:
                    task.fail(CANCELLED, 499, "request", "cancelled by the client before it started")
                return
            task.status, task.worker_pid = RUNNING, worker.pid
            self._search(worker, task)
        finally:
            if task.cleanup is not None:
                task.cleanup()
            task.finished.set()

    def _search(self, worker: Worker, task: Task) -> None:
        deadline = None if task.timeout is None else time.monotonic() + task.timeout
        try:
            worker.conn.send((task.source, task.settings, task.kind, task.options))
        except OSError:
            task.fail(FAILED, 500, "worker", f"worker process {worker.pid} died before the search; it was replaced")
            self._replace(worker)
            return
        while True:
            over = self.stop_at is not None and time.monotonic() > self.stop_at
            if task.cancel_requested or self.closing or over:
                if self.closing or over:
                    task.fail(CANCELLED, 503, "request", "cancelled: the service is shutting down")
                else:
                    task.fail(CANCELLED, 499, "request", "cancelled by the client")
                self._replace(worker)
                return
            if deadline is not None and time.monotonic() > deadline:
                task.fail(FAILED, 504, "request", f"over the time limit of {task.timeout:g} s (--timeout); "
                          "the search was stopped")  # fmt: skip
                self._replace(worker)
                return
            try:
                if not worker.conn.poll(POLL_S):
                    if not worker.process.is_alive():
                        raise EOFError
                    continue
                message = worker.conn.recv()
            except (EOFError, OSError):
                if self.closing:
                    task.fail(CANCELLED, 503, "request", "cancelled: the service is shutting down")
                    return
                worker.process.join(1)
                code = worker.process.exitcode
                how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited ({code})"
                task.fail(FAILED, 500, "worker", f"the worker process {worker.pid} {how} during the search "
                          "(out of memory or killed); it was replaced")  # fmt: skip
                self._replace(worker)
                return
            kind = message[0]
            if kind == "progress":
                task.done, task.total, task.best_q = message[1], message[2], message[3]
                continue
            if kind == "done":
                task.result, task.status = message[1], DONE
            elif kind == "error":
                task.fail(FAILED, 400, message[1], message[2])
            else:
                task.fail(FAILED, 500, "worker", message[1])
            worker.remember(task.source["hash"])
            self._release(worker)
            return

    def close(self) -> None:
        """Stop: running and queued tasks end as cancelled, every worker is killed."""
        with self.cond:
            self.closing = True
            workers, self.workers = self.workers, []
            self.cond.notify_all()
        for w in workers:
            w.kill()
