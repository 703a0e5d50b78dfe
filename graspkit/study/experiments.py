"""The paper's experiments (Sec. V-A..V-G), run as independent tasks, resumable from their CSV.

`run_experiment(name, meshes, config)` expands an experiment into tasks (mesh x setting x run),
skips the tasks whose rows are already in `OUT/NAME.csv`, runs the rest over worker processes and
appends each task's rows as soon as it finishes (one write, flushed), then writes
`OUT/NAME.json` (the summary) and `OUT/NAME-*.png` (plots in the style of the paper's figures)
from every row of the CSV. A task's rows carry `task_rows`, how many it wrote, so a task cut off
mid-write is detected and run again.

Settings follow Sec. V: mu = 1, alpha = 4, k = 8 cone edges, m = 3, 100 top-level faces, 4
coarsening steps, random initialisation, no fingertip collision model (the paper has none).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.files import atomic_write
from graspkit.study import outcomes
from graspkit.study.plots import plot
from graspkit.study.store import Progress, _group, _num, _stats, _write_rows, read_rows, steps_table

LEVEL_STEPS = [0, 1, 2, 3, 4, 6, 8, 10]  # Sec. V-A


@dataclass
class Config:
    """What the command line can change; the defaults are the paper's settings."""

    runs: int = 100
    seed: int = 0
    levels: list[int] | None = None  # `levels`: the coarsening steps compared; others: [u]
    top_faces: int = 100
    samples: int = 50_000
    contacts: list[int] | None = None  # `contacts`: the m compared (default 3, 4, 5)
    workers: int = 2
    restarts: int = 64  # `best-known`: the large restart count


@dataclass(frozen=True)
class Task:
    """One independent unit of work; its rows share (mesh, setting, run)."""

    kind: str
    mesh: str  # path
    label: str  # mesh name in the CSV
    setting: str
    run: int
    params: dict[str, Any] = field(hash=False, compare=False, default_factory=dict)

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.label, self.setting, self.run)


def _ml(levels: int, reach: float, nb: str, contacts: int = 3, init: str = "random") -> dict[str, Any]:
    return {"levels": levels, "reach": reach, "neighborhood": nb, "contacts": contacts, "init": init}


def settings(name: str, cfg: Config) -> list[tuple[str, str, dict[str, Any]]]:
    """(setting name, task kind, parameters) of experiment `name`."""
    u = (cfg.levels or [4])[0]
    if name == "levels":
        return [(f"u={lv}", "multilevel", _ml(lv, 0.5, "1")) for lv in (cfg.levels or LEVEL_STEPS)]
    if name == "neighbors":
        return [("rings", "neighbors", {"levels": cfg.levels[0] if cfg.levels else 10})]
    if name == "complexity":
        return [("r=1.0", "multilevel", _ml(u, 1.0, "1"))]
    if name == "neighborhood":
        return [(f"eta={nb}", "multilevel", _ml(u, 0.133, nb)) for nb in ("1", "adaptive", "2", "3", "4")]
    if name == "sampling":
        return [("r=0.133", "sampling", {**_ml(u, 0.133, "adaptive"), "samples": cfg.samples})]
    if name == "heuristic":
        return [("kmeans", "heuristic", _ml(u, 0.33, "adaptive", init="kmeans"))]
    if name == "contacts":
        return [(f"m={m}", "multilevel", _ml(u, 0.33, "adaptive", m)) for m in (cfg.contacts or [3, 4, 5])]
    if name in OUTCOMES:
        return outcomes.settings(name, cfg.samples, u, cfg.restarts)
    raise GraspkitError(name, f"unknown experiment; choose one of {', '.join(EXPERIMENTS)}")


#: experiments of graspkit's default run rather than the paper's (graspkit.study.outcomes)
OUTCOMES = outcomes.NAMES
EXPERIMENTS = ("levels", "neighbors", "complexity", "neighborhood", "sampling", "heuristic", "contacts", *OUTCOMES)


