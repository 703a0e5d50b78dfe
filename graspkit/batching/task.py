"""The function a Dask worker runs for one mesh: search in a forked child with a deadline.

The Dask task (a worker thread) forks a child that hashes and loads the mesh, builds or reads the
hierarchy cache, runs `graspkit.synthesize` with ``workers=1`` and writes the result JSON
atomically, then sends its summary row back through a pipe. The parent waits with a deadline
(``timeout``) and a memory ceiling, and kills the child when either is passed, so a stuck search
really stops and a crash (segfault, out-of-memory kill) takes down only the child. A child that
dies without an answer raises `SearchCrashed`, which Dask's ``retries`` re-run, possibly elsewhere.
Only paths and settings travel through the scheduler, never mesh arrays.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import time
import warnings
from dataclasses import dataclass
from typing import Any

from graspkit import extras
from graspkit.batching import store
from graspkit.errors import GraspkitError
from graspkit.files import atomic_write
from graspkit.settings import Settings


@dataclass(frozen=True)
class Spec:
    """Everything a task needs: the mesh's path and name, its settings and the batch's limits."""

    path: str
    name: str
    origin: str
    settings: Settings
    out: str  # the batch directory
    timeout: float | None = None  # seconds per mesh
    cache_dir: str | None = None  # hierarchy cache directory shared by the workers
    memory_limit: int | None = None  # bytes of the search process; None: the Dask worker's limit
    stop: str | None = None  # name of the batch's Dask Event: once set, the search is killed (an interrupt)


#: the key of the message a search process that raised sends before it exits
CRASH = "graspkit-search-crashed"


class SearchCrashed(RuntimeError):
    """The search process died without an answer (killed, out of memory, segfault)."""


class Stopped(RuntimeError):
    """The batch was interrupted: the search was killed and wrote nothing."""


def run(spec: Spec) -> dict[str, Any]:
    """The summary row of one mesh (a failure row on bad input, a plugin error or a timeout)."""
    worker = worker_label()
    _preload(spec.settings)
    if not hasattr(os, "fork"):
        return compute(spec, worker)
    t0 = time.perf_counter()
    rfd, wfd = os.pipe()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fork in a threaded process: the child only searches
        pid = os.fork()
    if pid == 0:  # the child: never returns
        os.close(rfd)
        _child(spec, worker, wfd)
    os.close(wfd)
    try:
        data, how = _wait(pid, rfd, spec, _memory_limit(spec))
    finally:
        os.close(rfd)
    if data:
        return json.loads(data)
    store.Store(spec.out).sweep(pid=pid)  # killed mid-write: its temporary file (the child is reaped)
    seconds = time.perf_counter() - t0
    if how == "timeout":
        reason = f"{spec.path}: timed out after {spec.timeout:g} s (search process killed)"
        return _failure(spec, worker, store.TIMEOUT, reason, seconds)
    if how == "stopped":
        raise Stopped(f"{spec.path}: the batch was interrupted (search process killed)")
    if how.startswith("memory"):
        reason = f"{spec.path}: the search used more than {how.split(':')[1]} of memory (search process killed)"
        return _failure(spec, worker, store.FAILED, reason, seconds)
    if how.startswith(("killed by", "exit code")):
        raise SearchCrashed(f"{spec.path}: the search process died ({how}; out of memory or killed) on {worker}")
    raise SearchCrashed(f"{spec.path}: the search process failed on {worker}: {how}")


def compute(spec: Spec, worker: str) -> dict[str, Any]:
    """Hash, load, search and write the result of one mesh in this process; its summary row."""
    from graspkit import api

    t0, c0 = time.perf_counter(), time.process_time()
    s = spec.settings.replace(workers=1)
    try:
        st = os.stat(spec.path)
        digest = store.content_hash(spec.path)
    except OSError as exc:
        return _failure(spec, worker, store.FAILED, f"{spec.path}: cannot read: {exc.strerror or exc}", 0.0)
    info = {"name": spec.name, "path": spec.path, "origin": spec.origin, "content_hash": digest,
            "size": st.st_size, "mtime_ns": st.st_mtime_ns, "key": store.key(digest, s), "worker": worker}  # fmt: skip
    try:
        res = api.synthesize(spec.path, s)
    except GraspkitError as exc:
        return _failure(spec, worker, store.FAILED, _one_line(str(exc)), time.perf_counter() - t0, info)
    except Exception as exc:  # anything a strategy or a reader lets through
        reason = _one_line(f"{spec.path}: {type(exc).__name__}: {exc}")
        return _failure(spec, worker, store.FAILED, reason, time.perf_counter() - t0, info)
    info["seconds"] = time.perf_counter() - t0
    info["cpu_seconds"] = time.process_time() - c0  # all of this process's threads: > seconds if parallel
    info["peak_mb"] = _peak_mb()
    info["overrides"] = {k: v for k, v in store.params_of(s).items() if k != "version"}
    doc = res.doc
    doc["batch"] = info
    st_ = store.Store(spec.out)
    # results/ is graspkit's own directory: whatever stands at the name (a FIFO, a link) is replaced, never followed
    atomic_write(st_.result_path(spec.name), lambda fh: fh.write(json.dumps(doc, indent=2) + "\n"), own=True)
    st_.clear_failure(spec.name)
    return store.row_of_result(doc)


def _failure(spec: Spec, worker: str, status: str, reason: str, seconds: float,
             info: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """A failure row, also remembered in ``failures/`` (so a rerun can skip a deterministic one)."""
    if info is None:
        info = _file_info(spec)
    row = {"name": spec.name, "path": spec.path, "content_hash": info.get("content_hash", ""), "faces": None,
           "status": status, "error": reason, "seconds": seconds, "worker": worker, "reused": False,
           "key": info.get("key", ""), "origin": spec.origin}  # fmt: skip
    if info.get("key"):
        try:
            store.Store(spec.out).write_failure(spec.name, row, {**info, "timeout": spec.timeout})
        except OSError:
            pass  # the row still reports it
    return row


def _file_info(spec: Spec) -> dict[str, Any]:
    try:
        st = os.stat(spec.path)
        digest = store.content_hash(spec.path)
    except OSError:
        return {}
    s = spec.settings.replace(workers=1)
    return {"name": spec.name, "path": spec.path, "origin": spec.origin, "content_hash": digest, "size": st.st_size,
            "mtime_ns": st.st_mtime_ns, "key": store.key(digest, s)}  # fmt: skip


def _peak_mb() -> float | None:
    """Peak resident memory of this (search) process in MiB, where the OS reports it."""
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    except (ImportError, OSError):
        return None


def _one_line(text: str) -> str:
    return " ".join(text.split())[:2000]


def _child(spec: Spec, worker: str, wfd: int) -> None:
    """The forked search process: die with the parent, compute, send the row, exit without cleanup."""
    code = 0
    try:
        from graspkit.restarts import die_with_parent, single_threaded

        die_with_parent(signal.SIGKILL)  # a killed Dask worker takes its search with it
        single_threaded(open3d=True)  # one search per worker and one worker per core
        if spec.cache_dir:
            os.environ["GRASPKIT_CACHE"] = spec.cache_dir
        row = compute(spec, worker)
        data = json.dumps(row, default=str).encode()
        view = memoryview(data)
        while view:
            view = view[os.write(wfd, view) :]
    except BaseException as exc:  # noqa: BLE001 (the parent reports it as a crash, with this reason)
        code = 1
        with contextlib.suppress(BaseException):
            os.write(wfd, json.dumps({CRASH: _one_line(f"{type(exc).__name__}: {exc}")}).encode())
    finally:
        os._exit(code)


def _wait(pid: int, rfd: int, spec: Spec, memory_limit: int | None) -> tuple[bytes, str]:
    """(what the child sent, how it ended: 'ok', 'timeout', 'memory:<size>' or a signal/exit code)."""
    deadline = None if spec.timeout is None else time.monotonic() + spec.timeout
    chunks: list[bytes] = []
    proc = _process(pid) if memory_limit else None
    stopped = _stop_watch(spec.stop)
    how = ""
    while True:
        if stopped():
            how = "stopped"
            break
        wait = 0.2 if deadline is None else max(0.0, min(0.2, deadline - time.monotonic()))
        ready, _, _ = select.select([rfd], [], [], wait)
        if ready:
            chunk = os.read(rfd, 1 << 16)
            if not chunk:  # the child closed its end: it has exited or is exiting
                break
            chunks.append(chunk)
            continue
        if deadline is not None and time.monotonic() >= deadline:
            how = "timeout"
            break
        if proc is not None and _rss(proc) > memory_limit:  # type: ignore[operator]
            how = f"memory:{memory_limit / 2**20:.0f} MiB"
            break
    if how:
        _kill(pid)
    _, status = os.waitpid(pid, 0)
    if how:
        return b"", how
    if os.WIFSIGNALED(status):
        return b"", f"killed by {signal.Signals(os.WTERMSIG(status)).name}"  # a partial row is no row
    code = os.WEXITSTATUS(status)
    if code == 0:
        return b"".join(chunks), "ok"
    try:
        return b"", str(json.loads(b"".join(chunks))[CRASH])
    except (ValueError, KeyError, TypeError):
        return b"", f"exit code {code}"


def _stop_watch(name: str | None, every: float = 1.0) -> Any:
    """A function telling whether the batch's stop Event `name` is set (asked at most every `every` s)."""
    if name is None:
        return lambda: False
    try:
        event = extras.require("distributed", "batch", "graspkit batch").Event(name)
    except Exception:  # noqa: BLE001 (outside a Dask worker: nothing can stop it but the deadline)
        return lambda: False
    last = [time.monotonic()]

    def stopped() -> bool:
        if time.monotonic() - last[0] < every:
            return False
        last[0] = time.monotonic()
        try:
            return bool(event.is_set())
        except Exception:  # noqa: BLE001 (the scheduler is gone: the worker is ending too)
            return False

    return stopped


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _process(pid: int) -> Any:
    try:
        import psutil

        return psutil.Process(pid)
    except Exception:  # noqa: BLE001 (no psutil, or the child is gone: no memory watch)
        return None


