"""The batch's output directory: one result per mesh, failure records and the summary table.

Layout of ``DIR``: ``results/<name>.json`` (the `graspkit.result/1` document with a ``batch``
section), ``failures/<name>.json`` (why a mesh failed), ``summary.csv`` (and ``summary.parquet``
when pyarrow is installed). ``<name>`` is ``<file stem>-<8 hex of the absolute path>``, stable
across runs. The idempotency key is the mesh file's content hash with every setting that changes
a result (all `Settings` fields but ``workers`` and ``cache``) and graspkit's version: a result
with the same key is reused, a changed file or parameter reruns that mesh.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import stat
from typing import Any

from graspkit import extras, files
from graspkit.errors import GraspkitError, MissingExtra
from graspkit.files import atomic_write
from graspkit.settings import Settings

#: the summary's columns, in order
COLUMNS = ("name", "path", "content_hash", "faces", "status", "error", "Q", "R", "objective", "force_closed",
           "reachable", "evaluations", "seconds", "cpu_seconds", "peak_mb", "worker", "reused", "key", "origin")  # fmt: skip
#: statuses: a result was written / a result was written but its best grasp is not force-closed and
#: reachable (the mesh admits none the search found, e.g. a flat patch) / the input or a strategy was
#: rejected / over --timeout / the search process or its worker died more often than the retries allow
OK, NO_GRASP, FAILED, TIMEOUT, CRASHED = "ok", "no-grasp", "failed", "timeout", "crashed"
#: statuses whose mesh has a result document in results/
WITH_RESULT = (OK, NO_GRASP)
#: the largest record file read back (bytes): anything bigger was not written by graspkit
RECORD_BYTES = 64 << 20
#: failures a rerun repeats by default (the others are deterministic for the same key)
TRANSIENT = (CRASHED,)


def result_name(path: str) -> str:
    """The stable file name (without suffix) of a mesh's result: stem plus a hash of its path."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", os.path.splitext(os.path.basename(path))[0])[:80] or "mesh"
    return f"{stem}-{hashlib.sha1(os.path.abspath(path).encode()).hexdigest()[:8]}"


def content_hash(path: str) -> str:
    """SHA-256 of a file's bytes (OSError if it cannot be read)."""
    h = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # a FIFO or device would never end
            raise OSError(f"{path} is not a regular file")
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def params_of(settings: Settings) -> dict[str, Any]:
    """The settings that decide a result (what the key covers), as plain JSON values."""
    from graspkit import __version__

    d = settings.to_dict()
    for name in ("workers", "cache"):
        d.pop(name)
    d["version"] = __version__
    return d