def tasks_for(name: str, meshes: list[str], cfg: Config) -> list[Task]:
    """Every task of the experiment, meshes in the given order."""
    out = []
    labels = [Path(m).stem for m in meshes]
    if len(set(labels)) != len(labels):
        raise GraspkitError(", ".join(meshes), "two meshes have the same name; the CSV keys runs by mesh name")
    for path, label in zip(meshes, labels, strict=True):
        for setting, kind, params in settings(name, cfg):
            if kind == "neighbors":
                n = 1
            elif kind == "heuristic":
                n = cfg.runs * math.comb(6, params["contacts"])  # 20 kmeans starts per seed for m = 3
            elif name in OUTCOMES:
                n = outcomes.task_count(kind, cfg.runs)
            else:
                n = cfg.runs
            for run in range(n):
                out.append(Task(kind, path, label, setting, run, {**params, "top_faces": cfg.top_faces,
                                                                  "seed": cfg.seed}))  # fmt: skip
    return out


# --- running one task (in a worker process) -------------------------------------------------

_CACHE: dict[Any, Any] = {}


def _cached(key: Any, make: Callable[[], Any], keep: int = 6) -> Any:
    if key not in _CACHE:
        if len(_CACHE) >= keep:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = make()
    return _CACHE[key]


def _mesh(path: str) -> Any:
    from graspkit import mesh

    return _cached(("mesh", path), lambda: mesh.load(path))


def _hierarchy(path: str, levels: int, top_faces: int) -> Any:
    from graspkit import hierarchy

    return _cached(("hier", path, levels, top_faces), lambda: hierarchy.build(_mesh(path), levels, top_faces))


def _problem(p: dict[str, Any], path: str) -> Any:
    """The multilevel problem of a setting, cached per process (matchers and evaluators are reused)."""
    key = ("problem", path, p["levels"], p["top_faces"], p["reach"], p["neighborhood"], p["init"])
    return _cached(key, lambda: _make_problem(p, path))


def _make_problem(p: dict[str, Any], path: str) -> Any:
    """Sec. V's setting `p` as the facade wires it: Alg. 1 (paper objective), L1, Eq. (1), no fingertip."""
    from graspkit import api
    from graspkit.settings import Settings

    settings = Settings(reach=p["reach"], neighborhood=str(p["neighborhood"]), init=p["init"], objective="paper",
                        beam=1, levels=p["levels"], top_faces=p["top_faces"], fingertip=False)  # fmt: skip
    strategies, _ = api.strategies(settings)
    return api.problem(_hierarchy(path, p["levels"], p["top_faces"]), strategies)


def _fmt(values: Iterable[Any]) -> str:
    return ";".join(str(int(v)) for v in values)


def _run_row(task: Task, p: dict[str, Any], problem: Any, run: Any, seconds: float, method: str) -> dict[str, Any]:
    h = problem.hierarchy
    return {
        "method": method, "seed": run.seed, "start": _fmt(run.start), "levels": len(h.levels) - 1,
        "top_faces": p["top_faces"], "faces_top": h.levels[-1].n_faces, "faces_level0": h.levels[0].n_faces,
        "neighborhood": p["neighborhood"], "reach": p["reach"], "contacts": p["contacts"],
        "quality": run.quality, "reachability": run.reachability, "objective": run.objective,
        "force_closed": int(run.quality > 1e-7), "reachable": int(run.reachability <= p["reach"]),
        "evaluations": run.evaluations, "candidates": sum(lv.candidates for lv in run.levels), "steps": _fmt(lv.steps for lv in run.levels), "seconds": seconds,
        "faces": _fmt(run.faces),
    }  # fmt: skip


