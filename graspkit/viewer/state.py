"""The viewer's model, without any GUI code: what `graspkit view` shows for a state, and why.

- A `Session` is one mesh with its hierarchy and the search wiring of `graspkit run` (strategies,
  fingertip feasibility, `multilevel.Problem`), built from a result's parameters or from the
  panel's `Settings`. It evaluates grasps with the search's own code (the quality strategy, i.e.
  `l1_quality` for `l1`, the reachability model, Eq. 2, the fingertip masks and filter), climbs,
  searches and writes `graspkit.result/1` documents.
- A `Viewer` is what is on screen: which run (best first), which level, which step of the search
  path, the grasp the user edited by moving a contact or climbing, and the selected contact.

Everything here runs without a window, so the tests drive it directly; `window.py` only maps a
`Viewer` to widgets, and `scene.py` maps it to geometry.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.hierarchy import Hierarchy
from graspkit.mesh import Mesh
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.settings import Settings

#: file suffixes read as a saved result rather than a mesh
RESULT_SUFFIXES = (".json",)


@dataclass(frozen=True)
class Status:
    """A grasp on one level as the search scores it: Q, R, theta (Eq. 2) and the flags."""

    level: int
    faces: tuple[int, ...]
    quality: float
    reachability: float
    objective: float
    force_closed: bool
    reachable: bool
    collision_free: bool | None  # None: the fingertip check is off


class Step(NamedTuple):
    """One grasp of a run's search path: the level and the index into that level's `path`."""

    level: int
    index: int


# --------------------------------------------------------------------------- session


class Session:
    """A mesh, its hierarchy and the search wiring; optionally the result it came from."""

    def __init__(
        self,
        path: str,
        model: Mesh,
        hierarchy: Hierarchy,
        settings: Settings,
        levels: int,
        top_faces: int,
        doc: dict[str, Any] | None = None,
        loading: dict[str, Any] | None = None,
    ) -> None:
        self.path, self.model, self.hierarchy = path, model, hierarchy
        self.levels, self.top_faces = levels, top_faces
        self.doc = doc
        self.loading = dict(loading or {"load_s": 0.0, "hierarchy_s": 0.0, "cache": "off"})
        self._settings = settings
        self.version = 0  # bumped whenever the settings change (keys cached evaluations)
        self._strategies: tuple[Any, dict[str, dict[str, Any]]] | None = None
        self._feasibility: dict[tuple[float | None, float, int], Any] = {}
        self._fcl = threading.Lock()  # fcl objects are shared between the window and a background job

    # ---- opening

    @classmethod
    def open(
        cls,
        path: str,
        settings: Settings | None = None,
        levels: int | None = None,
        top_faces: int | None = None,
        overrides: dict[str, Any] | None = None,
    ) -> Session:
        """A result JSON (by suffix) or a mesh file; GraspkitError naming the file if unusable.

        `overrides` replaces settings fields (the command line's options) after they are read.
        """
        if path.lower().endswith(RESULT_SUFFIXES):
            return cls.open_result(path, overrides)
        from graspkit.cache import load_hierarchy

        levels = 4 if levels is None else levels
        top_faces = 100 if top_faces is None else top_faces
        model, hierarchy, loading = load_hierarchy(path, levels, top_faces)
        base = settings or Settings()
        return cls(path, model, hierarchy, replace(base, **(overrides or {})), levels, top_faces, None, loading)

    @classmethod
    def open_result(cls, path: str, overrides: dict[str, Any] | None = None) -> Session:
        """A saved `graspkit.result/1`: its mesh and hierarchy are re-loaded as `graspkit report` does."""
        from graspkit import report

        t0 = time.perf_counter()
        doc = report.load_result(path)
        model, hierarchy = report.rebuild(doc, path)
        settings = replace(Settings.from_result(doc), **(overrides or {}))
        mesh_path = doc["mesh"]["path"]
        if not os.path.isfile(mesh_path):
            mesh_path = os.path.join(os.path.dirname(os.path.abspath(path)), mesh_path)
        loading = {"load_s": time.perf_counter() - t0, "hierarchy_s": 0.0, "cache": "result"}
        params = doc["params"]
        session = cls(mesh_path, model, hierarchy, settings, int(params["levels"]), int(params["top_faces"]), doc)
        session.loading = loading
        return session

    # ---- settings and strategies

    @property
    def settings(self) -> Settings:
        return self._settings

    @settings.setter
    def settings(self, value: Settings) -> None:
        if value != self._settings:
            self._settings = value
            self._strategies = None
            self.version += 1

    @property
    def top(self) -> int:
        return len(self.hierarchy.levels) - 1

    def build_strategies(self) -> tuple[Any, dict[str, dict[str, Any]]]:
        """Fresh `multilevel.Strategies` and the options used, wired by the facade as for `graspkit run`."""
        from graspkit import api

        return api.strategies(self.settings)

    def strategies(self) -> Any:
        """The strategies for evaluating shown grasps (cached until the settings change)."""
        if self._strategies is None:
            self._strategies = self.build_strategies()
        return self._strategies[0]

    def feasibility(self) -> Any:
        """The fingertip masks and filter of the current settings (None when the check is off)."""
        s = self.settings
        if not s.fingertip:
            return None
        key = (s.finger_radius, s.finger_length, s.contacts)
        if key not in self._feasibility:
            from graspkit import api

            self._feasibility[key] = api.fingertip_masks(self.path, self.model, self.hierarchy, s)
        return self._feasibility[key]

    def problem(self) -> Any:
        """A fresh `multilevel.Problem` (own evaluators and look-up tables) for one job."""
        from graspkit import api

        strategies, _ = self.build_strategies()
        return api.problem(self.hierarchy, strategies, self.feasibility())

    # ---- evaluating, climbing, searching

    def evaluate(self, level: int, faces: np.ndarray) -> Status:
        """Score a grasp of `level` faces exactly as the search does.

        Q is the quality strategy on the faces' midpoints and inward normals (for `l1` that is
        `l1_quality(points, normals, center, mu, edges)`), R the reachability model, theta Eq. (2).
        With the fingertip check on, a level-0 grasp is collision-free when every fingertip has
        positive fcl clearance and no two overlap (`collision.grasp_report`, as in the result); a
        coarse grasp when its faces are allowed and the fingertip filter passes, as in the search.
        """
        from graspkit.reachability import objective

        faces = np.asarray(faces, dtype=np.int64)
        lv = self.hierarchy.levels[level]
        strategies = self.strategies()
        points, normals = lv.midpoints[faces][None], lv.normals[faces][None]
        q = float(np.asarray(strategies.quality(points, normals, self.hierarchy.center), dtype=np.float64)[0])
        r = float(np.asarray(strategies.reachability(points), dtype=np.float64)[0])
        theta = float(objective(q, r, strategies.reach, strategies.alpha))
        return Status(
            level=level,
            faces=tuple(faces.tolist()),
            quality=q,
            reachability=r,
            objective=theta,
            force_closed=q > FORCE_CLOSURE_TOL,
            reachable=r <= strategies.reach,
            collision_free=self.collision_free(level, faces),
        )

    def collision_free(self, level: int, faces: np.ndarray) -> bool | None:
        """The fingertip verdict of a grasp (None when the check is off); see `evaluate`."""
        feas = self.feasibility()
        if feas is None:
            return None
        faces = np.asarray(faces, dtype=np.int64)
        if level == 0:
            from graspkit.collision import grasp_report

            with self._fcl:
                return bool(grasp_report(feas, self.hierarchy, faces, self.model.scale)["collision_free"])
        return bool(feas.allowed[level][faces].all() and feas.grasp_filter(level, faces[None])[0])

    def climb(self, level: int, faces: np.ndarray) -> Any:
        """Alg. 2 from `faces` on `level`: `search.hill_climb` on the level's objective with the
        strategies' neighbourhood, exactly the refinement step of a run."""
        from graspkit.search import hill_climb

        problem = self.problem()
        return hill_climb(problem.objective(level), problem.strategies.neighborhood, np.asarray(faces, dtype=np.int64))

    def search(self, progress: Callable[[int, int, Any], None] | None = None) -> dict[str, Any]:
        """`graspkit run` with the panel's settings, in this thread: the result document, runs best first.

        `progress(done, total, run)` is called after each run.
        """
        from graspkit import multilevel

        s = self.settings
        t0 = time.perf_counter()
        from graspkit.api import check_work

        check_work(self.path, self.hierarchy, s.contacts, s.neighborhood)
        problem = self.problem()
        tasks = [
            (start, s.seed + i)
            for i in range(s.restarts)
            for start in multilevel.starts_for(problem, s.contacts, s.seed + i)
        ]
        done: list[Any] = []

        def step(run: Any) -> None:
            done.append(run)
            if progress is not None:
                progress(len(done), len(tasks), run)

        runs = multilevel.run_all(problem, tasks, 1, step)
        timings = {
            "load_s": float(self.loading.get("load_s", 0.0)),
            "hierarchy_s": float(self.loading.get("hierarchy_s", 0.0)),
            "search_s": time.perf_counter() - t0,
        }
        return self.document(runs, timings, restarts=s.restarts)

    def params(self, **extra: Any) -> dict[str, Any]:
        """The `params` of a result made with the current settings (the keys `graspkit run` writes)."""
        _, used = self._strategies if self._strategies is not None else self.build_strategies()
        shape = {"levels": self.levels, "top_faces": self.top_faces, "time_budget": None}
        return self.settings.params(used, **{**shape, **extra})

    def document(self, runs: list[Any], timings: dict[str, Any], **params: Any) -> dict[str, Any]:
        """`result.build` for `runs` with the current settings and fingertip model."""
        from graspkit import result
        from graspkit.api import collision_info

        feas = self.feasibility()
        timings = dict(timings)
        timings["hierarchy_cache"] = self.loading.get("cache", "off")
        if feas is not None:
            timings["collision_s"] = float(sum(feas.seconds))
        extra = collision_info(feas, self.hierarchy, self.model)
        if "annotate" in extra:
            inner = extra["annotate"]

            def annotate(faces: np.ndarray) -> dict[str, Any]:
                with self._fcl:
                    return inner(faces)

            extra["annotate"] = annotate
        return result.build(self.path, self.model, self.hierarchy, runs, self.params(**params), timings, **extra)


