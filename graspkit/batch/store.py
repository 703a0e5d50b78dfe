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
import os
import re
from typing import Any

from graspkit import extras, files
from graspkit.errors import MissingExtra
from graspkit.files import atomic_write
from graspkit.settings import Settings

#: the summary's columns, in order
COLUMNS = ("name", "path", "content_hash", "faces", "status", "error", "Q", "R", "objective", "force_closed",
           "reachable", "evaluations", "seconds", "cpu_seconds", "peak_mb", "worker", "reused", "key", "origin")  # fmt: skip
#: statuses: a result was written / the input or a strategy was rejected / over --timeout /
#: the search process or its worker died more often than the retries allow
OK, FAILED, TIMEOUT, CRASHED = "ok", "failed", "timeout", "crashed"
#: failures a rerun repeats by default (the others are deterministic for the same key)
TRANSIENT = (CRASHED,)


def result_name(path: str) -> str:
    """The stable file name (without suffix) of a mesh's result: stem plus a hash of its path."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", os.path.splitext(os.path.basename(path))[0])[:80] or "mesh"
    return f"{stem}-{hashlib.sha1(os.path.abspath(path).encode()).hexdigest()[:8]}"


def content_hash(path: str) -> str:
    """SHA-256 of a file's bytes (OSError if it cannot be read)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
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

    def create(self) -> Store:
        for d in (self.out, self.results, self.failures):
            os.makedirs(d, exist_ok=True)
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
            doc = _read(record_path)
            info = (doc or {}).get("batch")
            if not isinstance(info, dict):
                continue
            try:
                st = os.stat(path)
                same_file = (info.get("size"), info.get("mtime_ns")) == (st.st_size, st.st_mtime_ns)
                digest = info["content_hash"] if same_file else content_hash(path)
            except OSError:
                return None
            if info.get("key") != key(digest, settings):
                continue
            if is_result:
                return {**row_of_result(doc), "reused": True}
            if retry_failed or info.get("status") in TRANSIENT:
                return None
            if info.get("status") == TIMEOUT and (timeout is None or timeout > float(info.get("timeout") or 0)):
                return None
            return {**info["row"], "reused": True}
        return None

    def write_failure(self, name: str, row: dict[str, Any], info: dict[str, Any]) -> None:
        """Remember why a mesh failed (so a rerun can skip a deterministic failure)."""
        doc = {"batch": {**info, "status": row["status"], "row": row}}
        atomic_write(self.failure_path(name), lambda fh: fh.write(json.dumps(doc, indent=1) + "\n"))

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


def _read(path: str) -> dict[str, Any] | None:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def row_of_result(doc: dict[str, Any]) -> dict[str, Any]:
    """The summary row of a batch result document."""
    g, info = doc["grasp"], doc["batch"]
    return {
        "name": info["name"], "path": info["path"], "content_hash": info["content_hash"],
        "faces": doc["mesh"]["faces_per_level"][0], "status": OK, "error": "", "Q": g["quality"],
        "R": g["reachability"], "objective": g["objective"], "force_closed": g["force_closed"],
        "reachable": g["reachable"], "evaluations": doc["evaluations"], "seconds": info["seconds"],
        "cpu_seconds": info.get("cpu_seconds"), "peak_mb": info.get("peak_mb"),
        "worker": info["worker"], "reused": False, "key": info["key"], "origin": info.get("origin", ""),
    }  # fmt: skip


__all__ = ["COLUMNS", "CRASHED", "FAILED", "OK", "TIMEOUT", "Store", "content_hash", "key", "result_name"]