def _rss(proc: Any) -> int:
    try:
        return int(proc.memory_info().rss)
    except Exception:  # noqa: BLE001
        return 0


def _memory_limit(spec: Spec) -> int | None:
    if spec.memory_limit:
        return spec.memory_limit
    try:
        get_worker = extras.require("distributed", "batch", "graspkit batch").get_worker
        limit = get_worker().memory_manager.memory_limit
        return int(limit) if limit else None
    except (ImportError, ValueError, AttributeError):
        return None


def worker_label() -> str:
    """The Dask worker's address (or this process's pid outside Dask)."""
    try:
        get_worker = extras.require("distributed", "batch", "graspkit batch").get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid{os.getpid()}"


_PRELOADED: set[str] = set()


def _preload(settings: Settings) -> None:
    """Warm this worker once, so each forked search starts without ~3 s of imports and kernel loads.

    Imports (Open3D too), the run's strategies, and one search on an 80-face sphere without
    coarsening or fingertip: that loads the compiled (numba) kernels but calls nothing of Open3D,
    whose OpenMP/TBB thread pools a forked child could not use.
    """
    from graspkit import api, bounds, cache, collision, hierarchy, multilevel, quality, result, shapes  # noqa: F401

    if not _PRELOADED:
        try:
            hierarchy.import_open3d()

            api.synthesize(shapes.icosphere(1), levels=0, workers=1, fingertip=False, cache=False)
        except Exception:  # noqa: BLE001 (only a warm-up)
            pass
        _PRELOADED.add("")
    tag = repr(sorted((k, str(v)) for k, v in settings.selected().items()))
    if tag in _PRELOADED:
        return
    try:
        api.strategies(settings)
    except Exception:  # noqa: BLE001 (the child reports it as the mesh's failure)
        pass
    _PRELOADED.add(tag)


__all__ = ["SearchCrashed", "Spec", "Stopped", "compute", "run", "worker_label"]
