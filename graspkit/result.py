"""The machine-readable result (schema graspkit.result/1): building it, writing it atomically and
reading it back validated (`read_document`)."""

from __future__ import annotations

import copy
import functools
import json
import math
import os
import re
import stat
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

from graspkit.errors import GraspkitError, MeshNotFound
from graspkit.files import atomic_write, check_output, resolve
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


def write_json(doc: dict[str, Any], target: str, inputs: tuple[str | None, ...] = ()) -> None:
    """Write to `target` ('-' for stdout) atomically: a temporary file renamed into place.

    By `files.check_output`'s rules: only a new file, an empty one or a graspkit JSON document is
    replaced, never an input, and a link is followed to such a file (the link is kept).
    """
    text = json.dumps(doc, indent=2)
    if target == "-":
        if sys.stdout is None or getattr(sys.stdout, "closed", False):
            raise GraspkitError("path", "standard output is closed; give a file name instead of '-'")
        sys.stdout.write(text + "\n")
        return
    check_output(target, inputs)
    atomic_write(resolve(target), lambda fh: fh.write(text + "\n"))


# --------------------------------------------------------------------------- reading back

#: the largest result file read (bytes): a million-run document is far below it
MAX_BYTES = 256 * 1024 * 1024
#: the deepest nesting of arrays and objects read (graspkit writes 6 levels)
MAX_DEPTH = 32
#: the most digits an integer may have (graspkit's are counts and indices)
MAX_DIGITS = 19
#: tolerance on a normal's length
_UNIT_TOL = 1e-3


class _Refused(ValueError):
    """A number the reader refuses while parsing (too many digits, out of range)."""


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_DIGITS:
        raise _Refused(f"an integer with {len(text.lstrip('-'))} digits (at most {MAX_DIGITS})")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _Refused(f"the number {text[:30]} is out of range of a double")
    return value


def _constant(name: str) -> float:
    raise _Refused(f"{name} is not a number JSON allows")


@functools.lru_cache(maxsize=1)
def schema() -> dict[str, Any]:
    """The `graspkit.result/1` JSON Schema (shipped in graspkit/schema/result-1.json)."""
    text = resources.files("graspkit").joinpath("schema", "result-1.json").read_text(encoding="utf-8")
    return json.loads(text)


@functools.lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    return jsonschema.Draft202012Validator(schema())


