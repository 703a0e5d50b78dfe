"""What `graspkit view` shows, without any GUI code: a `Viewer` is the state on screen (which run,
best first, which level, which step of the search path, the grasp the user edited by moving a
contact or climbing, the selected contact) over a `session.Session`, plus the panel's text
(with a certified result's certificate: `graspkit certify`'s proven bound, best and gap).

Everything here runs without a window, so the tests drive it directly; `window.py` only maps a
`Viewer` to widgets, and `scene.py` maps it to geometry.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.report import certificate as rc
from graspkit.settings import SPECS, Settings
from graspkit.viewer.session import Session, Status

#: the settings a certificate's bound depends on (the grasp space and the objective); seed and
#: restarts only change the seed run
BOUND_BY = ("contacts", "mu", "cone_edges", "reach", "alpha", "objective", "quality", "reachability", "options",
            "fingertip", "finger_radius", "finger_length")  # fmt: skip


class Step(NamedTuple):
    """One grasp of a run's search path: the level and the index into that level's `path`."""

    level: int
    index: int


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
        self._moved: int | None = None  # index in edit_path of the last grasp a contact was moved to
        self.selected = 0
        self.message = ""
        self._status: dict[tuple[Any, ...], Status] = {}
        self._found: dict[int, np.ndarray] = {}  # run index -> level-0 faces of a run without a search path
        self.certificate, self.certified = self._certificate_of(session.doc)
        self.set_run(0)

    @staticmethod
    def _certificate_of(doc: dict[str, Any] | None) -> tuple[dict[str, Any] | None, Settings | None]:
        """A result's certificate and the settings it was proven for (None, None: not certified)."""
        cert = rc.certificate_of(doc) if doc else None
        return (cert, Settings.from_result(doc)) if cert is not None else (None, None)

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
        self._found = {}
        self.certificate, self.certified = self._certificate_of(doc)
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
        """The grasp of the current path step (before any edit); for a run without a search path
        (the better grasp a certify's branch and bound met), its grasp on level 0."""
        if self.run and not self.run["levels"] and self.level == 0:
            if self.run_index not in self._found:
                from graspkit.report import final_faces

                self._found[self.run_index] = final_faces(self.run, self.session.hierarchy)
            return self._found[self.run_index]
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
        self._moved = len(self.edit_path) - 1  # a jump: the trail starts again here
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
        self._moved = None

    def trail(self) -> list[list[int]]:
        """The grasps of the shown level's path up to the shown one, or, once a contact was moved by
        hand, the climbs since the last move: a move is a jump, drawn as no track, and the search
        path before it no longer leads to the shown grasp."""
        if self.edited and self._moved is not None:
            return self.edit_path[self._moved :]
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


class NumberField(NamedTuple):
    """A number field of the Search panel: the setting it edits and its limits."""

    name: str
    integer: bool
    low: float
    high: float


def search_fields() -> list[NumberField]:
    """The Search panel's number fields: every setting declared with viewer limits, in declaration order."""
    return [NumberField(n, s.kind is int, *s.viewer) for n, s in SPECS.items() if s.viewer is not None]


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
    out.update(certificate_text(viewer))
    return out


def certificate_text(viewer: Viewer) -> dict[str, str]:
    """The Certificate section's lines (all "" when the shown result has no certificate): the
    proven bound and the best grasp met, the gap and whether it is proven, the search's size, the
    default (seed) run and its fraction of the bound, and a warning when the panel's settings are no longer the ones the bound was proven for."""
    cert = viewer.certificate
    if cert is None or viewer.certified is None:
        return dict.fromkeys(("cert_bound", "cert_gap", "cert_search", "cert_seed", "cert_note"), "")
    ub = "none (no grasp can count)" if cert["upper_bound"] is None else rc.value(cert["upper_bound"])
    if cert["upper_bound"] is None:
        proven = "proven"
    elif cert["proven_optimal"]:
        proven = "proven optimal" if cert["exhausted"] else f"proven within {100 * cert['requested_gap']:g}%"
    else:
        proven = f"NOT proven ({cert['stopped']})"
    ratio = rc.default_over_bound(cert)
    shown_ratio = "-" if ratio is None else f"{ratio:.3f}"
    changed = [n for n in BOUND_BY if getattr(viewer.session.settings, n) != getattr(viewer.certified, n)]
    note = ""
    if changed:
        was = ", ".join(f"{n} {getattr(viewer.certified, n)}" for n in changed)
        note = f"settings changed: the bound holds for {was}"
    return {
        "cert_bound": f"bound {ub}  best {rc.value(cert['best'])}",
        "cert_gap": f"gap {rc.percent(cert['gap'])}  {proven}",
        "cert_search": f"{cert['nodes']} nodes, {cert['open_nodes']} open, {cert['seconds']:.1f} s",
        "cert_seed": f"default run {rc.value(cert['seed_best'])}  (default / bound {shown_ratio})",
        "cert_note": note,
    }


def run_items(viewer: Viewer) -> list[str]:
    """One line per run, best first, for the runs list."""
    out = []
    for i, run in enumerate(viewer.runs):
        g = run["grasp"]
        ok = "" if g.get("force_closed") and g.get("reachable") else "  (infeasible)"
        out.append(f"{i + 1}. seed {run.get('seed', '?')}: Q {g['quality']:.4f}  R {g['reachability']:.3f}{ok}")
    return out
