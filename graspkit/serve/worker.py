"""One long-lived search process of the service: warm kernels and a memory LRU of prepared meshes.

The server sends a worker one request at a time over a `multiprocessing` pipe (internal IPC only;
clients never see pickle) and gets back progress messages and the result document as JSON text.
A worker keeps the hierarchy and fingertip masks of the meshes it searched most recently, keyed
by the mesh's content hash, so a repeated mesh costs only its search.
"""

from __future__ import annotations

import json
import os
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.settings import Settings


@dataclass
class Entry:
    """A mesh held in memory: its label, mesh, hierarchy, fingertip masks by finger model, size."""

    path: str
    model: Any
    hierarchy: Any
    cache_key: str | None
    feas: dict[tuple[Any, ...], Any] = field(default_factory=dict)
    nbytes: int = 0


def nbytes(*objects: Any) -> int:
    """The bytes of the numpy arrays reachable from `objects` (lists, dicts, graspkit objects'
    attributes): an entry's cost in the LRU."""
    seen: set[int] = set()
    total = 0
    stack = list(objects)
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            total += obj.nbytes
        elif isinstance(obj, list | tuple):
            stack.extend(obj)
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif type(obj).__module__.startswith("graspkit") and hasattr(obj, "__dict__"):
            stack.extend(vars(obj).values())  # graspkit's own records (mesh, levels, masks), not library objects
    return total


class MeshCache:
    """Least-recently-used prepared meshes, bounded by `limit` bytes (one entry always fits)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.entries: OrderedDict[tuple[Any, ...], Entry] = OrderedDict()

    def get(self, key: tuple[Any, ...]) -> Entry | None:
        entry = self.entries.get(key)
        if entry is not None:
            self.entries.move_to_end(key)
        return entry

    def put(self, key: tuple[Any, ...], entry: Entry) -> None:
        self.entries[key] = entry
        self.entries.move_to_end(key)
        self.trim()

    def trim(self) -> None:
        """Drop the least recently used entries until the rest fit (the newest is kept)."""
        while len(self.entries) > 1 and sum(e.nbytes for e in self.entries.values()) > self.limit:
            self.entries.popitem(last=False)
        if self.limit <= 0:
            self.entries.clear()


def search(cache: MeshCache, source: dict[str, Any], settings: Settings, progress: Any = None) -> dict[str, Any]:
    """The `graspkit.result/1` document of `settings` on `source`, as `graspkit.synthesize` makes it.

    `source`: ``{"path", "hash"}`` or ``{"vertices", "faces", "name", "hash"}``. The runs are those
    of `synthesize` (same starts and seeds), in this process; the mesh's hierarchy and fingertip
    masks come from `cache` when it holds them. `progress(done, total, best_q)` follows the runs.
    """
    from graspkit import api, restarts

    s = settings.replace(workers=1).check()
    strat, used = api.strategies(s)
    key = (source["hash"], s.levels, s.top_faces)
    entry = cache.get(key) if s.cache else None
    t0 = time.perf_counter()
    if entry is None:
        mesh_source = source["path"] if "path" in source else (source["vertices"], source["faces"])
        path, model, hierarchy, loading = api.mesh_and_hierarchy(mesh_source, s, source.get("name"))
        entry = Entry(path, model, hierarchy, loading.get("key"))
        timings: dict[str, Any] = {"load_s": loading["load_s"], "hierarchy_s": loading["hierarchy_s"],
                                   "hierarchy_cache": loading["cache"]}  # fmt: skip
    else:
        timings = {"load_s": 0.0, "hierarchy_s": 0.0, "hierarchy_cache": "memory"}
    model, hierarchy = entry.model, entry.hierarchy
    path = source["path"] if "path" in source else source.get("name") or "<arrays>"  # this request's label
    api.check_work(path, hierarchy, s.contacts, s.neighborhood)
    finger_key = (s.fingertip, s.finger_radius, s.finger_length)
    feas = entry.feas.get(finger_key)
    if feas is not None:
        timings.update(collision_s=0.0, collision_cache="memory")
    elif s.fingertip:
        feas = api.fingertip_masks(path, model, hierarchy, s, entry.cache_key)
        assert feas is not None  # the fingertip model is on
        timings.update(collision_s=float(sum(feas.seconds)), collision_cache="hit" if feas.cached else "computed")
    entry.feas[finger_key] = feas
    if s.cache:
        entry.nbytes = nbytes(model, hierarchy, list(entry.feas.values()))
        cache.put(key, entry)
    timings["prepare_s"] = time.perf_counter() - t0
    prep = api.Prepared(path, model, hierarchy, timings, feas, api.problem(hierarchy, strat, feas), used, s)
    done: list[Any] = []

    def step(run: Any) -> None:
        done.append(run)
        if progress is not None:
            progress(len(done), total, max(float(r.quality) for r in done))

    t1 = time.perf_counter()
    try:
        if s.time_budget is not None:
            total = None
            runs = restarts.run_budget(prep.problem, prep.tasks, s.time_budget, 1, step)
        else:
            tasks = [t for i in range(s.restarts) for t in prep.tasks(i)]
            total = len(tasks)
            runs = restarts.run_all(prep.problem, tasks, 1, step)
    except GraspkitError:
        raise
    except Exception as exc:  # a strategy (often a plugin) failed mid-search
        raise GraspkitError(path, f"search failed in a strategy: {type(exc).__name__}: {exc}") from exc
    timings["search_s"] = time.perf_counter() - t1
    restarts_done = s.restarts if s.time_budget is None else len(runs)
    return api.finish(prep, runs, timings, restarts=restarts_done).doc


def warm_up() -> None:
    """Compile and load the search's kernels with one tiny search, so the first request is fast."""
    from graspkit import api, shapes

    api.synthesize(shapes.icosphere(1), levels=0, fingertip=False, workers=1, cache=False)


