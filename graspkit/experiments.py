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

import csv
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspkit import outcomes
from graspkit.errors import GraspkitError
from graspkit.files import atomic_write

COLUMNS = [
    "experiment", "mesh", "setting", "run", "task_rows", "method", "seed", "start", "levels", "top_faces",
    "faces_top", "faces_level0", "neighborhood", "reach", "contacts", "quality", "reachability", "objective",
    "force_closed", "reachable", "evaluations", "steps", "seconds", "draws", "faces", "level", "n_faces",
    "nb_min", "nb_q1", "nb_median", "nb_q3", "nb_max", "nb_mean", "candidates",
]  # fmt: skip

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


#: experiments of graspkit's default run rather than the paper's (graspkit.outcomes)
OUTCOMES = ("feasibility", "best-known", "anytime")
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
        from graspkit.baselines import sample_batch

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
        from graspkit.baselines import Closer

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


def read_rows(path: str, name: str) -> list[dict[str, str]]:
    """The complete tasks' rows of an experiment CSV (an interrupted task's partial rows dropped)."""
    if not os.path.exists(path):
        return []
    with open(path, newline="") as fh:
        text = fh.read()
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    if header != COLUMNS[: len(header)]:  # an older graspkit's CSV lacks only the newest columns
        raise GraspkitError(path, "not a graspkit experiment CSV (unexpected columns); use another --out")
    complete_text = text if text.endswith("\n") else text[: text.rfind("\n") + 1]  # drop a cut-off last line
    rows = [r for r in csv.DictReader(io.StringIO(complete_text)) if None not in r.values() and None not in r]
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for r in rows:
        if r["experiment"] != name:
            raise GraspkitError(path, f"holds rows of experiment {r['experiment']!r}, not {name!r}")
        groups.setdefault((r["mesh"], r["setting"], r["run"]), []).append(r)
    return [r for g in groups.values() if all(len(g) == int(x["task_rows"] or -1) for x in g) for r in g]


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, name: str, total: int, done: int, enabled: bool = True) -> None:
        self.name, self.total, self.done, self.enabled = name, total, done, enabled
        self.t0, self.start_done = time.perf_counter(), done
        self.show()

    def show(self, extra: str = "") -> None:
        if not self.enabled:
            return
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(width * frac) + "." * (width - int(width * frac))
        ran = self.done - self.start_done
        eta = (time.perf_counter() - self.t0) / ran * (self.total - self.done) if ran else float("nan")
        eta_s = f" eta {eta:.0f}s" if math.isfinite(eta) else ""
        sys.stderr.write(f"\r{self.name} [{bar}] {self.done}/{self.total}{eta_s} {extra[:40]:<40}")
        sys.stderr.flush()

    def step(self, extra: str = "") -> None:
        self.done += 1
        self.show(extra)

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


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


def _write_rows(fh: Any, rows: list[dict[str, Any]], header: bool = False) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({c: r.get(c, "") for c in COLUMNS})
    fh.write(buf.getvalue())  # one write per task: a kill leaves at most one cut-off line


# --- summaries ------------------------------------------------------------------------------


def _num(rows: list[dict[str, str]], col: str) -> np.ndarray:
    return np.array([float(r[col]) for r in rows if r.get(col, "") != ""], dtype=np.float64)


def _stats(x: np.ndarray) -> dict[str, float | int]:
    if not len(x):
        return {"n": 0}
    q = np.percentile(x, [25, 50, 75])
    return {"n": int(len(x)), "mean": float(x.mean()), "min": float(x.min()), "q1": float(q[0]),
            "median": float(q[1]), "q3": float(q[2]), "max": float(x.max())}  # fmt: skip


def _group(rows: list[dict[str, str]], *cols: str) -> dict[tuple[str, ...], list[dict[str, str]]]:
    out: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for r in rows:
        out.setdefault(tuple(r[c] for c in cols), []).append(r)
    return out


