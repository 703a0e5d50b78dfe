"""The study's runner: an experiment as independent tasks, resumable from its CSV.

`run_experiment(name, meshes, config)` expands an experiment (`EXPERIMENTS`, one module each,
behind the `base.Experiment` interface) into tasks (mesh x setting x run), skips the tasks whose
rows are already in `OUT/NAME.csv`, runs the rest over worker processes and appends each task's
rows as soon as it finishes (one write, flushed), then writes `OUT/NAME.json` (the summary) and
`OUT/NAME-*.png` (plots in the style of the paper's figures) from every row of the CSV. A task's
rows carry `task_rows`, how many it wrote, so a task cut off mid-write is detected and run again.

Settings follow Sec. V: mu = 1, alpha = 4, k = 8 cone edges, m = 3, 100 top-level faces, 4
coarsening steps, random initialisation, no fingertip collision model (the paper has none).
"""

from __future__ import annotations

import json
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from graspkit.errors import GraspkitError
from graspkit.files import atomic_write
from graspkit.study.anytime import Anytime
from graspkit.study.base import Config, Experiment, Task
from graspkit.study.best_known import BestKnown
from graspkit.study.complexity import Complexity
from graspkit.study.contacts import Contacts
from graspkit.study.feasibility import Feasibility
from graspkit.study.heuristic import Heuristic
from graspkit.study.levels import Levels
from graspkit.study.neighborhood import Neighborhood
from graspkit.study.neighbors import Neighbors
from graspkit.study.plots import _save
from graspkit.study.sampling import Sampling
from graspkit.study.store import Progress, _write_rows, read_rows

#: every experiment by name: the paper's (Sec. V-A..V-G), then graspkit's default run's
EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (Levels(), Neighbors(), Complexity(), Neighborhood(), Sampling(), Heuristic(), Contacts(),
              Feasibility(), BestKnown(), Anytime())
}  # fmt: skip


def experiment(name: str) -> Experiment:
    """The experiment called `name`; GraspkitError listing them if unknown."""
    if name not in EXPERIMENTS:
        raise GraspkitError(name, f"unknown experiment; choose one of {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def tasks_for(name: str, meshes: list[str], cfg: Config) -> list[Task]:
    """Every task of the experiment, meshes in the given order."""
    exp = experiment(name)
    labels = [Path(m).stem for m in meshes]
    if len(set(labels)) != len(labels):
        raise GraspkitError(", ".join(meshes), "two meshes have the same name; the CSV keys runs by mesh name")
    out = []
    for path, label in zip(meshes, labels, strict=True):
        for setting, kind, params in exp.settings(cfg):
            full = {**params, "top_faces": cfg.top_faces, "seed": cfg.seed}
            out += [Task(name, kind, path, label, setting, run, full) for run in range(exp.task_count(params, cfg))]
    return out


def execute(task: Task) -> list[dict[str, Any]]:
    """Run one task (in a worker process) and return its rows, without the bookkeeping columns."""
    return EXPERIMENTS[task.experiment].execute(task)


def _execute_keyed(task: Task) -> tuple[Task, list[dict[str, Any]]]:
    return task, execute(task)


def run_experiment(name: str, meshes: list[str], cfg: Config, out: str, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) experiment `name` on `meshes`; write NAME.csv, NAME.json and the plots into `out`."""
    tasks = tasks_for(name, meshes, cfg)
    os.makedirs(out, exist_ok=True)
    csv_path = os.path.join(out, f"{name}.csv")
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

            from graspkit.restarts import prepare_worker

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


def summarize(name: str, rows: list[dict[str, str]], cfg: Config) -> dict[str, Any]:
    """Per mesh, setting and method: statistics of Q, R, evaluations and time; the experiment's extras."""
    exp = experiment(name)
    summary: dict[str, Any] = {"experiment": name, "rows": len(rows), "config": cfg.__dict__,
                               "groups": exp.groups(rows)}  # fmt: skip
    exp.summarize(rows, summary)
    return summary


def plot(name: str, rows: list[dict[str, str]], out: str, order: list[str] | None = None) -> list[str]:
    """The experiment's PNGs (paper figure style), meshes in `order` first; returns their file names."""
    if not rows:
        return []
    import matplotlib

    matplotlib.use("Agg")
    present = set(r["mesh"] for r in rows)
    meshes = [m for m in (order or []) if m in present]
    meshes += [m for m in dict.fromkeys(r["mesh"] for r in rows) if m not in meshes]
    files: list[str] = []

    def save(fig: Any, suffix: str) -> None:
        files.append(os.path.basename(_save(fig, os.path.join(out, f"{name}-{suffix}.png"))))

    experiment(name).plot(rows, meshes, save)
    return files


__all__ = ["EXPERIMENTS", "Config", "Experiment", "Task", "experiment", "run_experiment", "summarize", "tasks_for"]
