"""Strategy registry: every strategy, built-in or third-party, comes from an entry point.

Groups: graspkit.quality, graspkit.reachability, graspkit.neighborhood, graspkit.initializer.
graspkit's own strategies are declared in its pyproject.toml exactly like a plugin's.

An entry point names a *factory*: usually a class, called with the strategy's options as keyword
arguments, whose instances satisfy the group's interface (the Protocols below). A factory may
declare its options as a sequence of `Option` in an ``options`` attribute and give a one-line
``description``; without them the options are read off its signature and the description off its
docstring. Loading is isolated: a plugin that fails to import, raises while it is built, or does
not satisfy its interface is reported (`Entry.problem`) and every other strategy keeps working.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from graspkit.errors import GraspkitError

if TYPE_CHECKING:
    import scipy.sparse as sp

    from graspkit.hierarchy import Level

GROUPS = ("quality", "reachability", "neighborhood", "initializer")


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

    def evaluate(self, faces: np.ndarray) -> np.ndarray: ...

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray: ...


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


PROTOCOLS: dict[str, type] = {
    "quality": QualityMetric,
    "reachability": ReachabilityModel,
    "neighborhood": NeighborhoodStrategy,
    "initializer": Initializer,
}
#: positional arguments each group's strategies are called with
ARITY = {"quality": 3, "reachability": 1, "neighborhood": 3, "initializer": 4}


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
        return f"{self.name} ({self.type.__name__}, default {self.default!r}){': ' + self.help if self.help else ''}"


def declared_options(factory: Any) -> tuple[Option, ...]:
    """A factory's options: its ``options`` attribute, else read off its call signature."""
    declared = getattr(factory, "options", None)
    if declared is not None:
        out = tuple(declared)
        if not all(isinstance(o, Option) for o in out):
            raise TypeError("'options' must be a sequence of graspkit.registry.Option")
        return out
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return ()
    out = []
    for p in sig.parameters.values():
        if p.kind not in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) or p.default is p.empty:
            continue
        kind = type(p.default) if isinstance(p.default, bool | int | float | str) else str
        out.append(Option(p.name, kind, p.default, ""))
    return tuple(out)


def describe(factory: Any) -> str:
    """One-line description: the ``description`` attribute or the docstring's first line."""
    text = getattr(factory, "description", None) or inspect.getdoc(factory) or ""
    return str(text).strip().splitlines()[0] if str(text).strip() else ""


# --------------------------------------------------------------------------- entries


#: graspkit's own distribution: its strategy names cannot be taken over by plugins
OWN = "graspkit"


