"""What to run: mesh files, folders (searched recursively) and manifests with per-mesh overrides.

A manifest is CSV (a header with ``path`` and any `Settings` field, e.g. ``contacts,reach,
finger_radius``; an empty cell keeps the command's value) or JSON lines (one object per line with
``path`` and overrides). Relative paths are relative to the manifest. Every override is checked
against `Settings` when read, so a bad line is one error naming ``file:line`` before any work.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from graspkit.errors import GraspkitError, MeshNotFound
from graspkit.settings import Settings

#: the mesh formats a folder is searched for
MESH_SUFFIXES = (".off", ".ply", ".obj", ".stl")
#: manifest formats
CSV_SUFFIXES, JSONL_SUFFIXES = (".csv",), (".jsonl", ".ndjson", ".json")
#: the largest manifest read (bytes)
MANIFEST_BYTES = 256 << 20
#: settings a manifest may not change: the batch engine owns them
NOT_PER_MESH = ("workers", "cache", "options")


@dataclass(frozen=True)
class Job:
    """One mesh to run: its absolute path, the overrides of its manifest line, and where it came from."""

    path: str
    overrides: dict[str, Any] = field(default_factory=dict)
    origin: str = ""  # "manifest.csv:3", or the path itself
    problem: str | None = None  # why the file cannot be read (a FIFO, a device, a link loop): a failed row

    def settings(self, base: Settings) -> Settings:
        return base.replace(**self.overrides) if self.overrides else base


def discover(inputs: Iterable[str | os.PathLike], base: Settings | None = None) -> list[Job]:
    """Every job of `inputs` in order (folders sorted), duplicates dropped; GraspkitError on bad input."""
    base = base or Settings()
    jobs: list[Job] = []
    for item in inputs:
        p = os.fspath(item)
        if os.path.isdir(p):
            jobs.extend(_job(f, {}, f) for f in _walk(p))
        elif not os.path.lexists(p):
            raise MeshNotFound(p, "no such file or directory")
        elif p.lower().endswith(CSV_SUFFIXES + JSONL_SUFFIXES):
            jobs.extend(read_manifest(p, base))
        else:
            jobs.append(_job(os.path.abspath(p), {}, p))
    return _dedupe(jobs)


def _job(path: str, overrides: dict[str, Any], origin: str) -> Job:
    """A job, with the reason its file cannot be read when it is no regular file (checked without opening it)."""
    return Job(path, overrides, origin, unreadable(path))


def unreadable(path: str) -> str | None:
    """Why `path` cannot be read as a mesh (missing, a FIFO, a device, a directory, a link loop), or None.

    Only ``stat`` is used: a named pipe or a link to /dev/zero is never opened, so it cannot hang.
    """
    from graspkit.readers import _stat_regular

    try:
        _stat_regular(path)
    except GraspkitError as exc:
        return str(exc)
    return None


def _walk(folder: str) -> list[str]:
    """Mesh files under `folder`, sorted; linked directories are not followed (a link loop cannot recurse)."""
    out = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        out.extend(os.path.abspath(os.path.join(root, f)) for f in files if f.lower().endswith(MESH_SUFFIXES))
    return sorted(out)


def _dedupe(jobs: list[Job]) -> list[Job]:
    """Drop repeats of a path with the same overrides; the same path with other overrides is an error."""
    seen: dict[str, Job] = {}
    out = []
    for job in jobs:
        first = seen.get(job.path)
        if first is None:
            seen[job.path] = job
            out.append(job)
        elif first.overrides != job.overrides:
            raise GraspkitError(
                job.origin, f"{job.path} is listed twice with different overrides (first at {first.origin})"
            )
    return out


def read_manifest(path: str, base: Settings) -> list[Job]:
    """The jobs of a CSV or JSON-lines manifest, each override checked (errors name file:line)."""
    from graspkit.readers import read_bytes

    data = read_bytes(path)  # a regular file only: a FIFO or device named as a manifest cannot hang the batch
    if len(data) > MANIFEST_BYTES:
        raise GraspkitError(path, f"manifest is {len(data)} bytes, more than the {MANIFEST_BYTES} read")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise GraspkitError(
            path, f"cannot read the manifest: not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None
    folder = os.path.dirname(os.path.abspath(path))
    rows = _csv_rows(path, text) if path.lower().endswith(CSV_SUFFIXES) else _jsonl_rows(path, text)
    jobs = []
    for line, row in rows:
        where = f"{path}:{line}"
        mesh = row.pop("path", None)
        if not isinstance(mesh, str) or not mesh.strip():
            raise GraspkitError(where, "no 'path'")
        if any(ord(c) < 32 or ord(c) == 127 for c in mesh):
            raise GraspkitError(where, f"the path {mesh!r} holds a control character (a newline?)")
        mesh = os.path.join(folder, os.path.expanduser(mesh.strip()))
        overrides = {k: v for k, v in row.items() if v is not None}
        overrides = dict(_convert(where, k, v) for k, v in overrides.items())
        try:
            base.replace(**overrides).check()
        except GraspkitError as exc:
            raise GraspkitError(where, str(exc)) from None
        jobs.append(_job(os.path.abspath(mesh), overrides, where))
    return jobs


def _csv_rows(path: str, text: str) -> list[tuple[int, dict[str, Any]]]:
    """The rows of a CSV manifest with their line numbers; a quoted cell may hold a newline (then refused as a path)."""
    reader = csv.reader(io.StringIO(text, newline=""))
    header: list[str] | None = None
    out = []
    while True:
        line = reader.line_num + 1
        try:
            cells = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise GraspkitError(f"{path}:{line}", f"not valid CSV ({exc})") from None
        if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = [_key(c) for c in cells]
            if "path" not in header:
                raise GraspkitError(f"{path}:{line}", "the header has no 'path' column")
            continue
        if len(cells) > len(header):
            raise GraspkitError(f"{path}:{line}", f"{len(cells)} cells but the header has {len(header)}")
        out.append((line, {h: (c.strip() or None) for h, c in zip(header, cells, strict=False)}))
    return out


def _jsonl_rows(path: str, text: str) -> list[tuple[int, dict[str, Any]]]:
    out = []
    for line, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise GraspkitError(f"{path}:{line}", f"not valid JSON ({exc.msg})") from None
        except (RecursionError, ValueError) as exc:  # nested too deeply, or an integer too long to convert
            kind = "nested too deeply" if isinstance(exc, RecursionError) else str(exc).split(";")[0]
            raise GraspkitError(f"{path}:{line}", f"not usable JSON ({kind})") from None
        if not isinstance(obj, dict):
            raise GraspkitError(f"{path}:{line}", "each line must be a JSON object with 'path'")
        for k, v in obj.items():
            if not isinstance(v, str | int | float | bool) and v is not None:
                raise GraspkitError(
                    f"{path}:{line}", f"{k}: a value must be a string, number or boolean, got {type(v).__name__}"
                )
        out.append((line, {_key(k): v for k, v in obj.items()}))
    return out


def _key(name: str) -> str:
    """A column or key as a Settings field name ('finger-radius', '--reach' -> 'finger_radius', 'reach')."""
    return name.strip().lstrip("-").replace("-", "_").lower()


_FIELDS = {f.name: f for f in fields(Settings)}
_DEFAULTS = Settings()


def _convert(where: str, name: str, value: Any) -> tuple[str, Any]:
    """(Settings field, value of its type) of a manifest entry (CSV cells are text)."""
    if name == "no_collision":
        return "fingertip", not _bool(where, name, value)
    if name not in _FIELDS or name in NOT_PER_MESH:
        allowed = sorted(n for n in _FIELDS if n not in NOT_PER_MESH)
        raise GraspkitError(where, f"unknown per-mesh setting {name!r}; allowed: path, {', '.join(allowed)}")
    return name, _typed(where, name, value)


def _typed(where: str, name: str, value: Any) -> Any:
    default = getattr(_DEFAULTS, name)
    try:
        if isinstance(default, bool):
            return _bool(where, name, value)
        if isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value) if not isinstance(value, bool) else _fail(where, name, value)
        if isinstance(default, float) or name in ("finger_radius", "time_budget"):
            return float(value) if not isinstance(value, bool) else _fail(where, name, value)
        return str(value)
    except (TypeError, ValueError):
        return _fail(where, name, value)


def _bool(where: str, name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if str(value).strip().lower() in ("1", "true", "yes", "on"):
        return True
    if str(value).strip().lower() in ("0", "false", "no", "off"):
        return False
    return _fail(where, name, value)


def _fail(where: str, name: str, value: Any) -> Any:
    raise GraspkitError(where, f"{name}: cannot use {value!r}")


def paths_of(jobs: Sequence[Job]) -> list[str]:
    return [j.path for j in jobs]


__all__ = ["MESH_SUFFIXES", "Job", "discover", "read_manifest", "unreadable"]
