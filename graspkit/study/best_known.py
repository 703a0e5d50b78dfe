"""graspkit's default run (beyond Sec. V): how close the median default run comes to the best
objective known, per mesh and r in {0.133, 0.33, 0.5}.

The best known is the best of 3 batches of the best of 50,000 random reachable grasps, the best of
64 default runs, the best of 8 default runs with a fixed 3-ring, and the default runs themselves
(seeds 0..19); no fingertip model, as the sampling baseline has none.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.settings import DEFAULTS
from graspkit.study.base import Config, Experiment, Setting, Task, default_problem, default_run, fmt, outcome_row

#: the methods before the default runs: 3 sampling batches, many restarts, 8 restarts with ring 3
METHODS = ("sample", "sample", "sample", "restarts", "restarts8-ring3")


class BestKnown(Experiment):
    name = "best-known"
    reproduces = "graspkit's default run: best known (docs/results.md)"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"r={r}", "best-known", {"reach": r, "samples": cfg.samples, "levels": cfg.steps,
                                          "restarts": cfg.restarts}) for r in (0.133, 0.33, 0.5)]  # fmt: skip

    def task_count(self, params: dict[str, Any], cfg: Config) -> int:
        return len(METHODS) + cfg.runs

    def execute(self, task: Task) -> list[dict[str, Any]]:
        from graspkit import multilevel
        from graspkit.study.baselines import sample_batch

        p, run = task.params, task.run
        reach, seed0 = float(p["reach"]), int(p["seed"])
        method = METHODS[run] if run < len(METHODS) else "default"
        ring = 3 if method == "restarts8-ring3" else 0
        problem = default_problem(task.mesh, reach, ring=ring, levels=int(p["levels"]), top_faces=int(p["top_faces"]))
        t0 = time.perf_counter()
        if method == "sample":
            level0 = problem.hierarchy.levels[0]
            b = sample_batch(level0, problem.hierarchy.center, DEFAULTS.contacts, reach, int(p["samples"]),
                             np.random.default_rng(seed0 + run), evaluator=problem.objective(0).quality,
                             allowed=None if problem.allowed is None else problem.allowed[0])  # fmt: skip
            return [{"method": "sample", "seed": seed0 + run, "reach": reach, "contacts": DEFAULTS.contacts, "quality": b.quality,
                     "reachability": b.reachability, "objective": b.quality, "force_closed": int(b.quality > FORCE_CLOSURE_TOL),
                     "reachable": 1, "evaluations": b.evaluations, "candidates": b.size, "draws": b.draws,
                     "seconds": b.seconds, "faces": fmt(b.faces)}]  # fmt: skip
        if method == "default":
            seed = seed0 + run - len(METHODS)
            return [outcome_row("default", default_run(problem, seed), reach, time.perf_counter() - t0, seed)]
        n = int(p["restarts"]) if method == "restarts" else 8
        best = multilevel.ranked([default_run(problem, seed0 + i) for i in range(n)])[0]
        return [outcome_row(method, best, reach, time.perf_counter() - t0, best.seed)]

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        summary["best_known"] = best_known_table(rows)


def best_known_table(rows: list[dict[str, str]]) -> list[dict[str, Any]]:
    """Per mesh and r: the best objective of each method, the best known, the median default run,
    and whether that median beats the best of one batch of random samples (the median batch)."""
    out = []
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["setting"]), []).append(r)
    for (mesh, setting), g in groups.items():
        best: dict[str, float] = {}
        for r in g:
            obj = float(r["objective"]) if int(r["force_closed"] or 0) and int(r["reachable"] or 0) else 0.0
            best[r["method"]] = max(best.get(r["method"], 0.0), obj)
        defaults = [float(r["objective"]) if int(r["force_closed"]) and int(r["reachable"]) else 0.0
                    for r in g if r["method"] == "default"]  # fmt: skip
        known = max(best.values()) if best else 0.0
        batches = [float(r["objective"]) for r in g if r["method"] == "sample"]
        batch = float(np.median(batches)) if batches else float("nan")
        median = float(np.median(defaults)) if defaults else float("nan")
        out.append({"mesh": mesh, "setting": setting, "best_known": known, "best": best, "default_median": median,
                    "default_runs": len(defaults), "ratio": median / known if known > 0 else float("nan"),
                    "sample_batch_median": batch, "beats_sampling": median > batch})  # fmt: skip
    return out