@dataclass
class Entry:
    """One registered strategy: where it comes from, and (once loaded) its factory or problem."""

    group: str
    name: str
    value: str
    distribution: str
    version: str
    entry_point: metadata.EntryPoint
    shadows: list[str] = field(default_factory=list)  # other distributions registering the same name
    _loaded: bool = False
    _factory: Any = None
    _problem: str | None = None
    _options: tuple[Option, ...] = ()

    @property
    def source(self) -> str:
        return f"{self.distribution} {self.version}"

    @property
    def clash(self) -> bool:
        """Registered by two distributions, neither of them graspkit: ambiguous, never chosen."""
        return bool(self.shadows) and self.distribution != OWN

    def load(self) -> Any:
        """The factory; raises GraspkitError naming the plugin and package if it is broken."""
        if self.clash:
            raise GraspkitError(
                f"--{flag(self.group)}",
                f"{self.group} {self.name!r} is registered by {self.source} and by {', '.join(self.shadows)}; "
                "uninstall one of them",
            )
        self._check()
        if self._problem:
            raise GraspkitError(
                f"--{flag(self.group)}", f"{self.group} {self.name!r} from {self.source}: {self._problem}"
            )
        return self._factory

    @property
    def problem(self) -> str | None:
        """None if the plugin loads, is built with its defaults and satisfies its interface."""
        self._check()
        return self._problem

    @property
    def options(self) -> tuple[Option, ...]:
        self._check()
        return self._options

    @property
    def description(self) -> str:
        self._check()
        return describe(self._factory) if self._factory is not None else ""

    def _check(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        try:
            factory = self.entry_point.load()
        except BaseException as exc:  # a broken plugin (even one calling sys.exit) must not take graspkit down
            if isinstance(exc, KeyboardInterrupt):
                raise
            self._problem = f"failed to import {self.value}: {type(exc).__name__}: {exc}"
            return
        self._factory = factory
        try:
            self._options = declared_options(factory)
        except Exception as exc:
            self._problem = f"bad option declaration: {exc}"
            return
        try:
            obj = factory(**{o.name: o.default for o in self._options})
        except Exception as exc:
            self._problem = f"raises when built with its defaults: {type(exc).__name__}: {exc}"
            return
        self._problem = interface_problem(self.group, obj)


def interface_problem(group: str, obj: Any) -> str | None:
    """Why `obj` does not satisfy `group`'s interface, or None if it does."""
    if not isinstance(obj, PROTOCOLS[group]):
        return f"does not satisfy the {group} interface: {type(obj).__name__} object is not callable"
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None  # builtins and C callables: cannot tell, trust them
    try:
        sig.bind(*range(ARITY[group]))
    except TypeError:
        return (
            f"does not satisfy the {group} interface: {ARITY[group]} positional arguments expected, signature is {sig}"
        )
    if group == "quality" and hasattr(obj, "for_level") and not callable(obj.for_level):
        return "does not satisfy the quality interface: 'for_level' is not callable"
    return None


def flag(group: str) -> str:
    """The `graspkit run` option selecting a group's strategy."""
    return "init" if group == "initializer" else group


def entries(group: str) -> dict[str, Entry]:
    """All registered strategies of a group, by name.

    graspkit's own names cannot be taken over: another distribution registering one is ignored
    (and listed as such). Two other distributions registering the same name are a clash: the
    entry remembers both, and selecting it is an error naming them.
    """
    if group not in GROUPS:
        raise KeyError(group)
    found: dict[str, Entry] = {}
    for ep in metadata.entry_points(group=f"graspkit.{group}"):
        dist = getattr(ep, "dist", None)
        name, version = (dist.name, dist.version) if dist else ("?", "?")
        entry = Entry(group, ep.name, ep.value, name, version, ep)
        old = found.get(ep.name)
        if old is None:
            found[ep.name] = entry
        elif old.distribution == name:
            continue
        elif old.distribution == OWN or name != OWN:
            old.shadows.append(entry.source)
        else:  # graspkit's own arrives after a plugin's: it wins
            entry.shadows = [old.source, *old.shadows]
            found[ep.name] = entry
    return found


def check_options(entry: Entry, options: Mapping[str, Any]) -> dict[str, Any]:
    """Validate option values (strings are parsed with the option's type) against the declaration."""
    known = {o.name: o for o in entry.options}
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key not in known:
            valid = ", ".join(sorted(known)) or "none"
            raise GraspkitError("--opt", f"{entry.group} {entry.name!r} has no option {key!r}; valid: {valid}")
        opt = known[key]
        if isinstance(value, str) and opt.type is not str:
            try:
                value = opt.parse(value)
            except ValueError as exc:
                raise GraspkitError("--opt", f"{entry.group}.{key}: {exc}") from None
        out[key] = value
    return out


def get(group: str, name: str) -> Entry:
    """The registered strategy `name` of `group`; GraspkitError listing the names if unknown."""
    known = entries(group)
    if name not in known:
        raise GraspkitError(
            f"--{flag(group)}", f"unknown {group} {name!r}; available: {', '.join(sorted(known)) or 'none'}"
        )
    return known[name]


def create(group: str, name: str, **options: Any) -> Any:
    """Build the strategy `name` of `group` with keyword options; problems are one-line errors."""
    entry = get(group, name)
    factory = entry.load()
    values = check_options(entry, options)
    try:
        obj = factory(**values)
    except (ValueError, TypeError) as exc:
        raise GraspkitError(f"--{flag(group)}", f"{group} {name!r}: {exc}") from None
    except Exception as exc:
        raise GraspkitError(
            f"--{flag(group)}", f"{group} {name!r} from {entry.source} raised {type(exc).__name__}: {exc}"
        ) from None
    problem = interface_problem(group, obj)
    if problem:
        raise GraspkitError(f"--{flag(group)}", f"{group} {name!r} from {entry.source}: {problem}")
    return obj


def parse_opts(pairs: Iterable[str], selected: Mapping[str, str]) -> dict[str, dict[str, str]]:
    """Split ``--opt`` values into per-group option dicts (values still strings).

    A key is ``group.name`` (``quality.mu``) or a bare ``name``, which must belong to exactly one
    of the selected strategies. Errors list the valid keys.
    """
    owners: dict[str, list[str]] = {}
    for group, name in selected.items():
        entry = entries(group).get(name)
        if entry is None or entry.problem:
            continue
        for o in entry.options:
            owners.setdefault(o.name, []).append(group)
    valid = sorted(f"{g}.{k}" for k, gs in owners.items() for g in gs)
    out: dict[str, dict[str, str]] = {g: {} for g in selected}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise GraspkitError("--opt", f"expected key=value, got {pair!r}")
        if "." in key:
            group, _, opt = key.partition(".")
            group = "initializer" if group == "init" else group
            if group not in selected or group not in owners.get(opt, []):
                raise GraspkitError("--opt", f"unknown option {key!r}; valid: {', '.join(valid) or 'none'}")
        else:
            groups = owners.get(key, [])
            if not groups:
                raise GraspkitError("--opt", f"unknown option {key!r}; valid: {', '.join(valid) or 'none'}")
            if len(groups) > 1:
                raise GraspkitError(
                    "--opt", f"option {key!r} is ambiguous; use one of {', '.join(f'{g}.{key}' for g in groups)}"
                )
            group, opt = groups[0], key
        out[group][opt] = value.strip()
    return out


def build(
    selected: Mapping[str, str], pairs: Iterable[str] = (), base: Mapping[str, Mapping[str, Any]] | None = None
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Build the selected strategies ({group: name}) with options; return them and the options used.

    Each strategy gets the `base` options it declares (e.g. --mu as ``mu`` for a quality that has
    one; others are ignored), overridden by the ``--opt`` `pairs`. Unknown or broken strategies,
    unknown keys and unparsable values are GraspkitErrors.
    """
    for group, name in selected.items():
        get(group, name).load()
    given = parse_opts(pairs, selected)
    built: dict[str, Any] = {}
    used: dict[str, dict[str, Any]] = {}
    for group, name in selected.items():
        entry = get(group, name)
        declared = {o.name: o.default for o in entry.options}
        values = {k: v for k, v in (base or {}).get(group, {}).items() if k in declared}
        values.update(check_options(entry, given[group]))
        built[group] = create(group, name, **values)
        used[group] = {**declared, **values}
    return built, used


def listing(verbose: bool = False, groups: Sequence[str] = GROUPS) -> list[str]:
    """Lines of `graspkit plugins`: every strategy per group with package, version and description."""
    lines: list[str] = []
    for group in groups:
        lines.append(f"{group} (entry point group graspkit.{group}):")
        found = entries(group)
        if not found:
            lines.append("  (none)")
        for name in sorted(found):
            e = found[name]
            if e.problem:
                lines.append(f"  {name:<14} {e.source:<24} BROKEN: {e.problem}")
                continue
            lines.append(f"  {name:<14} {e.source:<24} {e.description}")
            if e.clash:
                lines.append(f"  {'':<14} CLASH: also registered by {', '.join(e.shadows)}; selecting it is an error")
            elif e.shadows:
                lines.append(f"  {'':<14} also registered by {', '.join(e.shadows)} (ignored: graspkit's own name)")
            if verbose:
                lines.append(f"  {'':<14} {e.value}")
                for o in e.options:
                    lines.append(f"  {'':<16}--opt {group}.{o.describe()}")
    return lines


def broken(groups: Sequence[str] = GROUPS) -> list[Entry]:
    """Every registered strategy that fails to load (for reports and tests)."""
    return [e for g in groups for e in entries(g).values() if e.problem]


__all__ = [
    "ARITY",
    "GROUPS",
    "Entry",
    "Initializer",
    "LevelQuality",
    "NeighborhoodStrategy",
    "Option",
    "QualityMetric",
    "ReachabilityModel",
    "broken",
    "build",
    "check_options",
    "create",
    "declared_options",
    "entries",
    "get",
    "interface_problem",
    "listing",
    "parse_opts",
]
