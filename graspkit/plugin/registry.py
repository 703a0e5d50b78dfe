"""Strategy registry: every strategy comes from an entry point or an in-process registration.

Groups and interfaces are declared in `graspkit.plugin`; graspkit's own strategies are entry
points in its pyproject.toml exactly like a plugin's. Loading is isolated: a plugin that fails to
import, raises while it is built, or does not satisfy its interface is reported (`Entry.problem`)
and every other strategy keeps working. graspkit's own names cannot be taken over, and two other
packages registering one name is a clash that names both.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

from graspkit.errors import GraspkitError
from graspkit.plugin import ARITY, GROUPS, PROTOCOLS, Option

#: groups selected by `graspkit run`'s strategy options (renderers are chosen by --renderer)
SEARCH_GROUPS = GROUPS[:4]
#: the distribution name of in-process registrations
IN_PROCESS = "in-process"
#: the `Settings` keyword of strategy options (``--opt`` on the command line), which errors name
OPTIONS = "options"


def declared_options(factory: Any) -> tuple[Option, ...]:
    """A factory's options: its ``options`` attribute, else read off its call signature."""
    declared = getattr(factory, "options", None)
    if declared is not None:
        out = tuple(declared)
        if not all(isinstance(o, Option) for o in out):
            raise TypeError("'options' must be a sequence of graspkit.plugin.Option")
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
    entry_point: Any  # a metadata.EntryPoint, or `_Given` for an in-process registration
    shadows: list[str] = field(default_factory=list)  # other distributions registering the same name
    _loaded: bool = False
    _factory: Any = None
    _problem: str | None = None
    _options: tuple[Option, ...] = ()

    @property
    def source(self) -> str:
        """'distribution version', how errors and listings name where a strategy comes from."""
        return f"{self.distribution} {self.version}"

    @property
    def clash(self) -> bool:
        """Registered by two distributions, neither of them graspkit: ambiguous, never chosen."""
        return bool(self.shadows) and self.distribution not in (OWN, IN_PROCESS)

    def load(self) -> Any:
        """The factory; raises GraspkitError naming the plugin and package if it is broken."""
        if self.clash:
            raise GraspkitError(
                keyword(self.group),
                f"{self.group} {self.name!r} is registered by {self.source} and by {', '.join(self.shadows)}; "
                "uninstall one of them",
            )
        self._check()
        if self._problem:
            raise GraspkitError(keyword(self.group), f"{self.group} {self.name!r} from {self.source}: {self._problem}")
        return self._factory

    @property
    def problem(self) -> str | None:
        """None if the plugin loads, is built with its defaults and satisfies its interface."""
        self._check()
        return self._problem

    @property
    def options(self) -> tuple[Option, ...]:
        """The options the factory declares (or its signature implies)."""
        self._check()
        return self._options

    @property
    def description(self) -> str:
        """The one-line description `graspkit plugins` shows."""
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


@dataclass(frozen=True)
class _Given:
    """An in-process registration in an entry point's shape."""

    factory: Any

    @property
    def value(self) -> str:
        return f"{getattr(self.factory, '__module__', '?')}:{getattr(self.factory, '__qualname__', '?')}"

    def load(self) -> Any:
        return self.factory


_LOCAL: dict[str, dict[str, Entry]] = {}


def register(group: str, name: str, factory: Any) -> None:
    """In-process registration (see `graspkit.plugin.register`); GraspkitError if unusable."""
    if group not in GROUPS:
        raise GraspkitError(name, f"unknown group {group!r}; groups: {', '.join(GROUPS)}")
    if not isinstance(name, str) or not name or name.isdigit() or name.strip() != name:
        raise GraspkitError(repr(name), "a strategy name must be a non-empty string, not a number")
    own = {n for n, e in _installed(group).items() if e.distribution == OWN}
    if name in own:
        raise GraspkitError(name, f"is graspkit's own {group}; register under another name")
    entry = Entry(group, name, _Given(factory).value, IN_PROCESS, "", _Given(factory))
    if entry.problem:
        raise GraspkitError(name, f"{group} {name!r}: {entry.problem}")
    _LOCAL.setdefault(group, {})[name] = entry


def unregister(group: str, name: str) -> None:
    """Forget an in-process registration."""
    _LOCAL.get(group, {}).pop(name, None)


def interface_problem(group: str, obj: Any) -> str | None:
    """Why `obj` does not satisfy `group`'s interface, or None if it does."""
    if group == "renderer":
        return _renderer_problem(obj)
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


def _renderer_problem(obj: Any) -> str | None:
    missing = [a for a in ("name", "install_hint") if not isinstance(getattr(obj, a, None), str)]
    if missing:
        return f"does not satisfy the renderer interface: no str attribute {', '.join(missing)}"
    if not callable(getattr(obj, "render", None)):
        return "does not satisfy the renderer interface: no render(scene, camera) method"
    try:
        inspect.signature(obj.render).bind(None, None)
    except TypeError:
        return f"does not satisfy the renderer interface: render signature is {inspect.signature(obj.render)}"
    except ValueError:
        pass
    return None


def keyword(group: str) -> str:
    """The `Settings` keyword selecting a group's strategy (``init`` for the initializer), which
    errors name; the command line shows its flag (``--init``)."""
    return "init" if group == "initializer" else group