# --------------------------------------------------------------------------- what is shown


def path_steps(run: dict[str, Any]) -> list[Step]:
    """The run's search path as one sequence, coarsest level first: every grasp of every level's `path`."""
    out = []
    for rec in sorted(run["levels"], key=lambda r: -int(r["level"])):
        out += [Step(int(rec["level"]), k) for k in range(len(rec["path"]))]
    return out


def level_record(run: dict[str, Any], level: int) -> dict[str, Any] | None:
    """The run's record of `level` (None if the run did not visit it)."""
    return next((r for r in run["levels"] if int(r["level"]) == level), None)


def faces_on_level(run: dict[str, Any], level: int) -> np.ndarray | None:
    """The run's grasp on `level`: that level's `end_faces`, which index that level's faces."""
    rec = level_record(run, level)
    return None if rec is None else np.asarray(rec["end_faces"], dtype=np.int64)


class Viewer:
    """What is on screen: run, level, path step, the edited grasp and the selected contact.

    The shown grasp is the edited one when the user moved a contact or climbed, else the grasp
    of the current path step. Changing run, level or step drops the edit.
    """

    def __init__(self, session: Session) -> None:
        self.session = session
        self.runs: list[dict[str, Any]] = list(session.doc["runs"]) if session.doc else []
        self.run_index = 0
        self.level = 0
        self.step: int | None = None
        self.edit: np.ndarray | None = None
        self.edit_path: list[list[int]] = []
        self.selected = 0
        self.message = ""
        self._status: dict[tuple[Any, ...], Status] = {}
        self.set_run(0)

    # ---- selection

    @property
    def run(self) -> dict[str, Any] | None:
        return self.runs[self.run_index] if self.runs else None

    @property
    def steps(self) -> list[Step]:
        return path_steps(self.run) if self.run else []

    def load_document(self, doc: dict[str, Any]) -> None:
        """Show a search's result: its runs (best first), the best run's final grasp."""
        self.session.doc = doc
        self.runs = list(doc["runs"])
        self.run_index = 0
        self.set_level(0)

    def set_run(self, index: int) -> None:
        """Switch run, keeping the shown level."""
        if self.runs:
            self.run_index = int(np.clip(index, 0, len(self.runs) - 1))
        self.set_level(self.level)

    def set_level(self, level: int) -> None:
        """Show `level` and the run's grasp on it (the last step of that level's path)."""
        self.level = int(np.clip(level, 0, self.session.top))
        self._drop_edit()
        steps = self.steps
        on_level = [i for i, s in enumerate(steps) if s.level == self.level]
        self.step = on_level[-1] if on_level else None

    def set_step(self, index: int) -> None:
        """Go to step `index` of the search path (clamped); the level follows the step."""
        steps = self.steps
        if not steps:
            return
        self.step = int(np.clip(index, 0, len(steps) - 1))
        self.level = steps[self.step].level
        self._drop_edit()

    def next_step(self) -> bool:
        """One step along the search path; False at its end."""
        if self.step is None or self.step >= len(self.steps) - 1:
            if self.step is None and self.steps:
                self.set_step(0)
                return True
            return False
        self.set_step(self.step + 1)
        return True

    def prev_step(self) -> bool:
        """One step back along the search path; False at its start."""
        if self.step is None or self.step <= 0:
            return False
        self.set_step(self.step - 1)
        return True

    def select_contact(self, index: int) -> None:
        m = len(self.faces) if self.faces is not None else self.session.settings.contacts
        self.selected = int(np.clip(index, 0, max(0, m - 1)))

    # ---- the shown grasp

    @property
    def path_faces(self) -> np.ndarray | None:
        """The grasp of the current path step (before any edit)."""
        if self.step is None or not self.run:
            return None
        s = self.steps[self.step]
        rec = level_record(self.run, s.level)
        return np.asarray(rec["path"][s.index], dtype=np.int64)

    @property
    def faces(self) -> np.ndarray | None:
        """The shown grasp as faces of the shown level (None: the run has no grasp there)."""
        return self.edit if self.edit is not None else self.path_faces

    @property
    def edited(self) -> bool:
        return self.edit is not None

    def status(self) -> Status | None:
        """The shown grasp's Q, R, theta and flags under the current settings."""
        faces = self.faces
        if faces is None:
            return None
        key = (self.level, tuple(faces.tolist()), self.session.version)
        if key not in self._status:
            if len(self._status) > 256:
                self._status.clear()
            self._status[key] = self.session.evaluate(self.level, faces)
        return self._status[key]

    def move_contact(self, face: int, contact: int | None = None) -> bool:
        """Move contact `contact` (default: the selected one) to `face` of the shown level.

        Refused (False, with a message) when there is no grasp, the face does not exist or another
        contact already holds it. The new Q, R and flags are `status()`.
        """
        faces = self.faces
        if faces is None:
            self.message = f"no grasp on level {self.level} to edit"
            return False
        i = self.selected if contact is None else int(contact)
        n = self.session.hierarchy.levels[self.level].n_faces
        if not 0 <= face < n:
            self.message = f"face {face} is not a face of level {self.level} ({n} faces)"
            return False
        others = [j for j, f in enumerate(faces.tolist()) if f == face and j != i]
        if others:
            self.message = f"face {face} already holds contact c{others[0] + 1}"
            return False
        if not self.edited:
            self.edit_path = [faces.tolist()]
        new = faces.copy()
        new[i] = face
        self.edit = new
        self.edit_path.append(new.tolist())
        self.selected = i
        self.message = f"moved c{i + 1} to face {face} of level {self.level}"
        return True

    def apply_climb(self, climb: Any, level: int, start: np.ndarray) -> None:
        """Show the grasp a 'climb from here' reached (if the view still shows where it started)."""
        if level != self.level or self.faces is None or not np.array_equal(self.faces, start):
            self.message = "climb finished, but the view has moved on: result dropped"
            return
        if not self.edited:
            self.edit_path = [np.asarray(start).tolist()]
        before = self.status()
        self.edit = np.asarray(climb.faces, dtype=np.int64)
        self.edit_path += [list(g) for g in climb.path[1:]]
        after = self.status()
        assert before is not None and after is not None
        self.message = f"climb: {climb.steps} step(s), theta {before.objective:.4f} -> {after.objective:.4f}"

    def _drop_edit(self) -> None:
        self.edit = None
        self.edit_path = []

    def trail(self) -> list[list[int]]:
        """The grasps of the shown level's path up to the shown one (with the edits after it)."""
        if self.step is None or not self.run:
            return self.edit_path
        s = self.steps[self.step]
        rec = level_record(self.run, s.level)
        out = [list(g) for g in rec["path"][: s.index + 1]]
        return out + self.edit_path[1:]

    # ---- saving

    def shown_document(self) -> dict[str, Any]:
        """The shown grasp as a `graspkit.result/1` document with one run.

        The run keeps the original records of the coarser levels; the shown level's record ends at
        the shown grasp (its path: the path up to the step, then the edits); a grasp on a coarse
        level is carried down to level 0 by the search's Eq. (5) matching, without climbing.
        """
        from graspkit.multilevel import LevelRecord, Run

        faces = self.faces
        if faces is None:
            raise GraspkitError("save JSON", f"no grasp on level {self.level} to save")
        run = self.run or {"seed": self.session.settings.seed, "start_faces": faces.tolist(), "levels": []}
        records = [LevelRecord(**_record_fields(r)) for r in run["levels"] if int(r["level"]) > self.level]
        status = self.status()
        assert status is not None
        old = level_record(run, self.level)
        trail = self.trail()
        records.append(
            LevelRecord(
                level=self.level,
                faces=self.session.hierarchy.levels[self.level].n_faces,
                start_faces=list(old["start_faces"]) if old else faces.tolist(),
                end_faces=faces.tolist(),
                steps=len(trail) - 1,
                evaluations=0,
                candidates=0,
                objective=status.objective,
                quality=status.quality,
                reachability=status.reachability,
                path=trail,
                seconds=0.0,
            )
        )
        grasp = faces
        if self.level > 0:
            problem = self.session.problem()
            for lv in range(self.level - 1, -1, -1):
                grasp = problem.extend(grasp, lv)
                st = self.session.evaluate(lv, grasp)
                records.append(
                    LevelRecord(
                        lv,
                        self.session.hierarchy.levels[lv].n_faces,
                        grasp.tolist(),
                        grasp.tolist(),
                        0,
                        0,
                        0,
                        st.objective,
                        st.quality,
                        st.reachability,
                        [grasp.tolist()],
                        0.0,
                    )
                )
        final = self.session.evaluate(0, grasp)
        out = Run(
            seed=int(run.get("seed", 0)),
            start=list(run.get("start_faces", grasp.tolist())),
            faces=grasp,
            objective=final.objective,
            quality=final.quality,
            reachability=final.reachability,
            levels=records,
            feasible=final.force_closed and final.reachable,
            repaired=bool(run.get("repaired", False)),
        )
        doc = self.session.document(
            [out], {"load_s": 0.0, "hierarchy_s": 0.0, "search_s": 0.0}, seed=out.seed, restarts=1
        )
        doc["viewer"] = {
            "source": self.session.doc["mesh"]["path"] if self.session.doc else self.session.path,
            "run": self.run_index,
            "level": self.level,
            "step": self.step,
            "edited": self.edited,
            "extended_from_level": self.level if self.level > 0 else None,
        }
        return doc


