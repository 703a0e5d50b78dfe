"""The plugin interfaces: what a quality metric, reachability model, neighbourhood scheme,
initialiser or renderer must provide, in one module plugin authors import.

A plugin registers a *factory* (usually its class) under an entry point of the group
``graspkit.<group>`` (``quality``, ``reachability``, ``neighborhood``, ``initializer``,
``renderer``) in its ``pyproject.toml``, or in-process with `register` (notebooks, tests).
graspkit builds it with its options as keyword arguments; the factory declares them as a
sequence of `Option` in an ``options`` attribute (or they are read off its signature) and gives a
one-line ``description`` (or its docstring's first line). Every factory is built with its
defaults and checked against its group's Protocol when it is loaded (`graspkit plugins` lists the
problems), and every value it returns is checked where it enters the search
(`graspkit.plugin.contracts`); `graspkit.testing` checks a plugin property by property.

What a plugin must know:

- **Frame and units.** Points are in the mesh's normalised frame: centroid at the origin,
  farthest vertex at distance 1 (Sec. V of the paper). Arrays are float64.
- **Normals** are unit and point *into* the object (the direction a fingertip pushes).
- **center** is the object's centre of mass in that frame (volume centroid of a closed mesh,
  area-weighted surface centroid of an open one); torques are taken about it.
- **Friction cones.** graspkit's L1 metric (Eq. 1's Q) linearises each Coulomb cone
  (friction ``mu``) by ``edges`` unit-force edge vectors and takes the hull of the 6-D wrenches
  (force, torque about center) of all edges (`primitive_wrenches`; `l1_quality` is Q). A quality
  plugin declaring options ``mu`` and ``edges`` receives ``--mu``/``--cone-edges``.
- **Q** is larger-is-better; Q > `FORCE_CLOSURE_TOL` means force-closed. **R** (reachability) is
  >= 0 and compared with the bound r of Eq. (2). Neither may depend on the order of contacts.
- **level** is a `graspkit.hierarchy.Level` (``midpoints``, ``normals``, ``adjacency``: the CSR
  vertex-sharing face adjacency, ``n_faces``); grasps are (B, m) int arrays of its face indices.
- **rng** is a seeded ``numpy.random.Generator``, the only randomness allowed (runs are
  reproducible by seed). **objective** is the level's `graspkit.search.LevelObjective`:
  ``objective.allowed`` is None or a (F,) bool mask of faces a fingertip fits on (starts must
  honour it), ``objective.exact(sorted_rows)`` gives Q of (B, m) grasps with sorted rows.
- **anchor** (in ``LevelQuality.bound``) is the (m,) grasp the candidates surround.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

    from graspkit.hierarchy import Level
    from graspkit.render import Camera, Scene

#: the strategy groups; entry point group ``graspkit.<group>``
GROUPS = ("quality", "reachability", "neighborhood", "initializer", "renderer")


# --------------------------------------------------------------------------- interfaces


@runtime_checkable
class QualityMetric(Protocol):
    """``graspkit.quality``: Q of a batch of grasps, larger is better.

    ``points`` and ``normals`` are (B, m, 3) float64 arrays (contact points and *inward* unit
    normals, in the mesh's normalised frame), ``center`` the (3,) centre of mass; the result is a
    (B,) float array. Q must not depend on the order of the contacts (the search caches unordered
    face sets). Q > 0 means force-closed; values <= 0 mean "not force-closed" (a metric may return
    negative values to give the hill climber a slope there, like ``l1-signed``).

    Optional fast path: ``for_level(midpoints, normals, center) -> LevelQuality`` precomputes
    per-face data once per hierarchy level; without it the search calls ``__call__`` on gathered
    contacts and cannot prune (see `graspkit.search.GenericLevelQuality`).
    """

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class LevelQuality(Protocol):
    """What ``QualityMetric.for_level`` returns: Q and upper bounds for grasps as face indices.

    ``evaluate(faces)`` takes (B, m) int face indices of the level and returns the same (B,) values
    as calling the metric on those faces' midpoints and normals. ``bound(faces, anchor)`` returns
    (B,) upper bounds on them; ``anchor`` is the (m,) grasp the candidates surround (row b's
    contact s lies near anchor[s]), a hint for tight bounds; ``inf`` is always valid. An optional
    ``refine(faces, anchor, decide=None)`` gives tighter (costlier) bounds for the candidates the
    cheap ones could not rule out (see `graspkit.quality.L1Level`). An evaluator that also has
    ``learn(row) -> int`` opts into staged refinement: ``refine(faces, anchor, decide, part=...,
    learned_from=...)`` with ``part`` one of "all", "first", "rest", "none" (which of its own
    facets to walk, and whether after the learned ones from index ``learned_from``; see
    `graspkit.quality.L1Level.refine`), and ``learn(row)`` called
    after each exact evaluation, returning how many facets it has learned for this anchor. The
    search treats a bound <= FORCE_CLOSURE_TOL as proof that the value is exactly 0, so a metric
    with negative values must keep such bounds above that tolerance (``l1-signed`` does).
    """

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        """Exact Q of (B, m) face grasps of the level: (B,) floats."""
        ...

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Upper bounds (B,) on Q of (B, m) face grasps near the (m,) grasp `anchor`."""
        ...


@runtime_checkable
class ReachabilityModel(Protocol):
    """``graspkit.reachability``: R of a batch of grasps, (B, m, 3) points -> (B,) floats >= 0.

    R is compared with the bound r of Eq. (2); it must not depend on the order of the contacts.
    """

    def __call__(self, points: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class NeighborhoodStrategy(Protocol):
    """``graspkit.neighborhood``: per-contact candidate faces for one hill-climbing step.

    Called with the level's (F, F) CSR vertex-sharing adjacency, the current grasp (m,) of face
    indices and whether it is force-closed; returns m 1-D int arrays of distinct faces, contact
    i's array containing grasp[i]. The climber searches their Cartesian product (Eq. 4).
    """

    def __call__(self, adjacency: sp.csr_matrix, grasp: np.ndarray, force_closed: bool) -> list[np.ndarray]: ...


@runtime_checkable
class Initializer(Protocol):
    """``graspkit.initializer``: the top level's starting grasps, (S, m) int face indices.

    Called with the top `Level`, the number of contacts m, a seeded ``numpy.random.Generator``
    (the only randomness allowed, so runs are reproducible under ``--seed``) and the level's
    `graspkit.search.LevelObjective`, whose ``allowed`` mask (see
    `graspkit.initialize.allowed_faces`) the starts must honour and whose ``exact(sorted_rows)``
    gives Q. Every row starts one run; rows use distinct faces.
    """

    def __call__(self, level: Level, contacts: int, rng: np.random.Generator, objective: Any) -> np.ndarray: ...


@runtime_checkable
class Renderer(Protocol):
    """``graspkit.renderer``: draws a `graspkit.render.Scene` off-screen.

    ``name`` is its registered name, ``install_hint`` what to install when it cannot start;
    ``render(scene, camera)`` returns the (camera.height, camera.width, 3) uint8 image. An optional
    ``frames_per_process`` (int) limits the frames one child process renders (0: any). graspkit
    always renders in a child process, so a renderer that aborts cannot take graspkit down.
    """

    name: str
    install_hint: str

    def render(self, scene: Scene, camera: Camera) -> np.ndarray:
        """The (camera.height, camera.width, 3) uint8 image of `scene`."""
        ...


PROTOCOLS: dict[str, type] = {
    "quality": QualityMetric,
    "reachability": ReachabilityModel,
    "neighborhood": NeighborhoodStrategy,
    "initializer": Initializer,
    "renderer": Renderer,
}
#: positional arguments each group's strategies are called with (a renderer: its ``render``)
ARITY = {"quality": 3, "reachability": 1, "neighborhood": 3, "initializer": 4, "renderer": 2}


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class Option:
    """One option a strategy accepts: its keyword name, type (int, float, str or bool), default, help."""

    name: str
    type: type = float
    default: Any = None
    help: str = ""

    def parse(self, text: str) -> Any:
        """Convert a command-line string to this option's type; ValueError if it does not fit."""
        if self.type is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(f"expected true/false, got {text!r}")
        try:
            return self.type(text)
        except (TypeError, ValueError):
            raise ValueError(f"expected {self.type.__name__}, got {text!r}") from None

    def describe(self) -> str:
        """One line for `graspkit plugins -v`: name, type, default and help."""
        return f"{self.name} ({self.type.__name__}, default {self.default!r}){': ' + self.help if self.help else ''}"


def register(group: str, name: str, factory: Any) -> None:
    """Register `factory` as strategy `name` of `group` in this process (no entry point needed).

    It is checked as an entry point's is (built with its defaults, against the interface) and
    then selectable by name, e.g. ``Settings(quality=name)``. graspkit's own names cannot be
    taken; an installed plugin's name is shadowed for this process.
    """
    from graspkit.plugin import registry

    registry.register(group, name, factory)


def unregister(group: str, name: str) -> None:
    """Forget an in-process registration (no error if there is none)."""
    from graspkit.plugin import registry

    registry.unregister(group, name)


_REEXPORTS = {
    "primitive_wrenches": "graspkit.quality",
    "l1_quality": "graspkit.quality",
    "FORCE_CLOSURE_TOL": "graspkit.quality",
    "Level": "graspkit.hierarchy",
    "Scene": "graspkit.render",
    "Camera": "graspkit.render",
    "Geometry": "graspkit.render",
}


def __getattr__(name: str) -> Any:
    """The names a plugin uses from graspkit's core, imported when first used."""
    if name in _REEXPORTS:
        import importlib

        return getattr(importlib.import_module(_REEXPORTS[name]), name)
    raise AttributeError(f"module 'graspkit.plugin' has no attribute {name!r}")


__all__ = [
    "ARITY",
    "FORCE_CLOSURE_TOL",
    "GROUPS",
    "PROTOCOLS",
    "Camera",
    "Geometry",
    "Initializer",
    "Level",
    "LevelQuality",
    "NeighborhoodStrategy",
    "Option",
    "QualityMetric",
    "ReachabilityModel",
    "Renderer",
    "Scene",
    "l1_quality",
    "primitive_wrenches",
    "register",
    "unregister",
]
