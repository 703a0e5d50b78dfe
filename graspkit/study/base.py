"""The experiment interface and what experiments share: configuration, tasks, problems, rows.

An `Experiment` says which settings it compares (`settings`), how many tasks each has
(`task_count`), what one task computes (`execute`, rows of `store.COLUMNS`), what its summary adds
(`summarize`) and which figures it draws (`plot`). `graspkit.study.experiments` runs, resumes,
summarises and plots any of them the same way. A task runs in a worker process; problems and
hierarchies are cached per process (`cached`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.settings import DEFAULTS, STUDY_DEFAULTS
from graspkit.study.store import _group, _num, _stats

#: one compared setting: (name in the CSV, task kind, parameters)
Setting = tuple[str, str, dict[str, Any]]
#: save(figure, suffix) writes OUT/NAME-suffix.png
Save = Callable[[Any, str], None]


@dataclass
class Config:
    """What the command line can change; the defaults are the paper's settings."""

    runs: int = STUDY_DEFAULTS.runs
    seed: int = DEFAULTS.seed
    levels: list[int] | None = None  # `levels`: the coarsening steps compared; others: [u]
    top_faces: int = DEFAULTS.top_faces
    samples: int = STUDY_DEFAULTS.samples
    contacts: list[int] | None = None  # `contacts`: the m compared (default 3, 4, 5)
    workers: int = 2
    restarts: int = STUDY_DEFAULTS.restarts  # `best-known`: the large restart count

    @property
    def steps(self) -> int:
        """The coarsening steps u of experiments that use one (default: `Settings.levels`)."""
        return (self.levels or [DEFAULTS.levels])[0]


@dataclass(frozen=True)
class Task:
    """One independent unit of work of an experiment; its rows share (mesh, setting, run)."""

    experiment: str
    kind: str
    mesh: str  # path
    label: str  # mesh name in the CSV
    setting: str
    run: int
    params: dict[str, Any] = field(hash=False, compare=False, default_factory=dict)

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.label, self.setting, self.run)


class Experiment:
    """One experiment of the study (see the module docstring); subclasses override what differs."""

    name = ""
    #: what it reproduces, e.g. "Sec. V-A, Figs. 4-6"
    reproduces = ""

    def settings(self, cfg: Config) -> list[Setting]:
        raise NotImplementedError

    def task_count(self, params: dict[str, Any], cfg: Config) -> int:
        """Tasks per mesh and setting (default: one per run)."""
        return cfg.runs

    def execute(self, task: Task) -> list[dict[str, Any]]:
        """The rows of one task (multilevel runs of the paper's Alg. 1 by default)."""
        return multilevel_rows(task)

    def groups(self, rows: list[dict[str, str]]) -> list[dict[str, Any]]:
        """The summary's groups: per mesh, setting and method, statistics of Q, R, work and time."""
        out = []
        for (mesh, setting, method), g in _group(rows, "mesh", "setting", "method").items():
            reachable = [r for r in g if r["reachable"] == "1"]
            entry = {
                "mesh": mesh, "setting": setting, "method": method, "runs": len(g),
                "reachable_share": len(reachable) / len(g), "force_closed_share": _share(_num(g, "force_closed")),
                "quality": _stats(_num(g, "quality")), "quality_reachable": _stats(_num(reachable, "quality")),
                "reachability": _stats(_num(g, "reachability")), "evaluations": _stats(_num(g, "evaluations")),
                "candidates": _stats(_num(g, "candidates")), "seconds": _stats(_num(g, "seconds")),
            }  # fmt: skip
            if method == "sampling":
                entry["draws"] = _stats(_num(g, "draws"))
            out.append(entry)
        return out

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        """Add this experiment's extras to the summary."""

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        """Draw this experiment's figures (meshes in display order)."""


def _share(flags: np.ndarray) -> float | None:
    """The mean of 0/1 flags; None (JSON null, not NaN) when the rows have none (anytime's)."""
    return float(flags.mean()) if len(flags) else None


# --------------------------------------------------------------------------- per-process caches

_CACHE: dict[Any, Any] = {}


def cached(key: Any, make: Callable[[], Any], keep: int = 6) -> Any:
    """`make()` once per key and process (the last `keep` kept): hierarchies, problems, closers."""
    if key not in _CACHE:
        if len(_CACHE) >= keep:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = make()
    return _CACHE[key]


def mesh_of(path: str) -> Any:
    from graspkit import mesh

    return cached(("mesh", path), lambda: mesh.load(path))


def hierarchy_of(path: str, levels: int, top_faces: int) -> Any:
    from graspkit import hierarchy

    return cached(("hier", path, levels, top_faces), lambda: hierarchy.build(mesh_of(path), levels, top_faces))