def entries(group: str) -> dict[str, Entry]:
    """All registered strategies of a group by name: entry points, then in-process ones (which
    shadow an installed plugin's name for this process)."""
    found = dict(_installed(group))
    for name, entry in _LOCAL.get(group, {}).items():
        old = found.get(name)
        entry.shadows = [] if old is None else [old.source]
        found[name] = entry
    return found


_SCANNED: dict[tuple[Any, ...], dict[str, list[Any]]] = {}
#: `_installed`'s answers for the scan in `_SCANNED` (entries keep their loaded factories)
_INSTALLED: dict[str, dict[str, Entry]] = {}


def _entry_points() -> dict[str, list[Any]]:
    """Every installed ``graspkit.*`` entry point by group. Scanning the installed distributions
    costs tens of milliseconds, so the scan (one pass over the distributions for all groups) is
    kept until `sys.path` or one of its directories changes (a plugin installed or put on the
    path meanwhile is seen)."""
    import os
    import sys

    def stamp(p: str) -> int:
        try:
            return os.stat(p or ".").st_mtime_ns
        except OSError:
            return 0

    key = tuple((p, stamp(p)) for p in sys.path)
    if key not in _SCANNED:
        every = metadata.entry_points()
        found = {f"graspkit.{g}": list(every.select(group=f"graspkit.{g}")) for g in GROUPS}
        _SCANNED.clear()
        _INSTALLED.clear()
        _SCANNED[key] = found
    return _SCANNED[key]


def _installed(group: str) -> dict[str, Entry]:
    """The strategies of a group registered by entry points, by name (built once per scan).

    graspkit's own names cannot be taken over: another distribution registering one is ignored
    (and listed as such). Two other distributions registering the same name are a clash: the
    entry remembers both, and selecting it is an error naming them.
    """
    if group not in GROUPS:
        raise KeyError(group)
    points = _entry_points().get(f"graspkit.{group}", ())
    if group in _INSTALLED:
        return _INSTALLED[group]
    found: dict[str, Entry] = {}
    dists: dict[int, tuple[str, str]] = {}  # reading a distribution's METADATA once, not per entry point
    for ep in points:
        dist = getattr(ep, "dist", None)
        if dist is None:
            name, version = "?", "?"
        elif id(dist) in dists:
            name, version = dists[id(dist)]
        else:
            name, version = dists.setdefault(id(dist), (dist.name, dist.version))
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
    _INSTALLED[group] = found
    return found


def check_options(entry: Entry, options: Mapping[str, Any]) -> dict[str, Any]:
    """Validate option values (strings are parsed with the option's type) against the declaration."""
    known = {o.name: o for o in entry.options}
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key not in known:
            valid = ", ".join(sorted(known)) or "none"
            raise GraspkitError(OPTIONS, f"{entry.group} {entry.name!r} has no option {key!r}; valid: {valid}")
        opt = known[key]
        if isinstance(value, str) and opt.type is not str:
            try:
                value = opt.parse(value)
            except ValueError as exc:
                raise GraspkitError(OPTIONS, f"{entry.group}.{key}: {exc}") from None
        out[key] = value
    return out


def get(group: str, name: str) -> Entry:
    """The registered strategy `name` of `group`; GraspkitError listing the names if unknown."""
    known = entries(group)
    if name not in known:
        raise GraspkitError(
            keyword(group), f"unknown {group} {name!r}; available: {', '.join(sorted(known)) or 'none'}"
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
        raise GraspkitError(keyword(group), f"{group} {name!r}: {exc}") from None
    except Exception as exc:
        raise GraspkitError(
            keyword(group), f"{group} {name!r} from {entry.source} raised {type(exc).__name__}: {exc}"
        ) from None
    problem = interface_problem(group, obj)
    if problem:
        raise GraspkitError(keyword(group), f"{group} {name!r} from {entry.source}: {problem}")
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
            raise GraspkitError(OPTIONS, f"expected key=value, got {pair!r}")
        if "." in key:
            group, _, opt = key.partition(".")
            group = "initializer" if group == "init" else group
            if group not in selected or group not in owners.get(opt, []):
                raise GraspkitError(OPTIONS, f"unknown option {key!r}; valid: {', '.join(valid) or 'none'}")
        else:
            groups = owners.get(key, [])
            if not groups:
                raise GraspkitError(OPTIONS, f"unknown option {key!r}; valid: {', '.join(valid) or 'none'}")
            if len(groups) > 1:
                raise GraspkitError(
                    OPTIONS, f"option {key!r} is ambiguous; use one of {', '.join(f'{g}.{key}' for g in groups)}"
                )
            group, opt = groups[0], key
        out[group][opt] = value.strip()
    return out


def build(
    selected: Mapping[str, str],
    pairs: Iterable[str] = (),
    base: Mapping[str, Mapping[str, Any]] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Build the selected strategies ({group: name}) with options; return them and the options used.

    Each strategy gets the `base` options it declares (e.g. --mu as ``mu`` for a quality that has
    one; others are ignored), overridden by `options` ({group: {key: value}}, every key must be
    declared; strings are parsed) and by the ``--opt`` `pairs`. Unknown or broken strategies,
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
        values.update(check_options(entry, (options or {}).get(group, {})))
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
    "IN_PROCESS",
    "OWN",
    "SEARCH_GROUPS",
    "Entry",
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
    "register",
    "unregister",
]