def execute(task: Task) -> list[dict[str, Any]]:
    """Run one task and return its rows (without the bookkeeping columns)."""
    from graspkit import multilevel

    p = task.params
    if task.kind in ("feasibility", "best-known", "anytime"):
        return outcomes.execute(task.kind, task.mesh, p, task.run, _cached)
    if task.kind == "neighbors":
        h = _hierarchy(task.mesh, p["levels"], p["top_faces"])
        rows = []
        for lv, level in enumerate(h.levels):
            sizes = np.diff(level.adjacency.indptr)  # ring-1 neighbours, the face itself excluded
            q = np.percentile(sizes, [0, 25, 50, 75, 100])
            rows.append({"method": "ring1", "levels": len(h.levels) - 1, "level": lv, "n_faces": level.n_faces,
                         "nb_min": q[0], "nb_q1": q[1], "nb_median": q[2], "nb_q3": q[3], "nb_max": q[4],
                         "nb_mean": float(sizes.mean())})  # fmt: skip
        return rows
    if task.kind == "multilevel":
        problem = _problem(p, task.mesh)
        seed = p["seed"] + task.run
        t0 = time.perf_counter()
        start = multilevel.starts_for(problem, p["contacts"], seed)[0]
        run = multilevel.refine_multilevel(problem, start, seed)
        return [_run_row(task, p, problem, run, time.perf_counter() - t0, "multilevel")]
    if task.kind == "sampling":
        from graspkit.study.baselines import sample_batch

        problem = _problem(p, task.mesh)
        seed = p["seed"] + task.run
        t0 = time.perf_counter()
        run = multilevel.refine_multilevel(problem, multilevel.starts_for(problem, p["contacts"], seed)[0], seed)
        rows = [_run_row(task, p, problem, run, time.perf_counter() - t0, "multilevel")]
        level0 = problem.hierarchy.levels[0]
        b = sample_batch(level0, problem.hierarchy.center, p["contacts"], p["reach"], p["samples"],
                         np.random.default_rng(seed), evaluator=problem.objective(0).quality)  # fmt: skip
        rows.append({"method": "sampling", "seed": seed, "levels": 0, "faces_level0": level0.n_faces,
                     "reach": p["reach"], "contacts": p["contacts"], "quality": b.quality,
                     "reachability": b.reachability, "objective": b.quality, "force_closed": int(b.quality > 1e-7),
                     "reachable": 1, "evaluations": b.evaluations, "candidates": b.size, "seconds": b.seconds, "draws": b.draws,
                     "faces": _fmt(b.faces)})  # fmt: skip
        return rows
    if task.kind == "heuristic":
        from graspkit.study.baselines import Closer

        problem = _problem(p, task.mesh)
        per_seed = math.comb(6, p["contacts"])
        seed = p["seed"] + task.run // per_seed
        starts = _cached(
            ("starts", task.mesh, p["levels"], p["top_faces"], seed),
            lambda: multilevel.starts_for(problem, p["contacts"], seed),
        )
        start = starts[task.run % per_seed]
        h = problem.hierarchy
        top = h.levels[-1]
        t0 = time.perf_counter()
        closer = _cached(("closer", task.mesh), lambda: Closer(h.levels[0], h.center))
        c = closer.close(top.midpoints[start], top.normals[start], "normal", p["reach"], 4.0, start)
        rows = [{"method": "closing", "seed": seed, "start": _fmt(start), "reach": p["reach"],
                 "contacts": p["contacts"], "quality": c.quality, "reachability": c.reachability,
                 "objective": c.objective, "force_closed": int(c.quality > 1e-7),
                 "reachable": int(c.reachability <= p["reach"]), "evaluations": 1, "candidates": 1,
                 "seconds": time.perf_counter() - t0, "faces": _fmt(c.faces)}]  # fmt: skip
        t0 = time.perf_counter()
        run = multilevel.refine_multilevel(problem, start, seed)
        rows.append(_run_row(task, p, problem, run, time.perf_counter() - t0, "multilevel"))
        return rows
    raise ValueError(f"unknown task kind {task.kind}")


def _execute_keyed(task: Task) -> tuple[Task, list[dict[str, Any]]]:
    return task, execute(task)


# --- the CSV, resuming, the driver ----------------------------------------------------------


