"""Strategy registry: every strategy, built-in or third-party, comes from an entry point.

Groups: graspkit.quality, graspkit.reachability, graspkit.neighborhood, graspkit.initializer.
graspkit's own strategies are declared in its pyproject.toml exactly like a plugin's.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

from graspkit.errors import GraspkitError

GROUPS = ("quality", "reachability", "neighborhood", "initializer")


@dataclass(frozen=True)
class Entry:
    """One registered strategy: where it comes from and how to build it."""

    group: str
    name: str
    value: str
    distribution: str
    version: str
    entry_point: metadata.EntryPoint

    def load(self) -> Any:
        return self.entry_point.load()


def entries(group: str) -> dict[str, Entry]:
    """All registered strategies of a group, by name."""
    if group not in GROUPS:
        raise KeyError(group)
    found: dict[str, Entry] = {}
    for ep in metadata.entry_points(group=f"graspkit.{group}"):
        dist = getattr(ep, "dist", None)
        found.setdefault(
            ep.name,
            Entry(group, ep.name, ep.value, dist.name if dist else "?", dist.version if dist else "?", ep),
        )
    return found


def create(group: str, name: str, **options: Any) -> Any:
    """Build the strategy `name` of `group` with keyword options; unknown names list the known."""
    known = entries(group)
    if name not in known:
        raise GraspkitError(f"--{group}", f"unknown {group} {name!r}; available: {', '.join(sorted(known)) or 'none'}")
    entry = known[name]
    try:
        factory = entry.load()
    except Exception as exc:  # a broken plugin must not take graspkit down
        raise GraspkitError(
            f"--{group}", f"{group} {name!r} from {entry.distribution} failed to load: {type(exc).__name__}: {exc}"
        ) from None
    return factory(**options)