def steps_table(rows: list[dict[str, str]]) -> dict[str, dict[str, dict[str, float]]]:
    """Fig. 6: per number of coarsening steps u, max and mean hill-climbing steps on each level."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for r in rows:
        steps = [int(s) for s in r["steps"].split(";")] if r["steps"] else []
        u = int(r["levels"])
        for i, s in enumerate(steps):  # listed from the top level (u) down to level 0
            cell = out.setdefault(str(u), {}).setdefault(str(u - i), {"max": 0, "sum": 0, "n": 0})
            cell["max"] = max(cell["max"], s)
            cell["sum"] += s
            cell["n"] += 1
    for per in out.values():
        for cell in per.values():
            cell["mean"] = cell.pop("sum") / cell.pop("n")
    return out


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


def _anytime_figure(rows: list[dict[str, str]], meshes: list[str]) -> Any:
    """Best feasible Q against wall time, graspkit and sampling: median line and quartile band per mesh and r."""
    import matplotlib.pyplot as plt

    budgets = np.linspace(0.25, outcomes.BUDGET, 64)
    curves = outcomes.anytime_curves(rows, budgets)
    settings_ = sorted({r["setting"] for r in rows})
    fig, grid = plt.subplots(
        len(settings_), len(meshes), figsize=(3.6 * len(meshes), 3.0 * len(settings_)), squeeze=False
    )
    for i, setting in enumerate(settings_):
        for j, mesh in enumerate(meshes):
            ax = grid[i, j]
            for method, colour in (("graspkit", "tab:blue"), ("sampling", "tab:orange")):
                c = curves.get((mesh, setting, method))
                if c is None:
                    continue
                q1, med, q3 = np.percentile(c, [25, 50, 75], axis=0)
                ax.plot(budgets, med, color=colour, label=f"{method} (median of {len(c)})")
                ax.fill_between(budgets, q1, q3, color=colour, alpha=0.25)
            ax.axvline(0.5, color="grey", lw=0.6, ls=":")
            ax.set(title=f"{mesh}, {setting}", xlabel="wall time (s)", ylabel="best feasible Q")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
    return fig


def _save(fig: Any, path: str) -> str:
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110, bbox_inches="tight"), "wb")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _axes(n: int, w: float = 4.0, h: float = 3.2) -> tuple[Any, list[Any]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n, figsize=(w * n, h), squeeze=False)
    return fig, list(axes[0])


def _setting_key(s: str) -> tuple[float, str]:
    v = s.split("=")[-1]
    try:
        return (float(v), s)
    except ValueError:
        return (1.5, s)  # 'adaptive' between eta 1 and 2, as in Fig. 9


def _box(ax: Any, data: list[np.ndarray], labels: list[str]) -> None:
    ax.boxplot([d if len(d) else [np.nan] for d in data], tick_labels=labels, widths=0.6)
    ax.grid(axis="y", alpha=0.3)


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

    by_mesh = _group(rows, "mesh")
    if name == "anytime":
        save(_anytime_figure(rows, meshes), "anytime")
        return files
    if name in OUTCOMES:
        return files
    if name == "neighbors":
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = sorted(by_mesh[(mesh,)], key=lambda r: int(r["level"]))
            stats = [{"med": float(r["nb_median"]), "q1": float(r["nb_q1"]), "q3": float(r["nb_q3"]),
                      "whislo": float(r["nb_min"]), "whishi": float(r["nb_max"]), "mean": float(r["nb_mean"]),
                      "label": r["level"]} for r in g]  # fmt: skip
            ax.bxp(stats, showmeans=True, showfliers=False)
            ax.set(title=f"{mesh}: ring-1 sizes (Fig. 7)", xlabel="level", ylabel="faces in ring 1")
            ax.grid(axis="y", alpha=0.3)
        save(fig, "fig7-ring1")
        return files
    if name == "levels":
        fig, axes = _axes(1, 1.6 * len(meshes) + 3)
        ax = axes[0]
        settings_ = sorted({r["setting"] for r in rows}, key=_setting_key)
        width = 0.8 / len(meshes)
        for j, mesh in enumerate(meshes):
            g = _group(by_mesh[(mesh,)], "setting")
            share = [100 * float(_num(g.get((s,), []), "reachable").mean()) if (s,) in g else 0 for s in settings_]
            ax.bar(np.arange(len(settings_)) + j * width, share, width, label=mesh)
        ax.set_xticks(np.arange(len(settings_)) + 0.4 - width / 2, [s.split("=")[1] for s in settings_])
        ax.set(xlabel="coarsening steps", ylabel="reachable grasps (%)", ylim=(0, 105), title="Fig. 4: reachable share")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        save(fig, "fig4-reachable")
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = _group([r for r in by_mesh[(mesh,)] if r["reachable"] == "1"], "setting")
            _box(ax, [_num(g.get((s,), []), "quality") for s in settings_], [s.split("=")[1] for s in settings_])
            ax.set(title=mesh, xlabel="coarsening steps", ylabel="Q")
        fig.suptitle("Fig. 5: Q of the reachable grasps (r = 0.5, eta = 1)")
        save(fig, "fig5-quality")
        import matplotlib.pyplot as plt

        fig, grid = plt.subplots(len(meshes), 1, figsize=(9.0, 3.0 * len(meshes)), squeeze=False)
        for ax, mesh in zip(grid[:, 0], meshes, strict=True):
            table = steps_table(by_mesh[(mesh,)])
            us = sorted(table, key=int, reverse=True)
            cols = sorted({int(lv) for t in table.values() for lv in t}, reverse=True)
            cells = [[f"{table[u][str(c)]['max']}/{table[u][str(c)]['mean']:.1f}" if str(c) in table[u] else ""
                      for c in cols] for u in us]  # fmt: skip
            ax.axis("off")
            t = ax.table(cells, rowLabels=[f"u={u}" for u in us], colLabels=[f"L{c}" for c in cols], loc="center")
            t.auto_set_font_size(False)
            t.set_fontsize(8)
            t.scale(1.0, 1.3)
            ax.set_title(f"{mesh}: max/avg hill-climbing steps per level (Fig. 6)")
        save(fig, "fig6-steps")
        return files
    if name == "complexity":
        fig, axes = _axes(1, 1.2 * len(meshes) + 2)
        _box(axes[0], [_num(by_mesh[(m,)], "quality") for m in meshes], meshes)
        axes[0].set(title="Fig. 8: Q per object (r = 1.0)", ylabel="Q")
        save(fig, "fig8-quality")
        return files
    if name in ("neighborhood", "contacts"):
        cols = ["quality", "evaluations", "candidates"] if name == "neighborhood" else ["quality"]
        cols = [c for c in cols if len(_num(rows, c))]  # rows of older CSVs may lack candidates
        import matplotlib.pyplot as plt

        if name == "neighborhood":  # one row of panels per mesh
            fig, grid = plt.subplots(
                len(meshes), len(cols), figsize=(4.0 * len(cols), 3.0 * len(meshes)), squeeze=False
            )
        else:
            fig, grid = plt.subplots(1, len(meshes), figsize=(4.0 * len(meshes), 3.2), squeeze=False)
            grid = grid.T
        for i, mesh in enumerate(meshes):
            g = _group(by_mesh[(mesh,)], "setting")
            order = sorted(g, key=lambda k: _setting_key(k[0]))
            for j, col in enumerate(cols):
                ax = grid[i, j]
                _box(ax, [_num(g[k], col) for k in order], [k[0].split("=")[1] for k in order])
                fig_no = "Fig. 9" if name == "neighborhood" else "Fig. 13"
                ax.set(title=f"{mesh} ({fig_no})", xlabel="eta" if name == "neighborhood" else "contacts m",
                       ylabel={"quality": "Q", "evaluations": "exact hulls computed"}.get(col, "grasps compared"))  # fmt: skip
        save(fig, "fig9-eta" if name == "neighborhood" else "fig13-contacts")
        return files
    if name == "sampling":
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = _group(by_mesh[(mesh,)], "method")
            ml, sm = _num(g.get(("multilevel",), []), "quality"), _num(g.get(("sampling",), []), "quality")
            both = np.concatenate([ml, sm]) if len(ml) + len(sm) else np.array([0.0, 1e-3])
            bins = np.linspace(0.9 * float(both.min()), 1.05 * float(both.max()) + 1e-9, 21)
            ax.hist(
                sm,
                bins,
                color="tab:green",
                alpha=0.6,
                label=f"best of batch ({np.mean(_num(g.get(('sampling',), []), 'seconds')):.1f} s)",
            )
            ax.hist(
                ml,
                bins,
                color="tab:blue",
                alpha=0.6,
                label=f"multilevel ({np.mean(_num(g.get(('multilevel',), []), 'seconds')):.1f} s)",
            )
            ax.set(title=f"{mesh} (Fig. 10, r = 0.133)", xlabel="Q", ylabel="runs")
            ax.legend(fontsize=8)
        save(fig, "fig10-sampling")
        return files
    if name == "heuristic":
        fig, axes = _axes(2, 1.2 * len(meshes) + 3)
        data, labels, diffs = [], [], []
        for mesh in meshes:
            g = _group(by_mesh[(mesh,)], "method")
            for k, method in ((1, "closing"), (2, "multilevel")):
                data.append(_num(g.get((method,), []), "quality"))
                labels.append(f"{mesh[:6]}({k})")
            pairs = _group(by_mesh[(mesh,)], "run")
            d = [float(next(r["quality"] for r in p if r["method"] == "multilevel"))
                 - float(next(r["quality"] for r in p if r["method"] == "closing"))
                 for p in pairs.values() if {r["method"] for r in p} >= {"closing", "multilevel"}]  # fmt: skip
            diffs.append(np.array(d))
        _box(axes[0], data, labels)
        axes[0].set(title="Fig. 11: closing (1) vs multilevel (2)", ylabel="Q")
        axes[0].tick_params(axis="x", labelrotation=45)
        _box(axes[1], diffs, meshes)
        axes[1].axhline(0, color="k", lw=0.8)
        axes[1].set(title="Q(multilevel) - Q(closing), same start", ylabel="difference")
        save(fig, "fig11-heuristic")
        return files
    return files
