"""Sec. V-E (Fig. 10): a multilevel run against the best of N random reachable grasps, same seed."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.study.base import Config, Experiment, Save, Setting, Task, fmt, ml, pairwise, paper_problem, run_row
from graspkit.study.plots import _axes
from graspkit.study.store import _group, _num


class Sampling(Experiment):
    name = "sampling"
    reproduces = "Sec. V-E, Fig. 10"

    def settings(self, cfg: Config) -> list[Setting]:
        return [("r=0.133", "sampling", {**ml(cfg.steps, 0.133, "adaptive"), "samples": cfg.samples})]

    def execute(self, task: Task) -> list[dict[str, Any]]:
        from graspkit import multilevel
        from graspkit.study.baselines import sample_batch

        p = task.params
        problem = paper_problem(p, task.mesh)
        seed = p["seed"] + task.run
        t0 = time.perf_counter()
        run = multilevel.refine_multilevel(problem, multilevel.starts_for(problem, p["contacts"], seed)[0], seed)
        rows = [run_row(p, problem, run, time.perf_counter() - t0, "multilevel")]
        level0 = problem.hierarchy.levels[0]
        b = sample_batch(level0, problem.hierarchy.center, p["contacts"], p["reach"], p["samples"],
                         np.random.default_rng(seed), evaluator=problem.objective(0).quality,
                         allowed=None if problem.allowed is None else problem.allowed[0])  # fmt: skip
        rows.append({"method": "sampling", "seed": seed, "levels": 0, "faces_level0": level0.n_faces,
                     "reach": p["reach"], "contacts": p["contacts"], "quality": b.quality,
                     "reachability": b.reachability, "objective": b.quality, "force_closed": int(b.quality > FORCE_CLOSURE_TOL),
                     "reachable": 1, "evaluations": b.evaluations, "candidates": b.size, "seconds": b.seconds,
                     "draws": b.draws, "faces": fmt(b.faces)})  # fmt: skip
        return rows

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        summary["pairwise"] = pairwise(rows, "sampling")

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        by_mesh = _group(rows, "mesh")
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = _group(by_mesh[(mesh,)], "method")
            ml_q, sm_q = _num(g.get(("multilevel",), []), "quality"), _num(g.get(("sampling",), []), "quality")
            both = np.concatenate([ml_q, sm_q]) if len(ml_q) + len(sm_q) else np.array([0.0, 1e-3])
            bins = np.linspace(0.9 * float(both.min()), 1.05 * float(both.max()) + 1e-9, 21)
            for q, method, colour, label in ((sm_q, "sampling", "tab:green", "best of batch"),
                                             (ml_q, "multilevel", "tab:blue", "multilevel")):  # fmt: skip
                seconds = np.mean(_num(g.get((method,), []), "seconds"))
                ax.hist(q, bins, color=colour, alpha=0.6, label=f"{label} ({seconds:.1f} s)")
            ax.set(title=f"{mesh} (Fig. 10, r = 0.133)", xlabel="Q", ylabel="runs")
            ax.legend(fontsize=8)
        save(fig, "fig10-sampling")
