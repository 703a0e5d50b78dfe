"""Running the jobs on Dask: a LocalCluster graspkit owns, or an existing scheduler or client.

Tasks carry only a `task.Spec` (paths and settings); each one's future is collected with
``as_completed``, and a progress line (done / failed / running, rate, ETA) goes to stderr. A task
whose worker died more often than the scheduler allows (``KilledWorker``), or whose search
process kept crashing past ``retries``, becomes a ``crashed`` row; nothing else stops the batch.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TextIO

from graspkit import extras
from graspkit.batching import store
from graspkit.batching.task import Spec
from graspkit.errors import GraspkitError

Log = Callable[[str], None]
#: how long to try reaching a scheduler given with --scheduler
CONNECT_TIMEOUT = "10s"

#: Dask settings of the LocalCluster graspkit starts (its workers inherit them). Dask's defaults
#: poll for a dashboard and for debugging: the worker's statistical profiler samples every 10 ms,
#: every process checks its event loop every 20 ms and its memory every 100 ms. Idle, that took
#: ~15% of a core on a 2-worker cluster (~2% with these), which a batch with one worker per core
#: takes from the searches. The search process has its own memory watch (`task`), so the worker's
#: own memory check can be slow. Apply them to a cluster you start yourself with
#: ``dask.config.set(engine.QUIET)`` or the matching DASK_* environment variables.
QUIET = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


@contextlib.contextmanager
def connect(client: Any = None, scheduler: str | None = None, workers: int = 0, memory_limit: str | None = "auto",
            retries: int = 2, dashboard: bool = True, log: Log | None = None) -> Iterator[Any]:  # fmt: skip
    """A `distributed.Client`: `client` as given, one to `scheduler`, or a LocalCluster's (closed after).

    The LocalCluster has `workers` single-threaded worker processes (0: one per core) with
    `memory_limit` each, and lets a task outlive ``retries`` worker deaths before ``KilledWorker``.
    """
    dask = extras.require("dask", "batch", "graspkit batch")
    distributed = extras.require("distributed", "batch", "graspkit batch")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster
    if client is not None:
        yield client
        return
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:  # refused, unreachable, not an address
            why = " ".join(str(exc).split()) or type(exc).__name__
            raise GraspkitError("scheduler", f"cannot connect to the Dask scheduler {scheduler}: {why}") from None
        with c:
            _announce(c, log)
            yield c
        return
    n = workers or os.cpu_count() or 1
    # one thread per worker process for numba too (Dask's nanny already sets OMP/MKL/OPENBLAS to 1)
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), "NUMBA_NUM_THREADS": 1}
    with dask.config.set({**QUIET, "distributed.scheduler.allowed-failures": retries,
                          "distributed.nanny.pre-spawn-environ": environ}):  # fmt: skip
        try:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   memory_limit=memory_limit or "auto", dashboard_address=":0" if dashboard else None,
                                   silence_logs=40)  # fmt: skip
        except RuntimeError as exc:
            script = getattr(sys.modules.get("__main__"), "__file__", None)
            if script is None or "failed to start" not in str(exc):
                raise
            raise GraspkitError(
                script,
                "Dask's worker processes failed to start; a script that calls graspkit.batch must do so "
                'under `if __name__ == "__main__":` (each worker imports the script again)',
            ) from None
        try:
            with Client(cluster) as c:
                _announce(c, log)
                yield c
        finally:
            with contextlib.suppress(Exception):  # an interrupted close must not bury the interrupt
                cluster.close(timeout=10)


def _announce(client: Any, log: Log | None) -> None:
    if log is None:
        return
    link = getattr(client, "dashboard_link", None)
    info = client.scheduler_info()
    log(f"graspkit: batch: {len(info.get('workers', {}))} Dask worker(s) at {client.scheduler.address}")
    if link and "dashboard" in str(info.get("services", {})):
        log(f"graspkit: batch: Dask dashboard {link}")


def execute(client: Any, specs: Sequence[Spec], retries: int = 2, progress: Progress | None = None,
            on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Run every spec on `client`; its summary rows in the order of `specs`.

    Larger files go first (Dask `priority`): longest tasks first keeps the workers busy to the end
    instead of leaving one large mesh running alone on one worker.
    """
    distributed = extras.require("distributed", "batch", "graspkit batch")
    Event, as_completed = distributed.Event, distributed.as_completed

    from graspkit.batching import task

    stop = Event(f"graspkit-stop-{uuid.uuid4().hex}", client=client)
    futures = {}
    try:
        for i, spec in enumerate(specs):
            spec = dataclasses.replace(spec, stop=stop.name)
            fut = client.submit(task.run, spec, key=f"graspkit-{spec.name}-{uuid.uuid4().hex[:12]}", pure=False,
                                retries=retries, priority=_size(spec.path))  # fmt: skip
            futures[fut] = i
        rows: list[dict[str, Any] | None] = [None] * len(specs)
        for fut in as_completed(futures):
            i = futures[fut]
            rows[i] = _row(fut, specs[i])
            fut.release()
            if on_row is not None:
                on_row(rows[i])  # type: ignore[arg-type]
            if progress is not None:
                progress.update(rows[i])  # type: ignore[arg-type]
    except BaseException:  # interrupted: searches still running on the workers stop and write nothing more
        cancel(client, stop, list(futures))
        raise
    return [r for r in rows if r is not None]