def paper_problem(p: dict[str, Any], path: str) -> Any:
    """Sec. V's setting `p` as the facade wires it: Alg. 1 (paper objective), L1, Eq. (1), no
    fingertip; cached per process (matchers and evaluators are reused)."""

    def make() -> Any:
        from graspkit import api
        from graspkit.settings import Settings

        settings = Settings(reach=p["reach"], neighborhood=str(p["neighborhood"]), init=p["init"], objective="paper",
                            beam=1, levels=p["levels"], top_faces=p["top_faces"], fingertip=False)  # fmt: skip
        strategies, _ = api.strategies(settings)
        return api.problem(hierarchy_of(path, p["levels"], p["top_faces"]), strategies)

    key = ("problem", path, p["levels"], p["top_faces"], p["reach"], p["neighborhood"], p["init"])
    return cached(key, make)


def default_problem(path: str, reach: float, objective: str = DEFAULTS.objective, collision: bool = False, ring: int = 0,
                    levels: int = DEFAULTS.levels, top_faces: int = DEFAULTS.top_faces) -> Any:  # fmt: skip
    """A problem with `graspkit run`'s defaults (cached hierarchy), optionally the fingertip model;
    cached per process."""

    def make() -> Any:
        from graspkit import api
        from graspkit.settings import Settings

        settings = Settings(reach=reach, objective=objective, beam=DEFAULTS.beam if objective == "feasible" else 1, levels=levels,
                            top_faces=top_faces, neighborhood=str(ring) if ring else DEFAULTS.neighborhood,
                            fingertip=collision)  # fmt: skip
        problem = api.prepare(path, settings).problem
        problem.warm()
        return problem

    return cached(("default", path, reach, objective, collision, ring, levels, top_faces), make)


# --------------------------------------------------------------------------- rows


def ml(
    levels: int, reach: float, nb: str, contacts: int = DEFAULTS.contacts, init: str = DEFAULTS.init
) -> dict[str, Any]:
    """The parameters of a multilevel setting."""
    return {"levels": levels, "reach": reach, "neighborhood": nb, "contacts": contacts, "init": init}


def fmt(values: Iterable[Any]) -> str:
    return ";".join(str(int(v)) for v in values)


def run_row(p: dict[str, Any], problem: Any, run: Any, seconds: float, method: str) -> dict[str, Any]:
    """The CSV row of one multilevel run."""
    h = problem.hierarchy
    return {
        "method": method, "seed": run.seed, "start": fmt(run.start), "levels": len(h.levels) - 1,
        "top_faces": p["top_faces"], "faces_top": h.levels[-1].n_faces, "faces_level0": h.levels[0].n_faces,
        "neighborhood": p["neighborhood"], "reach": p["reach"], "contacts": p["contacts"],
        "quality": run.quality, "reachability": run.reachability, "objective": run.objective,
        "force_closed": int(run.quality > FORCE_CLOSURE_TOL), "reachable": int(run.reachability <= p["reach"]),
        "evaluations": run.evaluations, "candidates": sum(lv.candidates for lv in run.levels),
        "steps": fmt(lv.steps for lv in run.levels), "seconds": seconds, "faces": fmt(run.faces),
    }  # fmt: skip


def multilevel_rows(task: Task) -> list[dict[str, Any]]:
    """One Alg. 1 run from the initialiser's first start for seed + run."""
    from graspkit import multilevel

    p = task.params
    problem = paper_problem(p, task.mesh)
    seed = p["seed"] + task.run
    t0 = time.perf_counter()
    start = multilevel.starts_for(problem, p["contacts"], seed)[0]
    run = multilevel.refine_multilevel(problem, start, seed)
    return [run_row(p, problem, run, time.perf_counter() - t0, "multilevel")]


def default_run(problem: Any, seed: int) -> Any:
    """One run of `graspkit run`'s default search (default contacts) from the first start of `seed`."""
    from graspkit import multilevel, restarts

    return restarts.run_one(problem, multilevel.starts_for(problem, DEFAULTS.contacts, seed)[0], seed)


def outcome_row(method: str, run: Any, reach: float, seconds: float, seed: int) -> dict[str, Any]:
    """The CSV row of one default run (the experiments on graspkit's own default)."""
    return {
        "method": method, "seed": seed, "reach": reach, "contacts": DEFAULTS.contacts, "quality": run.quality,
        "reachability": run.reachability, "objective": run.objective,
        "force_closed": int(run.quality > FORCE_CLOSURE_TOL), "reachable": int(run.reachability <= reach),
        "evaluations": run.evaluations, "seconds": seconds, "faces": fmt(run.faces),
    }  # fmt: skip


def pairwise(rows: list[dict[str, str]], other: str) -> dict[str, Any]:
    """Per mesh: Q(multilevel) - Q(other) over runs that have both (same setting and run)."""
    pairs = {}
    for (mesh,), g in _group(rows, "mesh").items():
        diff = []
        for pair in _group(g, "setting", "run").values():
            q = {r["method"]: float(r["quality"]) for r in pair}
            if "multilevel" in q and other in q:
                diff.append(q["multilevel"] - q[other])
        d = np.array(diff)
        pairs[mesh] = {"multilevel_minus_baseline": _stats(d), "share_positive": float((d > 0).mean()) if len(d) else None,
                       "share_negative": float((d < 0).mean()) if len(d) else None}  # fmt: skip
    return pairs