def _record_fields(rec: dict[str, Any]) -> dict[str, Any]:
    """The `LevelRecord` fields of a run's level dict."""
    keys = (
        "level",
        "faces",
        "start_faces",
        "end_faces",
        "steps",
        "evaluations",
        "candidates",
        "objective",
        "quality",
        "reachability",
        "path",
        "seconds",
    )
    defaults = {
        "steps": 0,
        "evaluations": 0,
        "candidates": 0,
        "objective": 0.0,
        "quality": 0.0,
        "reachability": 0.0,
        "seconds": 0.0,
        "start_faces": rec.get("end_faces", []),
    }
    return {k: rec.get(k, defaults.get(k)) for k in keys}


# --------------------------------------------------------------------------- panel text


def yes_no(flag: bool | None) -> str:
    return "off" if flag is None else ("yes" if flag else "no")


def panel_text(viewer: Viewer) -> dict[str, str]:
    """The panel's text for the shown state, one entry per label."""
    session, s = viewer.session, viewer.session.settings
    h = session.hierarchy
    out = {
        "title": os.path.basename(session.path),
        "hierarchy": "faces per level " + " > ".join(str(n) for n in h.faces_per_level),
        "level": f"level {viewer.level} of {session.top}: {h.levels[viewer.level].n_faces} faces",
    }
    st = viewer.status()
    if st is None:
        none = f"no grasp of this run on level {viewer.level}" if viewer.runs else "no grasp yet: run a search"
        out.update(
            q="Q -",
            r=f"R - (bound {s.reach:g})",
            objective="objective -",
            force_closed="force-closed -",
            reachable="reachable -",
            collision_free="collision-free -",
            faces=none,
        )
    else:
        out.update(
            q=f"Q {st.quality:.4f}",
            r=f"R {st.reachability:.3f} (bound {s.reach:g})",
            objective=f"objective {st.objective:.4f}",
            force_closed=f"force-closed {yes_no(st.force_closed)}",
            reachable=f"reachable {yes_no(st.reachable)}",
            collision_free=f"collision-free {yes_no(st.collision_free)}",
            faces=f"faces {list(st.faces)}" + (" (edited)" if viewer.edited else ""),
        )
    steps = viewer.steps
    if viewer.step is None or not steps:
        out["step"] = "search path: -"
    else:
        cur = steps[viewer.step]
        on_level = sum(1 for x in steps if x.level == cur.level)
        out["step"] = f"step {viewer.step + 1}/{len(steps)}: level {cur.level}, {cur.index + 1}/{on_level}"
    out["message"] = viewer.message
    return out


def run_items(viewer: Viewer) -> list[str]:
    """One line per run, best first, for the runs list."""
    out = []
    for i, run in enumerate(viewer.runs):
        g = run["grasp"]
        ok = "" if g.get("force_closed") and g.get("reachable") else "  (infeasible)"
        out.append(f"{i + 1}. seed {run.get('seed', '?')}: Q {g['quality']:.4f}  R {g['reachability']:.3f}{ok}")
    return out
