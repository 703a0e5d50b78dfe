"""Sec. V-C (Fig. 8): Q per object at a loose reach bound (r = 1)."""

from __future__ import annotations

from graspkit.study.base import Config, Experiment, Save, Setting, ml
from graspkit.study.plots import _axes, _box
from graspkit.study.store import _group, _num


class Complexity(Experiment):
    name = "complexity"
    reproduces = "Sec. V-C, Fig. 8"

    def settings(self, cfg: Config) -> list[Setting]:
        return [("r=1.0", "multilevel", ml(cfg.steps, 1.0, "1"))]

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        by_mesh = _group(rows, "mesh")
        fig, axes = _axes(1, 1.2 * len(meshes) + 2)
        _box(axes[0], [_num(by_mesh[(m,)], "quality") for m in meshes], meshes)
        axes[0].set(title="Fig. 8: Q per object (r = 1.0)", ylabel="Q")
        save(fig, "fig8-quality")
