"""Sec. V-D (Fig. 9): ring order eta (and the adaptive scheme) against Q and the work it costs."""

from __future__ import annotations

from graspkit.study.base import Config, Experiment, Save, Setting, ml
from graspkit.study.plots import by_setting_boxes


class Neighborhood(Experiment):
    name = "neighborhood"
    reproduces = "Sec. V-D, Fig. 9"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"eta={nb}", "multilevel", ml(cfg.steps, 0.133, nb)) for nb in ("1", "adaptive", "2", "3", "4")]

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        fig = by_setting_boxes(
            rows, meshes, ["quality", "evaluations", "candidates"], "eta", "Fig. 9", per_mesh_row=True
        )
        save(fig, "fig9-eta")