def run_experiment(name: str, meshes: list[str], cfg: Config, out: str, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) experiment `name` on `meshes`; write NAME.csv, NAME.json and the plots into `out`."""
    if name not in EXPERIMENTS:
        raise GraspkitError(name, f"unknown experiment; choose one of {', '.join(EXPERIMENTS)}")
    os.makedirs(out, exist_ok=True)
    csv_path = os.path.join(out, f"{name}.csv")
    tasks = tasks_for(name, meshes, cfg)
    kept = read_rows(csv_path, name)
    # rewrite the CSV with only complete tasks (drops a cut-off line), then append
    atomic_write(csv_path, lambda fh: _write_rows(fh, kept, header=True), "w")
    done = {(r["mesh"], r["setting"], int(r["run"])) for r in kept}
    todo = [t for t in tasks if t.key not in done]
    bar = Progress(name, len(tasks), len(tasks) - len(todo), progress)
    with open(csv_path, "a", newline="") as fh:

        def record(task: Task, rows: list[dict[str, Any]]) -> None:
            for r in rows:
                r.update(experiment=name, mesh=task.label, setting=task.setting, run=task.run, task_rows=len(rows))
            _write_rows(fh, rows)
            fh.flush()
            os.fsync(fh.fileno())
            bar.step(f"{task.label} {task.setting} #{task.run}")

        workers = max(1, min(cfg.workers, len(todo)))
        if workers == 1:
            for t in todo:
                record(t, execute(t))
        else:
            import multiprocessing as mp

            from graspkit.multilevel import prepare_worker

            ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
            with ProcessPoolExecutor(workers, mp_context=ctx, initializer=prepare_worker) as pool:
                pending = {pool.submit(_execute_keyed, t) for t in todo}
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in finished:
                        record(*f.result())
    bar.close()
    rows = read_rows(csv_path, name)
    summary = summarize(name, rows, cfg)
    summary["plots"] = plot(name, rows, out, [Path(m).stem for m in meshes])
    atomic_write(os.path.join(out, f"{name}.json"), lambda fh: fh.write(json.dumps(summary, indent=2) + "\n"))
    return summary


# --- summaries ------------------------------------------------------------------------------


def summarize(name: str, rows: list[dict[str, str]], cfg: Config) -> dict[str, Any]:
    """Per mesh, setting and method: statistics of Q, R, evaluations and time; experiment extras."""
    summary: dict[str, Any] = {"experiment": name, "rows": len(rows), "config": cfg.__dict__, "groups": []}
    if name == "neighbors":
        summary["groups"] = [
            {"mesh": r["mesh"], "level": int(r["level"]), "faces": int(r["n_faces"]),
             **{k: float(r[f"nb_{k}"]) for k in ("min", "q1", "median", "q3", "max", "mean")}}
            for r in rows
        ]  # fmt: skip
        return summary
    for (mesh, setting, method), g in _group(rows, "mesh", "setting", "method").items():
        q = _num(g, "quality")
        reachable = [r for r in g if r["reachable"] == "1"]
        entry = {
            "mesh": mesh, "setting": setting, "method": method, "runs": len(g),
            "reachable_share": len(reachable) / len(g), "force_closed_share": float(_num(g, "force_closed").mean()),
            "quality": _stats(q), "quality_reachable": _stats(_num(reachable, "quality")),
            "reachability": _stats(_num(g, "reachability")), "evaluations": _stats(_num(g, "evaluations")),
            "candidates": _stats(_num(g, "candidates")),
            "seconds": _stats(_num(g, "seconds")),
        }  # fmt: skip
        if method == "sampling":
            entry["draws"] = _stats(_num(g, "draws"))
        summary["groups"].append(entry)
    if name == "levels":
        summary["steps"] = {m: steps_table(g) for (m,), g in _group(rows, "mesh").items()}
    if name == "best-known":
        summary["best_known"] = outcomes.best_known_table(rows)
    if name == "feasibility":
        summary["feasible_share"] = {
            f"{m}/{s}": float(np.mean([r["force_closed"] == "1" and r["reachable"] == "1" for r in g]))
            for (m, s), g in _group(rows, "mesh", "setting").items()
        }
    if name in ("heuristic", "sampling"):
        pairs = {}
        for (mesh,), g in _group(rows, "mesh").items():
            by = _group(g, "setting", "run")
            diff = []
            for pair in by.values():
                q = {r["method"]: float(r["quality"]) for r in pair}
                other = "closing" if name == "heuristic" else "sampling"
                if "multilevel" in q and other in q:
                    diff.append(q["multilevel"] - q[other])
            d = np.array(diff)
            pairs[mesh] = {"multilevel_minus_baseline": _stats(d), "share_positive": float((d > 0).mean()) if len(d) else None,
                           "share_negative": float((d < 0).mean()) if len(d) else None}  # fmt: skip
        summary["pairwise"] = pairs
    return summary


# --- plots ------------------------------------------------------------------------------------