def _where(path: Iterator[Any] | Any) -> str:
    """A JSON path as ``runs[0].grasp.faces`` (``(document)`` for the top)."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(document)"


def _depth(raw: bytes) -> int:
    """The deepest nesting of arrays/objects in JSON text `raw` (strings skipped), without recursion."""
    import numpy as np

    text = re.sub(rb'"(?:[^"\\]|\\.)*"', b'""', raw)
    arr = np.frombuffer(text, dtype=np.uint8)
    step = np.isin(arr, (ord("["), ord("{"))).astype(np.int64) - np.isin(arr, (ord("]"), ord("}")))
    return int(np.cumsum(step).max()) if len(step) else 0


def parse_document(raw: bytes, where: str = "result") -> dict[str, Any]:
    """JSON text `raw` parsed safely (depth, integer and float limits, no NaN/Infinity) and checked
    against the `graspkit.result/1` schema and `check_document`; GraspkitError naming `where`, the
    field and the reason otherwise."""
    if len(raw) > MAX_BYTES:
        raise GraspkitError(where, f"is {len(raw)} bytes; a result is at most {MAX_BYTES}")
    depth = _depth(raw)
    if depth > MAX_DEPTH:
        raise GraspkitError(where, f"nests {depth} levels of arrays/objects; a result has at most {MAX_DEPTH}")
    try:
        doc = json.loads(raw.decode("utf-8"), parse_int=_int, parse_float=_float, parse_constant=_constant)
    except UnicodeDecodeError as exc:
        raise GraspkitError(where, f"is not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise GraspkitError(where, f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except _Refused as exc:
        raise GraspkitError(where, f"not a graspkit result: {exc}") from None
    except RecursionError:
        raise GraspkitError(where, "nests arrays/objects too deeply") from None
    except ValueError as exc:  # e.g. Python's limit on integer string conversion
        raise GraspkitError(where, f"not a graspkit result: {exc}") from None
    return validate(doc, where)


def read_document(path: str | os.PathLike) -> dict[str, Any]:
    """The `graspkit.result/1` document in the file at `path`, validated: the one reader behind
    `Result.from_json`, `graspkit view`, `graspkit report` and batch's resume.

    Only a regular file of at most `MAX_BYTES` is read (never a FIFO or a device); then
    `parse_document`. Any problem is one GraspkitError naming the file, the field and the reason.
    """
    where = os.fspath(path)
    try:
        st = os.stat(where)
    except FileNotFoundError:
        raise MeshNotFound(where, "no such file") from None
    except OSError as exc:
        raise GraspkitError(where, f"cannot be read ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise GraspkitError(where, "is a directory, not a result JSON file")
    if not stat.S_ISREG(st.st_mode):
        raise GraspkitError(where, "is not a regular file (a FIFO, socket or device); not read")
    if st.st_size > MAX_BYTES:
        raise GraspkitError(where, f"is {st.st_size} bytes; a result is at most {MAX_BYTES}")
    try:
        with open(where, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise GraspkitError(where, f"cannot be read ({exc.strerror})") from None
    return parse_document(raw, where)


def validate(doc: Any, where: str = "result") -> dict[str, Any]:
    """`doc` if it is a valid `graspkit.result/1` document (schema, then `check_document`)."""
    if not isinstance(doc, dict) or not str(doc.get("schema", "")).startswith("graspkit.result/"):
        raise GraspkitError(where, "not a graspkit result (no 'schema': 'graspkit.result/...')")
    if doc["schema"] != SCHEMA:
        raise GraspkitError(where, f"schema {doc['schema']!r} is not one this graspkit reads ({SCHEMA})")
    import jsonschema

    error = jsonschema.exceptions.best_match(_validator().iter_errors(doc))
    if error is not None:
        raise GraspkitError(where, f"{_where(error.absolute_path)}: {_message(error)}")
    problem = check_document(doc)
    if problem is not None:
        raise GraspkitError(where, problem)
    return doc


def _message(error: Any) -> str:
    """A jsonschema error's reason, shortened (its instance can be a whole run)."""
    text = str(error.message)
    return text if len(text) <= 160 else text[:157] + "..."


def _finite(value: Any, path: str) -> str | None:
    """The first number in `value` (nested lists) that is not finite, as ``path: reason``."""
    stack = [(value, path)]
    while stack:
        v, p = stack.pop()
        if isinstance(v, list):
            stack.extend((x, f"{p}[{i}]") for i, x in enumerate(v))
        elif isinstance(v, float) and not math.isfinite(v):
            return f"{p}: {v} is not a finite number"
    return None


def _check_grasp(g: dict[str, Any], m: int, where: str) -> str | None:
    for key in ("faces", "points", "normals", "points_input"):
        if len(g[key]) != m:
            return f"{where}.{key}: {len(g[key])} entries for {m} contacts (params.contacts)"
    for key in ("points", "normals", "points_input", "quality", "reachability", "objective"):
        bad = _finite(g[key], f"{where}.{key}")
        if bad:
            return bad
    for i, n in enumerate(g["normals"]):
        length = math.sqrt(sum(x * x for x in n))
        if abs(length - 1.0) > _UNIT_TOL:
            return f"{where}.normals[{i}]: length {length:.4g}, not a unit normal"
    return None