def cancel(client: Any, stop: Any, futures: list[Any]) -> None:
    """Tell running tasks to kill their searches (`task.run` watches `stop`) and drop the queued ones."""
    with contextlib.suppress(Exception):  # the cluster may already be gone
        stop.set()
    with contextlib.suppress(Exception):
        client.cancel(futures, force=True)


def _size(path: str) -> int:
    """The file's size in bytes (0 if it cannot be read: the task reports why)."""
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _row(fut: Any, spec: Spec) -> dict[str, Any]:
    """A future's row; an exception (crashed search, KilledWorker, lost task) is a 'crashed' row."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 (every other mesh must still finish)
        name = type(exc).__name__
        if name == "KilledWorker":
            reason = f"{spec.path}: its Dask worker died (out of memory or killed) each time it was tried"
        else:
            reason = " ".join(f"{spec.path}: {name}: {exc}".split()) if spec.path not in str(exc) else str(exc)
        return {"name": spec.name, "path": spec.path, "status": store.CRASHED, "error": reason, "reused": False,
                "origin": spec.origin}  # fmt: skip


class Progress:
    """A one-line progress bar on stderr: meshes done / failed / running, rate and ETA."""

    def __init__(self, total: int, slots: Callable[[], int], stream: TextIO | None = None) -> None:
        self.total, self.slots = total, slots
        self.stream = stream or sys.stderr
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += row.get("status") not in store.WITH_RESULT  # a no-grasp mesh has its result
        now = time.monotonic()
        if self.tty or now - self._last > 5.0 or self.done == self.total:
            self._last = now
            self.draw()

    def draw(self) -> None:
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        rate = self.done / elapsed * 60.0
        left = self.total - self.done
        eta = f"{left / (self.done / elapsed):.0f}s" if self.done else "?"
        running = min(left, self.slots())
        width = 24
        fill = int(width * self.done / max(self.total, 1))
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} done, {self.failed} failed, "
                f"{running} running, {rate:.1f} meshes/min, ETA {eta}")  # fmt: skip
        end = "\r" if self.tty and self.done < self.total else "\n"
        self.stream.write(line + end)
        self.stream.flush()


def slots_of(client: Any) -> Callable[[], int]:
    """How many tasks the cluster can run at once (worker threads), re-read every few seconds."""
    cache = {"t": 0.0, "n": 1}

    def slots() -> int:
        if time.monotonic() - cache["t"] > 5.0:
            try:
                cache["n"] = max(1, sum(client.nthreads().values()))
            except Exception:  # noqa: BLE001 (a progress bar must never fail the batch)
                pass
            cache["t"] = time.monotonic()
        return int(cache["n"])

    return slots


__all__ = ["QUIET", "Progress", "connect", "execute", "slots_of"]