def key(digest: str, settings: Settings) -> str:
    """The idempotency key: content hash + result-deciding settings."""
    text = json.dumps({"content": digest, "params": params_of(settings)}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class Store:
    """The output directory of a batch."""

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = os.path.abspath(os.fspath(out))
        self.results = os.path.join(self.out, "results")
        self.failures = os.path.join(self.out, "failures")
        #: record files found damaged or foreign by `previous` (their meshes are recomputed)
        self.damaged: list[str] = []

    def create(self) -> Store:
        """Make DIR, results/ and failures/; GraspkitError naming DIR when they cannot be made or written."""
        for d in (self.out, self.results, self.failures):
            if os.path.lexists(d) and not os.path.isdir(d):
                raise GraspkitError(d, "exists and is not a directory")
            if not os.path.isdir(d):
                try:
                    os.makedirs(d)
                except OSError as exc:
                    raise GraspkitError(d, f"cannot create the output directory ({exc.strerror or exc})") from None
            probe = os.path.join(d, files.temp_prefix() + "probe")
            try:  # os.access alone does not see a read-only file system, nor what root may not write
                os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
                os.unlink(probe)
            except OSError as exc:
                raise GraspkitError(d, f"the output directory is not writable ({exc.strerror or exc})") from None
        return self

    def sweep(self, pid: int | None = None, now: float | None = None) -> list[str]:
        """Remove abandoned temporary files in DIR, results/ and failures/ (`files.sweep`)."""
        return files.sweep((self.out, self.results, self.failures), pid, now)

    def result_path(self, name: str) -> str:
        return os.path.join(self.results, name + ".json")

    def failure_path(self, name: str) -> str:
        return os.path.join(self.failures, name + ".json")

    def previous(self, name: str, path: str, settings: Settings, timeout: float | None,
                 retry_failed: bool) -> dict[str, Any] | None:  # fmt: skip
        """The summary row of a reusable earlier outcome of this mesh and key, else None.

        The mesh is hashed only when its size or mtime differ from what the record saw.
        """
        for record_path, is_result in ((self.result_path(name), True), (self.failure_path(name), False)):
            if not os.path.lexists(record_path):
                continue
            doc = _read(record_path, is_result)
            info = (doc or {}).get("batch")
            row = _reusable(doc, is_result)
            if not isinstance(info, dict) or row is None:
                self.damaged.append(record_path)
                continue
            try:
                st = os.stat(path)
                same_file = (info.get("size"), info.get("mtime_ns")) == (st.st_size, st.st_mtime_ns)
                digest = info.get("content_hash") if same_file else content_hash(path)
            except OSError:
                return None
            if not isinstance(digest, str):
                self.damaged.append(record_path)
                continue
            if info.get("key") != key(digest, settings):
                continue
            if is_result:
                return {**row, "reused": True}
            if retry_failed or info.get("status") in TRANSIENT:
                return None
            if info.get("status") == TIMEOUT and (timeout is None or timeout > _number(info.get("timeout"))):
                return None
            return {**row, "reused": True}
        return None

    def write_failure(self, name: str, row: dict[str, Any], info: dict[str, Any]) -> None:
        """Remember why a mesh failed (so a rerun can skip a deterministic failure)."""
        doc = {"batch": {**info, "status": row["status"], "row": row}}
        atomic_write(self.failure_path(name), lambda fh: fh.write(json.dumps(doc, indent=1) + "\n"), own=True)

    def clear_failure(self, name: str) -> None:
        try:
            os.unlink(self.failure_path(name))
        except FileNotFoundError:
            pass

    def write_summary(self, rows: list[dict[str, Any]]) -> list[str]:
        """summary.csv (and summary.parquet with pyarrow), each written atomically; the paths written."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: _cell(row.get(c)) for c in COLUMNS})
        target = os.path.join(self.out, "summary.csv")
        atomic_write(target, lambda fh: fh.write(buf.getvalue()))
        written = [target]
        try:  # summary.parquet only with the parquet extra
            pa = extras.require("pyarrow", "parquet", "summary.parquet")
            pq = extras.require("pyarrow.parquet", "parquet", "summary.parquet")
        except MissingExtra:
            return written
        table = pa.table({c: [row.get(c) for row in rows] for c in COLUMNS})
        parquet = os.path.join(self.out, "summary.parquet")
        atomic_write(parquet, lambda fh: pq.write_table(table, fh), mode="wb")
        return [*written, parquet]


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return value


def _read(path: str, is_result: bool = False) -> dict[str, Any] | None:
    """The record in `path`, or None when it is not one graspkit could have written.

    A result goes through `graspkit.result.read_document` (validated against ``graspkit.result/1``).
    Any record is read only when it is a regular file (a FIFO or a link to /dev/zero left in DIR is
    never opened blocking, nor read past `RECORD_BYTES`); deep nesting, huge integers and NaN are refused.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > RECORD_BYTES:
            return None
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(RECORD_BYTES + 1)
    except OSError:
        return None
    finally:
        os.close(fd)
    if is_result:
        from graspkit.result import parse_document

        try:
            return parse_document(data, path)
        except GraspkitError:
            return None
    try:
        doc = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, RecursionError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number graspkit writes")


def _number(value: Any) -> float:
    """A finite number read from a record (ValueError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"not a finite number: {value!r}")
    return float(value)


def _reusable(doc: dict[str, Any] | None, is_result: bool) -> dict[str, Any] | None:
    """The summary row a record stands for, or None when the record is damaged (the mesh is recomputed)."""
    if doc is None:
        return None
    try:
        if is_result:
            return row_of_result(doc)
        info = doc["batch"]
        row = dict(info["row"])
        if row.get("status") not in (FAILED, TIMEOUT, CRASHED) or not isinstance(row.get("error"), str):
            return None
        if info.get("status") == TIMEOUT:
            _number(info.get("timeout"))
        return row
    except (KeyError, TypeError, ValueError, IndexError, AttributeError):
        return None


def row_of_result(doc: dict[str, Any]) -> dict[str, Any]:
    """The summary row of a batch result document (KeyError, TypeError or ValueError if it is damaged)."""
    from graspkit.result import no_grasp_reason

    g, info = doc["grasp"], doc["batch"]
    reason = no_grasp_reason(doc)
    status, error = (OK, "") if reason is None else (NO_GRASP, reason)
    for k in ("quality", "reachability", "objective"):
        _number(g[k])
    for k in ("name", "path", "content_hash", "key", "worker"):
        if not isinstance(info[k], str):
            raise TypeError(k)
    faces = doc["mesh"]["faces_per_level"][0]
    if isinstance(faces, bool) or not isinstance(faces, int) or faces < 1:
        raise ValueError("faces")
    return {
        "name": info["name"], "path": info["path"], "content_hash": info["content_hash"],
        "faces": faces, "status": status, "error": error, "Q": g["quality"],
        "R": g["reachability"], "objective": g["objective"], "force_closed": g["force_closed"],
        "reachable": g["reachable"], "evaluations": doc["evaluations"], "seconds": info["seconds"],
        "cpu_seconds": info.get("cpu_seconds"), "peak_mb": info.get("peak_mb"),
        "worker": info["worker"], "reused": False, "key": info["key"], "origin": info.get("origin", ""),
    }  # fmt: skip


__all__ = ["COLUMNS", "CRASHED", "FAILED", "NO_GRASP", "OK", "TIMEOUT", "Store", "content_hash", "key", "result_name"]
