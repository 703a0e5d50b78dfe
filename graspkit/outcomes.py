"""Experiments on what a default run delivers (beyond Sec. V): feasibility, best known, anytime.

- ``feasibility``: per mesh and r in {0.5, 0.33}, seeds 0..runs-1 of `graspkit run`'s defaults
  (fingertip model on) under the paper's objective and graspkit's ("feasible"): the share of runs
  whose grasp is force-closed and reachable.
- ``best-known``: per mesh and r in {0.133, 0.33, 0.5}, the best objective any of these found:
  3 batches of the best of 50,000 random reachable grasps, the best of 64 default runs, the best of
  8 default runs with a fixed 3-ring, and the default runs themselves (seeds 0..19); no fingertip
  model, as the sampling baseline has none. The table gives the median default run over the best.
- ``anytime``: per mesh and seed, the best feasible Q against wall time for graspkit (the runs of
  `graspkit run --time-budget`: a quick first run from a sampled chunk, then default runs) and for random sampling (chunks of reachable grasps,
  each chunk's best found exactly), both from the same prepared problem, for `BUDGET` seconds.

Tasks produce rows of `experiments.COLUMNS`; `experiments` runs, resumes, summarises and plots them.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

#: seconds of each anytime trajectory
BUDGET = 8.0
#: reachable grasps per sampling chunk in the anytime experiment
CHUNK = 2000
#: the best-known methods before the default runs: 3 sampling batches, many restarts, 8 restarts with ring 3
BEST_KNOWN_METHODS = ("sample", "sample", "sample", "restarts", "restarts8-ring3")


def settings(name: str, samples: int, levels: int, restarts: int) -> list[tuple[str, str, dict[str, Any]]]:
    """(setting, task kind, parameters) of the experiments of this module; `levels` coarsening steps,
    `restarts` the best-known experiment's large restart count (64)."""
    if name == "feasibility":
        return [
            (f"r={r}/{objective}", "feasibility", {"reach": r, "objective": objective, "levels": levels})
            for r in (0.5, 0.33)
            for objective in ("paper", "feasible")
        ]
    if name == "best-known":
        return [
            (f"r={r}", "best-known", {"reach": r, "samples": samples, "levels": levels, "restarts": restarts})
            for r in (0.133, 0.33, 0.5)
        ]
    if name == "anytime":
        return [(f"r={r}", "anytime", {"reach": r, "samples": CHUNK, "levels": levels}) for r in (0.5, 0.133)]
    raise KeyError(name)


def task_count(kind: str, runs: int) -> int:
    """Tasks per mesh and setting: `runs` (best-known: its methods, then `runs` default runs)."""
    return len(BEST_KNOWN_METHODS) + runs if kind == "best-known" else runs


def make_problem(
    path: str,
    reach: float,
    objective: str = "feasible",
    collision: bool = False,
    ring: int = 0,
    levels: int = 4,
    top_faces: int = 100,
) -> Any:
    """A problem with `graspkit run`'s defaults (cached hierarchy), optionally the fingertip model."""
    from graspkit import cli, multilevel
    from graspkit.cache import load_hierarchy

    neighborhood = str(ring) if ring else "adaptive"
    built, _ = cli.build_strategies("l1", "centroid", neighborhood, "random", [], 1.0, 8)
    strategies = multilevel.Strategies(
        built["quality"], built["reachability"], built["neighborhood"], built["initializer"],
        reach=reach, alpha=4.0, objective=objective, beam=3 if objective == "feasible" else 1,
    )  # fmt: skip
    model, hierarchy, _ = load_hierarchy(path, levels, top_faces)
    feas = cli.fingertip_feasibility(path, model, hierarchy, None, 0.0, 3) if collision else None
    if feas is not None:
        strategies.initializer = cli.feas_initializer(strategies.initializer)
    problem = multilevel.Problem(
        hierarchy,
        strategies,
        allowed=None if feas is None else feas.allowed,
        grasp_filter=None if feas is None else feas.grasp_filter,
    )
    problem.warm()
    return problem


