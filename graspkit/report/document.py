"""A report's inputs and outputs: the checked result document, its rebuilt hierarchy, what was written."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit import render as rd
from graspkit.errors import GraspkitError
from graspkit.hierarchy import Hierarchy


@dataclass
class Report:
    """What a report wrote and how: files (relative names), renderer used, why 3D is missing."""

    directory: str
    files: list[str] = field(default_factory=list)
    renderer: str | None = None
    missing: str | None = None
    cameras: dict[str, rd.Camera] = field(default_factory=dict)
    contacts: dict[str, np.ndarray] = field(default_factory=dict)  # image -> (m, 3) contact points shown
    visible: dict[str, np.ndarray] = field(default_factory=dict)  # image -> (m,) bool: contact unoccluded


def load_result(path: str) -> dict[str, Any]:
    """Read and validate a graspkit result JSON (`graspkit.result.read_document`)."""
    from graspkit.result import read_document

    return read_document(path)


def rebuild(doc: dict[str, Any], result_path: str | None = None) -> tuple[Any, Hierarchy]:
    """Re-load the result's mesh and its hierarchy (cached) with the result's parameters."""
    from graspkit.cache import load_hierarchy

    where = result_path or "result"
    mesh_path = doc["mesh"]["path"]
    candidates = [mesh_path]
    if result_path and not os.path.isabs(mesh_path):
        candidates.append(os.path.join(os.path.dirname(os.path.abspath(result_path)), mesh_path))
    found = next((c for c in candidates if os.path.isfile(c)), None)
    if found is None:
        raise GraspkitError(where, f"its mesh {mesh_path} does not exist (the report re-loads the mesh)")
    top = doc["params"].get("top_faces")
    if top is None:
        raise GraspkitError(where, "has no params.top_faces (a sampled result): its hierarchy cannot be re-built")
    try:
        model, hierarchy, _ = load_hierarchy(found, int(doc["params"]["levels"]), int(top))
    except GraspkitError as exc:
        raise GraspkitError(where, f"its mesh {exc}") from None
    want = doc["mesh"].get("faces_per_level")
    if want is not None and list(want) != hierarchy.faces_per_level:
        raise GraspkitError(
            where, f"mesh {mesh_path} now gives {hierarchy.faces_per_level} faces per level, the result has {want}"
        )
    for run in doc["runs"]:
        for lv in run["levels"]:
            n = hierarchy.levels[lv["level"]].n_faces if lv["level"] < len(hierarchy.levels) else 0
            if not n or any(not 0 <= f < n for g in lv["path"] for f in g):
                raise GraspkitError(where, f"level {lv['level']} path refers to faces that mesh {mesh_path} lacks")
    return model, hierarchy


def final_faces(run: dict[str, Any], hierarchy: Hierarchy | None = None) -> np.ndarray:
    """The run's level-0 grasp as level-0 face indices (the result's `grasp.faces` are input indices).

    A run without level records (the best grasp a certify's branch and bound met, not a search's)
    is found by its contacts: each `grasp.points` and `grasp.normals` pair is a level-0 face's
    midpoint and normal, exactly (this needs `hierarchy`)."""
    if run["levels"]:
        last = min(run["levels"], key=lambda lv: lv["level"])
        return np.asarray(last["end_faces"], dtype=np.int64)
    if hierarchy is None:
        raise GraspkitError("result", "a run without level records needs the hierarchy to find its faces")
    level = hierarchy.levels[0]
    g = run["grasp"]
    want = np.hstack([np.asarray(g["points"], float), np.asarray(g["normals"], float)])
    have = np.hstack([level.midpoints, level.normals])
    dist = np.abs(want[:, None, :] - have[None, :, :]).max(axis=2)
    faces = dist.argmin(axis=1)
    if dist[np.arange(len(faces)), faces].max() > 1e-9:
        raise GraspkitError("result", "a run's grasp (no level records) is not on the mesh's level-0 faces")
    return faces.astype(np.int64)


def searched_run(doc: dict[str, Any]) -> dict[str, Any] | None:
    """The best run with a search path (level records): the first, unless a certify's branch and
    bound met a better grasp than the search (that run has no path); None if no run has one."""
    return next((r for r in doc["runs"] if r["levels"]), None)