def check_document(doc: dict[str, Any]) -> str | None:
    """What the schema cannot say, as ``field: reason`` (None: fine): arrays sized by
    ``params.contacts``, finite numbers where graspkit needs them, level numbers the mesh has."""
    params, mesh = doc["params"], doc["mesh"]
    m = params["contacts"]
    for key in ("mu", "reach", "alpha", "time_budget"):
        bad = _finite(params.get(key), f"params.{key}")
        if bad:
            return bad
    for key in ("center_of_mass",):
        bad = _finite(mesh.get(key), f"mesh.{key}")
        if bad:
            return bad
    norm = mesh.get("normalization") or {}
    for key in ("centroid", "scale"):
        bad = _finite(norm.get(key), f"mesh.normalization.{key}")
        if bad:
            return bad
    problem = _check_grasp(doc["grasp"], m, "grasp")
    if problem:
        return problem
    levels = len(mesh["faces_per_level"])
    for i, run in enumerate(doc["runs"]):
        problem = _check_grasp(run["grasp"], m, f"runs[{i}].grasp")
        if problem:
            return problem
        start = run.get("start_faces", [])
        if start and len(start) != m:
            return f"runs[{i}].start_faces: {len(start)} entries for {m} contacts (params.contacts)"
        for j, lv in enumerate(run["levels"]):
            at = f"runs[{i}].levels[{j}]"
            if lv["level"] >= levels:
                return f"{at}.level: {lv['level']}, but mesh.faces_per_level has {levels} level(s)"
            if lv["faces"] != mesh["faces_per_level"][lv["level"]]:
                return f"{at}.faces: {lv['faces']}, but level {lv['level']} has {mesh['faces_per_level'][lv['level']]}"
            n = lv["faces"]
            for key in ("start_faces", "end_faces"):
                faces = lv.get(key) or []
                if faces and len(faces) != m:
                    return f"{at}.{key}: {len(faces)} entries for {m} contacts"
                if any(f >= n for f in faces):
                    return f"{at}.{key}: a face index >= the level's {n} faces"
            for k, step in enumerate(lv["path"]):
                if len(step) != m or any(f >= n for f in step):
                    return f"{at}.path[{k}]: not {m} face indices below the level's {n} faces"
            for key in ("objective", "quality", "reachability", "seconds"):
                bad = _finite(lv.get(key), f"{at}.{key}")
                if bad:
                    return bad
    return None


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


def no_grasp_reason(doc: dict[str, Any]) -> str | None:
    """Why a result document holds no usable grasp, or None when its best grasp is force-closed and
    reachable: no force-closed grasp (with the proof's reason when one exists: a flat patch, an open
    cap), or none within the reach bound."""
    g = doc["grasp"]
    if not g["force_closed"]:
        infeasible = doc.get("infeasible")
        if isinstance(infeasible, dict) and isinstance(infeasible.get("reason"), str):
            return str(infeasible["reason"])
        return "no force-closed grasp found"
    if not g["reachable"]:
        return f"no reachable force-closed grasp found (best R {float(g['reachability']):.3g})"
    return None


class Result:
    """What `graspkit.synthesize` returns: the best grasp, every run (best first) and the
    `graspkit.result/1` document they came from.

    `found` says whether the best grasp is one a hand can use (force-closed and reachable);
    `no_grasp` says why not.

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
    def found(self) -> bool:
        """Whether the best grasp is force-closed and reachable."""
        return no_grasp_reason(self.doc) is None

    @property
    def no_grasp(self) -> str | None:
        """Why the result holds no usable grasp (see `no_grasp_reason`), or None when it does."""
        return no_grasp_reason(self.doc)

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
        """The document as JSON text; with `path`, also written there atomically ('-': stdout),
        by `write_json`'s rules (never over the mesh or a file graspkit did not write)."""
        text = json.dumps(self.doc, indent=2)
        if path is not None:
            write_json(self.doc, os.fspath(path), (self.doc.get("mesh", {}).get("path"),))
        return text

    @classmethod
    def from_json(cls, source: str | os.PathLike) -> Result:
        """A result from a JSON file written by `to_json` or `graspkit run --json`, validated
        (`read_document`: GraspkitError naming the file, the field and the reason)."""
        out = cls(read_document(source))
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