def _run(problem: Any, seed: int) -> Any:
    from graspkit import multilevel

    return multilevel.run_one(problem, multilevel.starts_for(problem, 3, seed)[0], seed)


def _row(method: str, run: Any, reach: float, seconds: float, seed: int) -> dict[str, Any]:
    return {
        "method": method, "seed": seed, "reach": reach, "contacts": 3, "quality": run.quality,
        "reachability": run.reachability, "objective": run.objective,
        "force_closed": int(run.quality > 1e-7), "reachable": int(run.reachability <= reach),
        "evaluations": run.evaluations, "seconds": seconds, "faces": ";".join(str(int(f)) for f in run.faces),
    }  # fmt: skip


def execute(kind: str, path: str, params: dict[str, Any], run: int, cached: Any) -> list[dict[str, Any]]:
    """The rows of one task; `cached(key, make)` keeps problems per worker process."""
    reach, seed0 = float(params["reach"]), int(params["seed"])
    shape = {"levels": int(params["levels"]), "top_faces": int(params["top_faces"])}
    if kind == "feasibility":
        objective = params["objective"]
        problem = cached(
            ("outcomes", path, reach, objective, True, 0, *shape.values()),
            lambda: make_problem(path, reach, objective, True, **shape),
        )
        t0 = time.perf_counter()
        r = _run(problem, seed0 + run)
        return [_row(params["objective"], r, reach, time.perf_counter() - t0, seed0 + run)]
    if kind == "best-known":
        return _best_known(path, params, run, cached, shape)
    if kind == "anytime":
        return _anytime(path, params, seed0 + run, cached, shape)
    raise ValueError(f"unknown task kind {kind}")


def _best_known(
    path: str, params: dict[str, Any], run: int, cached: Any, shape: dict[str, int]
) -> list[dict[str, Any]]:
    from graspkit import multilevel
    from graspkit.baselines import sample_batch

    reach, seed0 = float(params["reach"]), int(params["seed"])
    method = BEST_KNOWN_METHODS[run] if run < len(BEST_KNOWN_METHODS) else "default"
    ring = 3 if method == "restarts8-ring3" else 0
    problem = cached(
        ("outcomes", path, reach, "feasible", False, ring, *shape.values()),
        lambda: make_problem(path, reach, ring=ring, **shape),
    )
    t0 = time.perf_counter()
    if method == "sample":
        level0 = problem.hierarchy.levels[0]
        b = sample_batch(level0, problem.hierarchy.center, 3, reach, int(params["samples"]),
                         np.random.default_rng(seed0 + run), evaluator=problem.objective(0).quality)  # fmt: skip
        return [{"method": "sample", "seed": seed0 + run, "reach": reach, "contacts": 3, "quality": b.quality,
                 "reachability": b.reachability, "objective": b.quality, "force_closed": int(b.quality > 1e-7),
                 "reachable": 1, "evaluations": b.evaluations, "candidates": b.size, "draws": b.draws,
                 "seconds": b.seconds, "faces": ";".join(str(int(f)) for f in b.faces)}]  # fmt: skip
    if method == "default":
        seed = seed0 + run - len(BEST_KNOWN_METHODS)
        r = _run(problem, seed)
        return [_row("default", r, reach, time.perf_counter() - t0, seed)]
    n = int(params["restarts"]) if method == "restarts" else 8
    runs = [_run(problem, seed0 + i) for i in range(n)]
    best = multilevel.ranked(runs)[0]
    return [_row(method, best, reach, time.perf_counter() - t0, best.seed)]


