"""`Settings`: every parameter of a grasp search in one object, each declared once.

Each field of `Settings` carries its declaration (a `Spec` in the field's metadata): type, range,
help text, command-line flag(s), help panel, viewer limits and whether it goes into a result's
``params``. `Settings.check`, `Settings.params`, the options of `graspkit run`, `batch`, `sample`,
`close` and `view` (`graspkit.cli.options`), the viewer's number fields and docs/cli.md are all
generated from it, so a parameter has one name, one default, one range and one help text.
Strategies (quality, reachability, neighbourhood, initialiser) are given by registered name or as
objects satisfying the interfaces of `graspkit.plugin`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from graspkit.errors import GraspkitError

#: the objectives a run can optimise (see `graspkit.multilevel`)
OBJECTIVES = ("feasible", "paper")

#: a strategy: a registered name (str) or an object implementing a `graspkit.plugin` interface
STRATEGY = "strategy"
#: the fingertip radius when `finger_radius` is None, in normalised units (the farthest vertex is at 1)
FINGER_RADIUS = 0.05


@dataclass(frozen=True)
class Spec:
    """The declaration of one setting: what it is, what values it takes, how users see it.

    `kind` is int, float, bool, str, `STRATEGY` or dict (the strategy options). `low`/`high` bound
    a number (``None``: unbounded), `low_open`/`high_open` make a bound exclusive; `optional`
    allows None. `flags` are the command-line names, long first; a `negated` bool's flag turns it
    off (``--no-collision`` sets `fingertip` False). `viewer` gives the viewer's number-field
    limits when its Search panel shows the setting; `result` whether it goes into ``params``.
    `label` names a negated bool by what it turns on (the viewer's checkbox, ``--collision``);
    `parse_range`: the command line refuses a value outside a closed range while parsing (typer's
    min/max); False leaves it to `Settings.check`, whose message names the setting's flag.
    `valid` is a further check of a value of the right kind (a problem text, or None when fine).
    """

    kind: Any
    help: str
    flags: tuple[str, ...] = ()
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()
    negated: bool = False
    panel: str = "Search"
    viewer: tuple[float, float] | None = None
    result: bool = True
    metavar: str | None = None
    label: str | None = None
    parse_range: bool = True
    valid: Callable[[Any], str | None] | None = None

    @property
    def flag(self) -> str:
        """The long command-line flag."""
        return self.flags[0]

    def interval(self) -> str:
        """The allowed range as text: ``in [0, 100]``, ``in (0, inf)``, ``>= 2``."""
        lo = "-inf" if self.low is None else _num(self.low)
        hi = "inf" if self.high is None else _num(self.high)
        if self.kind is int and self.high is None and not self.low_open:
            return f">= {lo}"
        return f"in {'(' if self.low_open or self.low is None else '['}{lo}, {hi}{')' if self.high_open or self.high is None else ']'}"

    def normalise(self, value: Any) -> Any:
        """A number as a plain Python int/float (numpy scalars too); anything else unchanged."""
        if isinstance(value, bool) or value is None:
            return value
        if self.kind is int and isinstance(value, numbers.Integral):
            return int(value)
        if self.kind is float and isinstance(value, numbers.Real):
            return float(value)
        return value

    def problem(self, value: Any) -> str | None:
        """Why `value` is unusable for this setting (None: it is fine)."""
        if value is None:
            return None if self.optional else f"must be given, got {value!r}"
        if self.kind is int:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                return f"must be an integer {self.interval()}, got {value!r}"
            if not self._inside(value):
                return f"must be an integer {self.interval()}, got {value!r}"
        elif self.kind is float:
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                return f"must be a finite number {self.interval()}, got {value!r}"
            if not self._inside(value):
                return f"must be a finite number {self.interval()}, got {value!r}"
        elif self.kind is bool:
            if not isinstance(value, bool):
                return f"must be True or False, got {value!r}"
        elif self.kind is str:
            if not isinstance(value, str):
                return f"must be text, got {value!r}"
            if self.choices and value not in self.choices:
                return f"unknown value {value!r}; choose {' or '.join(self.choices)}"
        elif self.kind is dict:
            if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
                return "options must map a group to a dict of option values"
        return self.valid(value) if self.valid is not None else None

    def _inside(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _ring(value: Any) -> str | None:
    if isinstance(value, str) and value.isdigit() and not 1 <= int(value) <= 4:
        return f"ring order must be 1..4, got {int(value)}"
    return None


def setting(default: Any = None, *, factory: Callable[[], Any] | None = None, **spec: Any) -> Any:
    """A `Settings` field with its declaration (`Spec` keywords) in the field's metadata."""
    meta = {"spec": Spec(**spec)}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Settings:
    """The parameters of `graspkit.synthesize` and `graspkit run`, with the paper's defaults.

    Lengths are in the paper's normalised units (centroid at the origin, farthest vertex at 1),
    except the fingertip's, which are in the input mesh's units. Numbers may be any
    `numbers.Integral`/`numbers.Real` (numpy scalars too): they are stored as Python int/float.
    """

    contacts: int = setting(3, kind=int, low=2, flags=("--contacts", "-m"), viewer=(2, 12),
                            help="Number of point contacts m.")  # fmt: skip
    mu: float = setting(1.0, kind=float, low=0.0, flags=("--mu",), viewer=(0.0, 10.0),
                        help="Coulomb friction coefficient.")  # fmt: skip
    # at most 64 edges: beyond, the linearised cone differs from the true one by under 0.1% while every hull grows
    cone_edges: int = setting(8, kind=int, low=3, high=64, flags=("--cone-edges",),
                              help="Edges k of the linearised friction cone.")  # fmt: skip
    reach: float = setting(0.5, kind=float, low=0.0, flags=("--reach", "-r"), viewer=(0.0, 10.0),
                           help="Reachability bound r of Eq. (2), normalised units.")  # fmt: skip
    alpha: float = setting(4.0, kind=float, low=0.0, high=100.0, flags=("--alpha",),
                           help="Penalty factor alpha of Eq. (2).")  # fmt: skip
    levels: int = setting(4, kind=int, low=0, high=20, flags=("--levels",), panel="Hierarchy",
                          help="Coarsening steps u of Eq. (3).")  # fmt: skip
    top_faces: int = setting(100, kind=int, low=4, flags=("--top-faces",), panel="Hierarchy",
                             help="Faces o wanted at the top level (Eq. 3).")  # fmt: skip
    neighborhood: Any = setting("adaptive", kind=STRATEGY, flags=("--neighborhood",), panel="Strategies", valid=_ring,
                                help="'adaptive' (eta 1, 2 while not force-closed), a fixed ring order 1..4, "
                                     "or a plugin.")  # fmt: skip
    quality: Any = setting("l1", kind=STRATEGY, flags=("--quality",), panel="Strategies",
                           help="Quality metric (see `graspkit plugins`).")  # fmt: skip
    reachability: Any = setting("centroid", kind=STRATEGY, flags=("--reachability",), panel="Strategies",
                                help="Reachability model (see `graspkit plugins`).")  # fmt: skip
    init: Any = setting("random", kind=STRATEGY, flags=("--init",), panel="Strategies",
                        help="Initialiser: 'random', 'kmeans' (Sec. V-F) or a plugin's.")  # fmt: skip
    options: dict[str, dict[str, Any]] = setting(
        kind=dict, factory=dict, flags=("--opt",), panel="Strategies", metavar="KEY=VALUE",
        help="Strategy option key=value or group.key=value, repeatable (see `graspkit plugins -v`).",
    )  # fmt: skip
    seed: int = setting(0, kind=int, low=0, flags=("--seed",), viewer=(0, 2**31 - 1),
                        help="Seed of the first run; run i uses seed + i.")  # fmt: skip
    restarts: int = setting(1, kind=int, low=1, high=100_000, flags=("--restarts",), viewer=(1, 1000),
                            help="Independent starts; the best is reported first.")  # fmt: skip
    objective: str = setting("feasible", kind=str, choices=OBJECTIVES, flags=("--objective",),
                             help="'feasible': beam over the levels, level-0 repair, feasible grasps ranked first "
                                  "(default); 'paper': Alg. 1 and Eq. (2) exactly as published (Sec. V).")  # fmt: skip
    beam: int = setting(4, kind=int, low=1, high=64, flags=("--beam",),
                        help="'feasible' objective: grasps the run carries from its entry level to level 0.")  # fmt: skip
    beam_max: int = setting(6, kind=int, low=1, high=64, flags=("--beam-max",),
                            help="'feasible' objective: most strands a run starts (at least --beam); beyond --beam, "
                                 "one more at a time until two strands end at (or within 1% of) the best grasp. "
                                 "None are added with --beam 1.")  # fmt: skip
    kicks: int = setting(6, kind=int, low=0, high=64, flags=("--kicks",),
                         help="'feasible' objective: level-0 kicks after the strands: every contact of the best "
                              "grasp moved 2-4 rings away, climbed again, kept if better (0: none). None with "
                              "--beam 1.")  # fmt: skip
    time_budget: float | None = setting(None, kind=float, low=0.0, low_open=True, optional=True,
                                        flags=("--time-budget",),
                                        help="Keep starting runs (seed, seed+1, ...) for this many seconds; "
                                             "overrides --restarts. A run still climbing a quarter of the budget "
                                             "(at least 1 s) after it stops where it is.")  # fmt: skip
    workers: int = setting(0, kind=int, low=0, flags=("--workers",), panel="Execution", result=False,
                           help="Processes for the runs (0: one per core).")  # fmt: skip
    exhaustive: bool = setting(False, kind=bool, flags=("--exhaustive",), panel="Execution",
                               help="Evaluate every candidate exactly (no bound pruning); same grasps, slower.")  # fmt: skip
    cache: bool = setting(True, kind=bool, negated=True, flags=("--no-cache",), panel="Execution", result=False,
                          help="Rebuild the hierarchy instead of reusing the on-disk cache.")  # fmt: skip
    fingertip: bool = setting(True, kind=bool, negated=True, flags=("--no-collision",), panel="Fingertip",
                              result=False, label="fingertip collision check",
                              help="Skip the python-fcl fingertip collision checks.")  # fmt: skip
    finger_radius: float | None = setting(None, kind=float, low=0.0, low_open=True, optional=True,
                                          flags=("--finger-radius",), panel="Fingertip", result=False,
                                          help="Fingertip sphere radius, input mesh units "
                                               f"(default: {FINGER_RADIUS:g} x the object radius).")  # fmt: skip
    finger_length: float = setting(0.0, kind=float, low=0.0, flags=("--finger-length",), panel="Fingertip",
                                   result=False, parse_range=False,
                                   help="Capsule length behind the fingertip along the approach, input units "
                                        "(0: a sphere).")  # fmt: skip

    def __post_init__(self) -> None:
        """Numbers (numpy scalars, ints for floats) stored as plain Python numbers, so JSON and hashes agree."""
        for name, spec in SPECS.items():
            value = getattr(self, name)
            norm = spec.normalise(value)
            if norm is not value:
                object.__setattr__(self, name, norm)

    @classmethod
    def of(cls, settings: Settings | Mapping[str, Any] | None) -> Settings:
        """`settings` as a `Settings`: None gives the defaults, a mapping is taken as fields by name."""
        if settings is None:
            return cls()
        if isinstance(settings, Settings):
            return settings
        if isinstance(settings, Mapping):
            bad = [k for k in settings if not isinstance(k, str)]
            if bad:
                raise GraspkitError("settings", f"setting names must be strings, got {bad[0]!r}")
            return cls().replace(**settings)
        raise GraspkitError(
            "settings", f"expected a Settings or a mapping of its fields, got {type(settings).__name__}"
        )

    def replace(self, **changes: Any) -> Settings:
        """A copy with `changes` (this object when there are none); unknown names are a GraspkitError."""
        if not changes:
            return self
        for name in changes:
            if name not in SPECS:
                raise GraspkitError(name, f"unknown setting; known: {', '.join(sorted(SPECS))}")
        return replace(self, **changes)

    def check(self) -> Settings:
        """Raise a GraspkitError naming the keyword (``mu: must be ...``) if a value is unusable."""
        for name, spec in SPECS.items():
            problem = spec.problem(getattr(self, name))
            if problem is not None:
                raise GraspkitError(name, problem)
        return self

    def selected(self) -> dict[str, Any]:
        """The strategy of each group, by name or as an object (neighbourhood digits: a ring)."""
        nb = self.neighborhood
        if isinstance(nb, str) and nb.isdigit():
            nb = "ring"
        return {"quality": self.quality, "reachability": self.reachability, "neighborhood": nb,
                "initializer": self.init}  # fmt: skip

    def params(
        self,
        used_options: dict[str, dict[str, Any]] | None = None,
        *,
        only: tuple[str, ...] | None = None,
        **extra: Any,
    ) -> dict[str, Any]:
        """The ``params`` of a `graspkit.result/1` document made with these settings.

        Every setting declared for results (or those in `only`, for the baselines), strategies by
        name, `used_options` for the options when given, graspkit's version, then `extra`.
        """
        from graspkit import __version__

        names = only if only is not None else tuple(n for n, s in SPECS.items() if s.result)
        out: dict[str, Any] = {}
        for name in names:
            value = getattr(self, name)
            if SPECS[name].kind is STRATEGY:
                value = strategy_name(value)
            elif name == "options" and used_options is not None:
                value = used_options
            out[name] = value
        out["version"] = __version__
        out.update(extra)
        return out

    @classmethod
    def from_result(cls, doc: dict[str, Any]) -> Settings:
        """The settings a saved result was made with (defaults for what older results lack)."""
        p = doc.get("params", {})
        col = doc.get("collision") or {}
        finger = col.get("finger") or {}
        values: dict[str, Any] = {}
        for name, spec in SPECS.items():
            if spec.result and name != "options" and name in p and p[name] is not None:
                values[name] = _as_kind(spec, p[name])
        if "beam_max" not in p and "beam" in values:  # older results: no strands beyond the beam
            values["beam_max"] = values["beam"]
        if "kicks" not in p:  # older results: no kicks
            values["kicks"] = 0
        values["options"] = {g: dict(v) for g, v in (p.get("options") or {}).items() if isinstance(v, dict)}
        values["fingertip"] = bool(col.get("enabled", False))
        values["finger_radius"] = finger.get("radius")
        values["finger_length"] = float(finger.get("length", 0.0))
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """Every field (strategy objects by name), for logs and batch manifests."""
        out = asdict(self)
        for name, spec in SPECS.items():
            if spec.kind is STRATEGY:
                out[name] = strategy_name(getattr(self, name))
        return out


def _as_kind(spec: Spec, value: Any) -> Any:
    """A result's stored value as the setting's kind (strategies by name)."""
    if spec.kind is bool:
        return bool(value)
    if spec.kind in (int, float):
        return spec.kind(value)
    return str(value)


#: every setting's declaration, by field name, in declaration order
SPECS: dict[str, Spec] = {f.name: f.metadata["spec"] for f in fields(Settings)}

#: the default settings (the paper's, with graspkit's default run)
DEFAULTS = Settings()


@dataclass(frozen=True)
class StudyDefaults:
    """The sizes of the Sec. V study's experiments (`graspkit experiment`, `study.Config`): the paper's."""

    runs: int = 100  #: runs per mesh and setting
    samples: int = 50_000  #: `sampling`: reachable grasps per batch
    restarts: int = 64  #: `best-known`: restarts of its many-restart method


#: declared once here, read by `study.Config` and the `experiment` command's options
STUDY_DEFAULTS = StudyDefaults()


def strategy_name(strategy: Any) -> str:
    """A strategy's name in results: the registered name, or an object's ``name``/class name."""
    if isinstance(strategy, str):
        return strategy
    return str(getattr(strategy, "name", None) or type(strategy).__name__)


def flag(name: str) -> str:
    """The command-line flag of a setting (its keyword with dashes when it is not one)."""
    spec = SPECS.get(name)
    return spec.flag if spec is not None else "--" + name.replace("_", "-")


__all__ = ["DEFAULTS", "OBJECTIVES", "SPECS", "STRATEGY", "Settings", "Spec", "flag", "strategy_name"]