def certify(source: dict[str, Any], settings: Settings, options: dict[str, Any]) -> dict[str, Any]:
    """The `graspkit.certify` document of `settings` on `source` (its ``certificate``: the proven
    bound), in this process; `options` holds ``gap`` and ``time_budget``."""
    from graspkit.certification import certify as certify_mesh

    mesh = source["path"] if "path" in source else (source["vertices"], source["faces"])
    res = certify_mesh(mesh, settings.replace(workers=1), gap=options.get("gap", 0.01),
                       time_budget=options.get("time_budget"), name=source.get("name"))  # fmt: skip
    return res.doc


def main(conn: Any, cache_bytes: int) -> None:
    """The worker's loop: warm up, say ready, then answer one request after another until EOF.

    Messages out: ``("ready", pid)``, ``("progress", done, total, best_q)`` and, per request,
    one of ``("done", json_text)``, ``("error", source, problem)`` (bad input: a GraspkitError)
    or ``("fail", text)`` (anything else).
    """
    try:
        from graspkit.restarts import single_threaded

        single_threaded(open3d=True)  # the service's parallelism is its workers, one per core
        warm_up()
    except Exception as exc:
        conn.send(("fail", f"warm-up failed: {type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", os.getpid()))
    cache = MeshCache(cache_bytes)
    while True:
        try:
            source, values, kind, options = conn.recv()
        except (EOFError, OSError):  # the server is gone
            return

        def progress(done: int, total: int | None, best: float) -> None:
            conn.send(("progress", done, total, best))

        try:
            if kind == "certify":
                doc = certify(source, Settings.of(values), options)
            else:
                doc = search(cache, source, Settings.of(values), progress)
            conn.send(("done", json.dumps(doc)))
        except GraspkitError as exc:
            conn.send(("error", exc.source, exc.problem))
        except MemoryError:
            cache.entries.clear()
            conn.send(("fail", "out of memory in the search"))
        except Exception as exc:
            conn.send(("fail", f"{type(exc).__name__}: {exc}"))
