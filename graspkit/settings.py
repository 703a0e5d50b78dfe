"""`Settings`: every parameter of a grasp search in one object.

The command line's options, a result's ``params``, the viewer's panel, the experiments and batch
all read and write this one object, so a parameter has one name, one default and one check.
Strategies (quality, reachability, neighbourhood, initialiser) are given by registered name or as
objects satisfying the interfaces of `graspkit.plugin`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from graspkit.errors import GraspkitError

#: the objectives a run can optimise (see `graspkit.multilevel`)
OBJECTIVES = ("feasible", "paper")


@dataclass(frozen=True)
class Settings:
    """The parameters of `graspkit.synthesize` and `graspkit run`, with the paper's defaults.

    Lengths are in the paper's normalised units (centroid at the origin, farthest vertex at 1),
    except the fingertip's, which are in the input mesh's units.
    """

    contacts: int = 3  #: number of point contacts m
    mu: float = 1.0  #: Coulomb friction coefficient
    cone_edges: int = 8  #: edges k of the linearised friction cone
    reach: float = 0.5  #: reachability bound r of Eq. (2)
    alpha: float = 4.0  #: penalty factor alpha of Eq. (2)
    levels: int = 4  #: coarsening steps u of Eq. (3)
    top_faces: int = 100  #: faces o wanted on the top level, Eq. (3)
    neighborhood: Any = "adaptive"  #: "adaptive", a ring order "1".."4", a registered name or an object
    quality: Any = "l1"  #: registered name or a `graspkit.plugin.QualityMetric`
    reachability: Any = "centroid"  #: registered name or a `graspkit.plugin.ReachabilityModel`
    init: Any = "random"  #: registered name or a `graspkit.plugin.Initializer`
    options: dict[str, dict[str, Any]] = field(default_factory=dict)  #: strategy options per group
    seed: int = 0  #: seed of the first run; run i uses seed + i
    restarts: int = 1  #: independent starts, all reported best first
    objective: str = "feasible"  #: "feasible" (beam, repair, feasible first) or "paper" (Alg. 1)
    beam: int = 4  #: "feasible": grasps the run carries from its entry level down to level 0
    beam_max: int = 6  #: "feasible": most strands a run starts (at least `beam`; more until its best is met twice)
    kicks: int = 6  #: "feasible": level-0 perturb-and-climb rounds from the run's best grasp (none with beam 1)
    time_budget: float | None = None  #: seconds of anytime search; replaces `restarts`
    workers: int = 0  #: processes for the runs (0: one per core)
    exhaustive: bool = False  #: evaluate every candidate exactly (same grasps, slower)
    cache: bool = True  #: reuse the on-disk hierarchy cache for mesh files
    fingertip: bool = True  #: reject contacts where the fingertip model collides (python-fcl)
    finger_radius: float | None = None  #: input units; None: 0.05 x the object's radius
    finger_length: float = 0.0  #: capsule length behind the fingertip, input units (0: a sphere)

    def replace(self, **changes: Any) -> Settings:
        """A copy with `changes` (this object when there are none); unknown names are a GraspkitError."""
        if not changes:
            return self
        known = {f.name for f in fields(self)}
        for name in changes:
            if name not in known:
                raise GraspkitError(name, f"unknown setting; known: {', '.join(sorted(known))}")
        return replace(self, **changes)

    def check(self) -> Settings:
        """Raise a GraspkitError naming the option (as its command-line flag) if a value is unusable."""
        ints = {"contacts": 2, "cone_edges": 3, "levels": 0, "top_faces": 4, "seed": 0, "restarts": 1, "beam": 1,
                "beam_max": 1, "kicks": 0, "workers": 0}  # fmt: skip
        for name, low in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise GraspkitError(flag(name), f"must be an integer >= {low}, got {value!r}")
        bounded = {"cone_edges": 64, "levels": 20, "beam": 64, "beam_max": 64, "kicks": 64, "restarts": 100_000}
        for name, high in bounded.items():
            if getattr(self, name) > high:
                raise GraspkitError(flag(name), f"must be <= {high}, got {getattr(self, name)}")
        for name, low, high in (("mu", 0.0, math.inf), ("reach", 0.0, math.inf), ("alpha", 0.0, 100.0)):
            value = getattr(self, name)
            if not _number(value) or not low <= value <= high or not math.isfinite(value):
                raise GraspkitError(flag(name), f"must be a finite number in [{low}, {high}], got {value!r}")
        if self.objective not in OBJECTIVES:
            raise GraspkitError(
                "--objective", f"unknown objective {self.objective!r}; choose {' or '.join(OBJECTIVES)}"
            )
        if self.time_budget is not None and not (
            _number(self.time_budget) and math.isfinite(self.time_budget) and self.time_budget > 0
        ):
            raise GraspkitError("--time-budget", f"must be a positive number of seconds, got {self.time_budget}")
        if self.finger_radius is not None and not (
            _number(self.finger_radius) and math.isfinite(self.finger_radius) and self.finger_radius > 0
        ):
            raise GraspkitError("--finger-radius", f"must be a positive number, got {self.finger_radius}")
        if not (_number(self.finger_length) and math.isfinite(self.finger_length) and self.finger_length >= 0):
            raise GraspkitError("--finger-length", f"must be a non-negative number, got {self.finger_length}")
        if isinstance(self.neighborhood, str) and self.neighborhood.isdigit() and not 1 <= int(self.neighborhood) <= 4:
            raise GraspkitError("--neighborhood", f"ring order must be 1..4, got {int(self.neighborhood)}")
        if not isinstance(self.options, dict) or not all(isinstance(v, dict) for v in self.options.values()):
            raise GraspkitError("--opt", "options must map a group to a dict of option values")
        return self

    def selected(self) -> dict[str, Any]:
        """The strategy of each group, by name or as an object (neighbourhood digits: a ring)."""
        nb = self.neighborhood
        if isinstance(nb, str) and nb.isdigit():
            nb = "ring"
        return {"quality": self.quality, "reachability": self.reachability, "neighborhood": nb,
                "initializer": self.init}  # fmt: skip

    def params(self, used_options: dict[str, dict[str, Any]] | None = None, **extra: Any) -> dict[str, Any]:
        """The ``params`` of a `graspkit.result/1` document made with these settings."""
        from graspkit import __version__

        out = {
            "contacts": self.contacts, "mu": self.mu, "cone_edges": self.cone_edges, "reach": self.reach,
            "alpha": self.alpha, "levels": self.levels, "top_faces": self.top_faces,
            "neighborhood": strategy_name(self.neighborhood), "quality": strategy_name(self.quality),
            "reachability": strategy_name(self.reachability), "init": strategy_name(self.init),
            "options": self.options if used_options is None else used_options, "seed": self.seed,
            "restarts": self.restarts, "objective": self.objective, "beam": self.beam, "beam_max": self.beam_max,
            "kicks": self.kicks,
            "time_budget": self.time_budget, "exhaustive": self.exhaustive, "version": __version__,
        }  # fmt: skip
        out.update(extra)
        return out

    @classmethod
    def from_result(cls, doc: dict[str, Any]) -> Settings:
        """The settings a saved result was made with (defaults for what older results lack)."""
        p = doc.get("params", {})
        col = doc.get("collision") or {}
        finger = col.get("finger") or {}
        d = cls()
        kinds = {
            f.name: type(getattr(d, f.name)) for f in fields(d) if isinstance(getattr(d, f.name), int | float | str)
        }
        values: dict[str, Any] = {}
        for name, kind in kinds.items():
            if name in p and p[name] is not None and name not in ("workers", "cache"):
                values[name] = bool(p[name]) if kind is bool else kind(p[name])
        if "beam_max" not in p and "beam" in values:  # older results: no strands beyond the beam
            values["beam_max"] = values["beam"]
        if "kicks" not in p:  # older results: no kicks
            values["kicks"] = 0
        values["options"] = {g: dict(v) for g, v in (p.get("options") or {}).items() if isinstance(v, dict)}
        values["time_budget"] = p.get("time_budget")
        values["fingertip"] = bool(col.get("enabled", False))
        values["finger_radius"] = finger.get("radius")
        values["finger_length"] = float(finger.get("length", 0.0))
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """Every field (strategy objects by name), for logs and batch manifests."""
        out = asdict(self)
        for name in ("quality", "reachability", "neighborhood", "init"):
            out[name] = strategy_name(getattr(self, name))
        return out


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def strategy_name(strategy: Any) -> str:
    """A strategy's name in results: the registered name, or an object's ``name``/class name."""
    if isinstance(strategy, str):
        return strategy
    return str(getattr(strategy, "name", None) or type(strategy).__name__)


def flag(name: str) -> str:
    """The command-line flag of a setting."""
    return "--" + {"fingertip": "no-collision", "cache": "no-cache"}.get(name, name).replace("_", "-")


__all__ = ["OBJECTIVES", "Settings", "flag", "strategy_name"]
