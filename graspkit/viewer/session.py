"""The viewer's session, without any GUI code: one mesh with its hierarchy and the search wiring
of `graspkit run` (through the facade), built from a result's parameters or from the panel's
`Settings`. It evaluates grasps with the search's own code (the quality strategy, i.e.
`l1_quality` for `l1`, the reachability model, Eq. 2, the fingertip masks and filter), climbs,
searches and writes `graspkit.result/1` documents."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from graspkit.hierarchy import Hierarchy
from graspkit.mesh import Mesh
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.settings import DEFAULTS, Settings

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

        levels = DEFAULTS.levels if levels is None else levels
        top_faces = DEFAULTS.top_faces if top_faces is None else top_faces
        model, hierarchy, loading = load_hierarchy(path, levels, top_faces)
        base = settings or Settings()
        return cls(path, model, hierarchy, replace(base, **(overrides or {})), levels, top_faces, None, loading)

    @classmethod
    def open_result(cls, path: str, overrides: dict[str, Any] | None = None) -> Session:
        """A saved `graspkit.result/1`: its mesh and hierarchy are re-loaded as `graspkit report` does."""
        from graspkit import report
        from graspkit.result import read_document

        t0 = time.perf_counter()
        doc = read_document(path)
        report.certificate_of(doc, path)  # a certified result's certificate, checked before the window opens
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
        from graspkit import multilevel, restarts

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

        runs = restarts.run_all(problem, tasks, 1, step)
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


# --------------------------------------------------------------------------- saving


def _png(path: str) -> bool:
    """Whether the file at `path` is a PNG image (or empty): what a save may replace."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return False
    return head in (b"", b"\x89PNG\r\n\x1a\n")


def save_json(doc: dict[str, Any], path: str, inputs: tuple[str | None, ...] = ()) -> None:
    """Write `doc` to `path` by `graspkit run --json`'s rules (`files.check_output`): a link is
    followed, never replaced; only a graspkit result (or an empty file) is replaced; never an input."""
    from graspkit import result
    from graspkit.files import check_output

    check_output(path, inputs, option="save JSON")
    result.write_json(doc, path, inputs)


def save_png(image: np.ndarray, path: str, inputs: tuple[str | None, ...] = ()) -> None:
    """Write an (H, W, 3) uint8 image to `path` atomically; only a PNG (or an empty file) is replaced."""
    from PIL import Image

    from graspkit.files import atomic_write, check_output, resolve

    check_output(path, inputs, option="save PNG", owned=_png)
    atomic_write(resolve(path), lambda fh: Image.fromarray(np.ascontiguousarray(image)).save(fh, format="PNG"), "wb")