def _anytime(path: str, params: dict[str, Any], seed: int, cached: Any, shape: dict[str, int]) -> list[dict[str, Any]]:
    """Best feasible Q over time for graspkit's runs and for random sampling, BUDGET seconds each."""
    from graspkit import multilevel
    from graspkit.baselines import best_exact, draw_reachable

    reach = float(params["reach"])
    problem = cached(
        ("outcomes", path, reach, "feasible", False, 0, *shape.values()), lambda: make_problem(path, reach, **shape)
    )
    rows: list[dict[str, Any]] = []
    best = [0.0]

    def record(r: Any) -> None:
        if r.feasible:
            best[0] = max(best[0], r.quality)
        rows.append({"method": "graspkit", "seed": seed, "reach": reach, "quality": best[0],
                     "seconds": time.perf_counter() - t0, "evaluations": len(rows) + 1})  # fmt: skip

    def tasks(i: int) -> list[tuple[Any, int]]:
        return [(start, seed * 1000 + i) for start in multilevel.starts_for(problem, 3, seed * 1000 + i)]

    t0 = time.perf_counter()  # as `graspkit run --time-budget`: the same runner, on a warmed problem
    multilevel.run_budget(problem, tasks, BUDGET, 1, record, time.perf_counter)
    level0 = problem.hierarchy.levels[0]
    evaluator = problem.objective(0).quality
    rng = np.random.default_rng(seed)
    t0, top, drawn = time.perf_counter(), 0.0, 0
    while time.perf_counter() - t0 < BUDGET:
        chunk, _ = draw_reachable(level0, 3, reach, int(params["samples"]), rng)
        _, q, _ = best_exact(evaluator, chunk)
        drawn += len(chunk)
        top = max(top, q)
        rows.append({"method": "sampling", "seed": seed, "reach": reach, "quality": top,
                     "seconds": time.perf_counter() - t0, "evaluations": drawn})  # fmt: skip
    return rows


def best_known_table(rows: list[dict[str, str]]) -> list[dict[str, Any]]:
    """Per mesh and r: the best objective of each method, the best known, the median default run,
    and whether that median beats the best of one batch of random samples (the median batch)."""
    out = []
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["setting"]), []).append(r)
    for (mesh, setting), g in groups.items():
        best = {}
        for r in g:
            obj = float(r["objective"]) if int(r["force_closed"] or 0) and int(r["reachable"] or 0) else 0.0
            best[r["method"]] = max(best.get(r["method"], 0.0), obj)
        defaults = [
            float(r["objective"]) if int(r["force_closed"]) and int(r["reachable"]) else 0.0
            for r in g
            if r["method"] == "default"
        ]
        known = max(best.values()) if best else 0.0
        batches = [float(r["objective"]) for r in g if r["method"] == "sample"]
        batch = float(np.median(batches)) if batches else float("nan")
        median = float(np.median(defaults)) if defaults else float("nan")
        out.append({"mesh": mesh, "setting": setting, "best_known": known, "best": best, "default_median": median,
                    "default_runs": len(defaults), "ratio": median / known if known > 0 else float("nan"),
                    "sample_batch_median": batch, "beats_sampling": median > batch})  # fmt: skip
    return out


def anytime_curves(rows: list[dict[str, str]], budgets: np.ndarray) -> dict[tuple[str, str, str], np.ndarray]:
    """(mesh, setting, method) -> (seeds, budgets) best Q reached by each budget (0 before the first result)."""
    out: dict[tuple[str, str, str], list[np.ndarray]] = {}
    traj: dict[tuple[str, str, str, str], list[tuple[float, float]]] = {}
    for r in rows:
        traj.setdefault((r["mesh"], r["setting"], r["method"], r["seed"]), []).append(
            (float(r["seconds"]), float(r["quality"]))
        )
    for (mesh, setting, method, _), points in traj.items():
        points.sort()
        t = np.array([p[0] for p in points])
        q = np.array([p[1] for p in points])
        idx = np.searchsorted(t, budgets, side="right") - 1
        out.setdefault((mesh, setting, method), []).append(np.where(idx >= 0, q[np.maximum(idx, 0)], 0.0))
    return {k: np.stack(v) for k, v in out.items()}
