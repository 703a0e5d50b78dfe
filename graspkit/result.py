"""The machine-readable result (schema graspkit.result/1) and its atomic writing."""

from __future__ import annotations

import copy
import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.files import atomic_write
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
    """One run of the document: seed, start, flags, its grasp and its per-level record."""
    return {
        "seed": run.seed,
        "start_faces": run.start,
        "feasible": bool(run.feasible),
        "repaired": bool(run.repaired),
        "strands": int(run.strands),
        "kicks": None
        if run.kicks is None
        else {
            "tried": run.kicks.tried,
            "improved": run.kicks.improved,
            "evaluations": run.kicks.evaluations,
        },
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
                "jumps": lv.jumps,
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
    if annotate is not None:  # the best grasp is also runs[0]'s, and restarts may meet one grasp twice
        annotate = _memo(annotate)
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


def _memo(annotate: Annotate) -> Annotate:
    """`annotate`, computed once per grasp (a fresh copy each call)."""
    seen: dict[tuple[int, ...], dict[str, Any]] = {}

    def once(faces: np.ndarray) -> dict[str, Any]:
        key = tuple(np.asarray(faces).tolist())
        if key not in seen:
            seen[key] = annotate(faces)
        return copy.deepcopy(seen[key])

    return once


def write_json(doc: dict[str, Any], target: str) -> None:
    """Write to `target` ('-' for stdout) atomically: a temporary file renamed into place."""
    text = json.dumps(doc, indent=2)
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    atomic_write(target, lambda fh: fh.write(text + "\n"))


# --------------------------------------------------------------------------- typed access


@dataclass(frozen=True)
class Grasp:
    """One grasp of a result: m contacts on the input mesh.

    `faces` index the input file's triangles; `points` (face centroids) and `normals` (inward,
    unit) are in the normalised frame, `points_input` in the input's. `extra` holds what else the
    document says about the grasp (fingertip clearances, closing details).
    """

    faces: np.ndarray  # (m,) int
    points: np.ndarray  # (m, 3)
    normals: np.ndarray  # (m, 3)
    points_input: np.ndarray  # (m, 3)
    quality: float
    reachability: float
    objective: float
    force_closed: bool
    reachable: bool
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Grasp:
        known = ("faces", "points", "normals", "points_input", "quality", "reachability", "objective",
                 "force_closed", "reachable")  # fmt: skip
        return cls(
            faces=np.asarray(d["faces"], dtype=np.int64),
            points=np.asarray(d["points"], dtype=np.float64).reshape(-1, 3),
            normals=np.asarray(d["normals"], dtype=np.float64).reshape(-1, 3),
            points_input=np.asarray(d["points_input"], dtype=np.float64).reshape(-1, 3),
            quality=float(d["quality"]),
            reachability=float(d["reachability"]),
            objective=float(d["objective"]),
            force_closed=bool(d["force_closed"]),
            reachable=bool(d["reachable"]),
            extra={k: v for k, v in d.items() if k not in known},
        )

    @property
    def feasible(self) -> bool:
        """Force-closed and within the reach bound (what a default run promises)."""
        return self.force_closed and self.reachable


@dataclass(frozen=True)
class RunRecord:
    """One run of a result: its seed and start, the grasp it returned and its per-level record."""

    seed: int
    start_faces: np.ndarray  # (m,) top-level faces
    feasible: bool
    repaired: bool
    evaluations: int
    grasp: Grasp
    levels: list[dict[str, Any]]
    strands: int = 1  # strands the run started
    kicks: dict[str, int] | None = None  # the level-0 kicks: tried, improved, evaluations (None: none made)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunRecord:
        return cls(
            seed=int(d["seed"]),
            start_faces=np.asarray(d.get("start_faces", []), dtype=np.int64),
            feasible=bool(d.get("feasible", d["grasp"]["force_closed"] and d["grasp"]["reachable"])),
            repaired=bool(d.get("repaired", False)),
            evaluations=int(d.get("evaluations", 0)),
            grasp=Grasp.from_dict(d["grasp"]),
            levels=list(d.get("levels", [])),
            strands=int(d.get("strands", 1)),
            kicks=_kicks(d.get("kicks")),
        )


class Result:
    """What `graspkit.synthesize` returns: the best grasp, every run (best first) and the
    `graspkit.result/1` document they came from.

    A result made in this process keeps its mesh and hierarchy (for `report`); one read with
    `from_json` re-loads them from the mesh file when a report needs them.
    """

    def __init__(self, doc: dict[str, Any], settings: Any = None, mesh: Mesh | None = None,
                 hierarchy: Hierarchy | None = None) -> None:  # fmt: skip
        self.doc = doc
        self.mesh, self.hierarchy = mesh, hierarchy
        self._settings = settings
        self._path: str | None = None  # the JSON file it was read from

    @property
    def grasp(self) -> Grasp:
        """The best grasp (the first run's)."""
        return Grasp.from_dict(self.doc["grasp"])

    @property
    def runs(self) -> list[RunRecord]:
        """Every run, best first (feasible first unless the paper's objective was used)."""
        return [RunRecord.from_dict(r) for r in self.doc["runs"]]

    @property
    def settings(self) -> Any:
        """The `graspkit.Settings` the result was made with (read back from ``params``)."""
        if self._settings is None:
            from graspkit.settings import Settings

            self._settings = Settings.from_result(self.doc)
        return self._settings

    @property
    def params(self) -> dict[str, Any]:
        """The document's ``params``: every parameter the result was made with."""
        return self.doc["params"]

    def to_json(self, path: str | os.PathLike | None = None) -> str:
        """The document as JSON text; with `path`, also written there atomically ('-': stdout)."""
        text = json.dumps(self.doc, indent=2)
        if path is not None:
            write_json(self.doc, os.fspath(path))
        return text

    @classmethod
    def from_json(cls, source: str | os.PathLike) -> Result:
        """A result from a JSON file written by `to_json` or `graspkit run --json` (checked)."""
        from graspkit import report

        out = cls(report.load_result(os.fspath(source)))
        out._path = os.fspath(source)
        return out

    def report(self, out: str | os.PathLike, renderer: str = "auto", width: int = 800, height: int = 600,
               log: Callable[[str], None] | None = None) -> Any:  # fmt: skip
        """Write the off-screen PNG report (views, figures, index.html) into directory `out`."""
        from graspkit import report

        out = os.fspath(out)
        report.check_out_dir(out)
        if self.hierarchy is None:
            self.mesh, self.hierarchy = report.rebuild(self.doc, self._path)
        return report.write(self.doc, self.hierarchy, out, renderer, width, height, log or (lambda msg: None))

    def __repr__(self) -> str:
        g = self.doc["grasp"]
        return (f"<graspkit.Result {self.doc['mesh']['path']}: Q {g['quality']:.4f} R {g['reachability']:.3f} "
                f"force-closed {g['force_closed']} reachable {g['reachable']}, {len(self.doc['runs'])} run(s)>")  # fmt: skip


def _kicks(value: Any) -> dict[str, int] | None:
    """A run's ``kicks`` entry (None in results without kicks or from before them)."""
    if not isinstance(value, dict):
        return None
    return {k: int(value.get(k, 0)) for k in ("tried", "improved", "evaluations")}
