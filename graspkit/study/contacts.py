"""Sec. V-G (Fig. 13): the number of contacts m against Q."""

from __future__ import annotations

from graspkit.study.base import Config, Experiment, Save, Setting, ml
from graspkit.study.plots import by_setting_boxes


class Contacts(Experiment):
    name = "contacts"
    reproduces = "Sec. V-G, Fig. 13"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"m={m}", "multilevel", ml(cfg.steps, 0.33, "adaptive", m)) for m in (cfg.contacts or [3, 4, 5])]

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        save(by_setting_boxes(rows, meshes, ["quality"], "contacts m", "Fig. 13", per_mesh_row=False), "fig13-contacts")
