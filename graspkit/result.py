"""The machine-readable result (schema graspkit.result/1) and its atomic writing."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Callable
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.mesh import Mesh
from graspkit.multilevel import Run, ranked
from graspkit.quality import FORCE_CLOSURE_TOL

SCHEMA = "graspkit.result/1"

#: adds fields to a grasp's dict from its level-0 faces (e.g. fingertip clearances)
Annotate = Callable[[np.ndarray], dict[str, Any]]


def _round(x: Any) -> Any:
    return np.asarray(x, dtype=np.float64).tolist()


def grasp_dict(
    mesh: Mesh, hierarchy: Hierarchy, run: Run, reach_bound: float, annotate: Annotate | None = None
) -> dict[str, Any]:
    """One grasp on level 0: faces (input file indices), normalised and input-frame points.

    `annotate(level-0 faces)` adds fields, e.g. the fingertip clearances of graspkit.collision.
    """
    level0 = hierarchy.levels[0]
    faces = np.asarray(run.faces)
    points = level0.midpoints[faces]
    source = mesh.source_faces if mesh.source_faces is not None else np.arange(len(mesh.faces))
    return {
        "faces": source[faces].tolist(),
        "points": _round(points),
        "normals": _round(level0.normals[faces]),
        "points_input": _round(mesh.to_input(points)),
        "quality": float(run.quality),
        "reachability": float(run.reachability),
        "objective": float(run.objective),
        "force_closed": bool(run.quality > FORCE_CLOSURE_TOL),
        "reachable": bool(run.reachability <= reach_bound),
        **(annotate(faces) if annotate is not None else {}),
    }


def run_dict(
    mesh: Mesh, hierarchy: Hierarchy, run: Run, reach_bound: float, annotate: Annotate | None = None
) -> dict[str, Any]:
    return {
        "seed": run.seed,
        "start_faces": run.start,
        "feasible": bool(run.feasible),
        "repaired": bool(run.repaired),
        "grasp": grasp_dict(mesh, hierarchy, run, reach_bound, annotate),
        "evaluations": run.evaluations,
        "levels": [
            {
                "level": lv.level,
                "faces": lv.faces,
                "start_faces": lv.start_faces,
                "end_faces": lv.end_faces,
                "steps": lv.steps,
                "evaluations": lv.evaluations,
                "candidates": lv.candidates,
                "objective": lv.objective,
                "quality": lv.quality,
                "reachability": lv.reachability,
                "path": lv.path,
                "seconds": lv.seconds,
            }
            for lv in run.levels
        ],
    }


def build(
    path: str,
    mesh: Mesh,
    hierarchy: Hierarchy,
    runs: list[Run],
    params: dict[str, Any],
    timings: dict[str, float],
    collision: dict[str, Any] | None = None,
    annotate: Annotate | None = None,
) -> dict[str, Any]:
    """The whole result document, runs best first; `collision` describes the fingertip checks.

    `infeasible` is null, or the proof (graspkit.infeasibility) that no grasp on level 0's allowed
    faces is force-closed: {proof, reason, direction, margin, faces, mu, cone_edges, levels}.
    """
    order = ranked(runs, feasible_first=params.get("objective", "feasible") != "paper")
    reach = float(params["reach"])
    return {
        "schema": SCHEMA,
        "mesh": {
            "path": path,
            "faces_per_level": hierarchy.faces_per_level,
            "center_of_mass": _round(hierarchy.center),
            "normalization": {"centroid": _round(mesh.centroid), "scale": float(mesh.scale)},
            "closed": mesh.closed,
            "notes": list(mesh.notes) + list(hierarchy.notes),
        },
        "params": params,
        "grasp": grasp_dict(mesh, hierarchy, order[0], reach, annotate),
        "runs": [run_dict(mesh, hierarchy, r, reach, annotate) for r in order],
        "evaluations": int(sum(r.evaluations for r in runs)),
        "timings": timings,
        "infeasible": order[0].infeasible,
        **({} if collision is None else {"collision": collision}),
    }


def write_json(doc: dict[str, Any], target: str) -> None:
    """Write to `target` ('-' for stdout) atomically: a temporary file renamed into place."""
    text = json.dumps(doc, indent=2)
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    directory = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix=".graspkit-", suffix=".json", dir=directory)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text + "\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; results are ordinary files
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
