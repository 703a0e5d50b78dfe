"""Sec. V-F (Fig. 11): from the same k-means starts, closing fingertips onto the object against
refining the start by the multilevel search."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.settings import DEFAULTS
from graspkit.study.base import (
    Config,
    Experiment,
    Save,
    Setting,
    Task,
    cached,
    fmt,
    ml,
    pairwise,
    paper_problem,
    run_row,
)
from graspkit.study.plots import _axes, _box
from graspkit.study.store import _group, _num


class Heuristic(Experiment):
    name = "heuristic"
    reproduces = "Sec. V-F, Fig. 11"

    def settings(self, cfg: Config) -> list[Setting]:
        return [("kmeans", "heuristic", ml(cfg.steps, 0.33, "adaptive", init="kmeans"))]

    def task_count(self, params: dict[str, Any], cfg: Config) -> int:
        return cfg.runs * math.comb(6, params["contacts"])  # 20 kmeans starts per seed for m = 3

    def execute(self, task: Task) -> list[dict[str, Any]]:
        from graspkit import multilevel
        from graspkit.study.baselines import Closer

        p = task.params
        problem = paper_problem(p, task.mesh)
        per_seed = math.comb(6, p["contacts"])
        seed = p["seed"] + task.run // per_seed
        starts = cached(("starts", task.mesh, p["levels"], p["top_faces"], seed),
                        lambda: multilevel.starts_for(problem, p["contacts"], seed))  # fmt: skip
        start = starts[task.run % per_seed]
        h = problem.hierarchy
        top = h.levels[-1]
        t0 = time.perf_counter()
        closer = cached(("closer", task.mesh), lambda: Closer(h.levels[0], h.center))
        c = closer.close(top.midpoints[start], top.normals[start], "normal", p["reach"], DEFAULTS.alpha, start)
        rows = [{"method": "closing", "seed": seed, "start": fmt(start), "reach": p["reach"],
                 "contacts": p["contacts"], "quality": c.quality, "reachability": c.reachability,
                 "objective": c.objective, "force_closed": int(c.quality > FORCE_CLOSURE_TOL),
                 "reachable": int(c.reachability <= p["reach"]), "evaluations": 1, "candidates": 1,
                 "seconds": time.perf_counter() - t0, "faces": fmt(c.faces)}]  # fmt: skip
        t0 = time.perf_counter()
        run = multilevel.refine_multilevel(problem, start, seed)
        rows.append(run_row(p, problem, run, time.perf_counter() - t0, "multilevel"))
        return rows

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        summary["pairwise"] = pairwise(rows, "closing")

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        by_mesh = _group(rows, "mesh")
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
