"""On-disk cache of loaded meshes and their hierarchies, so a repeated run skips coarsening.

The key is the SHA-256 of the mesh file's bytes with the parameters that shape the hierarchy
(coarsening steps, top faces) and a format version that changes whenever cleaning or coarsening
does. The directory is $GRASPKIT_CACHE, else $XDG_CACHE_HOME/graspkit, else ~/.cache/graspkit.
An unreadable or stale entry is rebuilt, never trusted; entries are written atomically.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from graspkit import hierarchy as hier
from graspkit import mesh as meshmod
from graspkit.files import atomic_write, sweep

#: bump when mesh cleaning, normalisation or coarsening changes what they produce
FORMAT = 4


def cache_dir() -> Path:
    """Where cache entries live."""
    if os.environ.get("GRASPKIT_CACHE"):
        return Path(os.environ["GRASPKIT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "graspkit"


def key(path: str | os.PathLike, steps: int, top_faces: int) -> str:
    """Cache key of a mesh file and the hierarchy parameters; OSError unless a regular file."""
    if not stat.S_ISREG(os.stat(path).st_mode):  # never open a FIFO or a device to hash it
        raise OSError(f"{path}: not a regular file")
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    h.update(f"|{os.path.splitext(str(path))[1].lower()}|steps={steps}|top={top_faces}|format={FORMAT}".encode())
    return h.hexdigest()[:32]


def checksum(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class InvalidEntry(Exception):
    """A cache entry that does not prove it is the entry for this key."""


def _save(target: Path, entry_key: str, mesh: meshmod.Mesh, hierarchy: hier.Hierarchy) -> None:
    arrays: dict[str, np.ndarray] = {
        "vertices": mesh.vertices,
        "faces": mesh.faces,
        "centroid": mesh.centroid,
        "center": hierarchy.center,
        "source_faces": mesh.source_faces if mesh.source_faces is not None else np.arange(len(mesh.faces)),
    }
    for i, lv in enumerate(hierarchy.levels):
        arrays[f"v{i}"], arrays[f"f{i}"] = lv.vertices, lv.faces
        arrays[f"ip{i}"], arrays[f"ix{i}"] = lv.adjacency.indptr, lv.adjacency.indices
    for i, table in enumerate(hierarchy.nearest):
        arrays[f"nn{i}"] = table
    meta = {
        "closed": mesh.closed,
        "scale": mesh.scale,
        "notes": list(mesh.notes),
        "hierarchy_notes": list(hierarchy.notes),
        "levels": len(hierarchy.levels),
        "key": entry_key,
        "checksum": checksum(arrays),
    }
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    target.parent.mkdir(parents=True, exist_ok=True)
    sweep([str(target.parent)])  # what writers killed mid-write left here (a crashed run)
    atomic_write(target, lambda fh: np.savez(fh, **arrays), "wb", private=True)


def _load(target: Path, entry_key: str) -> tuple[meshmod.Mesh, hier.Hierarchy]:
    """The entry's mesh and hierarchy; InvalidEntry unless it records `entry_key`, its payload
    matches its checksum and its indices are in range."""
    if not stat.S_ISREG(os.stat(target).st_mode):
        raise InvalidEntry("not a regular file")
    with np.load(target, allow_pickle=False) as z:
        meta = json.loads(z["meta"].tobytes().decode())
        if meta.get("key") != entry_key:
            raise InvalidEntry("it records another key (another mesh or parameters)")
        payload = {name: z[name] for name in z.files if name != "meta"}
        if meta.get("checksum") != checksum(payload):
            raise InvalidEntry("its payload does not match its checksum")
    z = payload  # every array read (and decompressed) once
    _check_indices(z, int(meta["levels"]))
    mesh = meshmod.Mesh(
        z["vertices"],
        z["faces"],
        bool(meta["closed"]),
        z["centroid"],
        float(meta["scale"]),
        tuple(meta["notes"]),
        z["source_faces"],
    )
    levels = []
    for i in range(int(meta["levels"])):
        v, f = z[f"v{i}"], z[f"f{i}"]
        n = len(f)
        adjacency = sp.csr_matrix((np.ones(len(z[f"ix{i}"])), z[f"ix{i}"], z[f"ip{i}"]), shape=(n, n))
        levels.append(hier.Level(v, f, v[f].mean(axis=1), -meshmod.face_normals(v, f), adjacency))
    nearest = tuple(z[f"nn{i}"] for i in range(int(meta["levels"]) - 1))
    return mesh, hier.Hierarchy(tuple(levels), z["center"], tuple(meta["hierarchy_notes"]), nearest)


def _check_indices(z: dict[str, np.ndarray], levels: int) -> None:
    """Face indices within their vertices, one source face per face, levels complete."""
    if z["faces"].max(initial=-1) >= len(z["vertices"]) or z["faces"].min(initial=0) < 0:
        raise InvalidEntry("face indices outside the vertices")
    if len(z["source_faces"]) != len(z["faces"]):
        raise InvalidEntry("source faces do not match the faces")
    for i in range(levels):
        for part in ("v", "f", "ip", "ix"):
            if f"{part}{i}" not in z:
                raise InvalidEntry(f"level {i} is incomplete")
        if z[f"f{i}"].max(initial=-1) >= len(z[f"v{i}"]) or z[f"f{i}"].min(initial=0) < 0:
            raise InvalidEntry(f"face indices of level {i} outside its vertices")
    for i in range(levels - 1):
        nn = z.get(f"nn{i}")
        if nn is None or nn.ndim != 2 or len(nn) != len(z[f"f{i + 1}"]):
            raise InvalidEntry(f"nearest table of level {i} is missing or has the wrong shape")
        if nn.max(initial=-1) >= len(z[f"f{i}"]) or nn.min(initial=0) < 0:
            raise InvalidEntry(f"nearest table of level {i} refers to faces level {i} lacks")


def load_hierarchy(
    path: str | os.PathLike,
    steps: int,
    top_faces: int,
    use_cache: bool = True,
    on_mesh: Callable[[meshmod.Mesh], None] | None = None,
) -> tuple[meshmod.Mesh, hier.Hierarchy, dict[str, float | str]]:
    """Mesh and hierarchy for a file, from the cache when possible.

    Also returns {"load_s", "hierarchy_s", "cache"}, the cache status being hit, miss, off,
    unwritable (built but not stored) or rebuilt (an entry that did not prove itself was replaced;
    "cache_note" says why). `on_mesh(mesh)` is called when the hierarchy is to be built, before
    it is (e.g. to start work that needs only the mesh meanwhile).
    """
    t0 = time.perf_counter()
    target, note = None, None
    if use_cache:
        try:
            entry_key = key(path, steps, top_faces)
            target = cache_dir() / f"{entry_key}.npz"
        except OSError:  # missing, a directory, unreadable: load() below raises the one-line error
            target = None
        if target is not None and os.path.lexists(target):
            try:
                mesh, hierarchy = _load(target, entry_key)
                t1 = time.perf_counter()
                return mesh, hierarchy, {"load_s": t1 - t0, "hierarchy_s": 0.0, "cache": "hit", "key": entry_key}
            except InvalidEntry as exc:
                note = f"cache entry {target} rebuilt: {exc}"
            except Exception as exc:  # unreadable or damaged: rebuilt, never trusted
                note = f"cache entry {target} rebuilt: unreadable ({type(exc).__name__})"
    model = meshmod.load(path)
    t1 = time.perf_counter()
    if on_mesh is not None:
        on_mesh(model)
    hierarchy = hier.build(model, steps, top_faces)
    t2 = time.perf_counter()
    status = "off" if not use_cache else ("rebuilt" if note else "miss")
    if target is not None:
        try:
            _save(target, entry_key, model, hierarchy)
        except OSError:
            status = "unwritable"
    info: dict[str, float | str] = {"load_s": t1 - t0, "hierarchy_s": t2 - t1, "cache": status}
    if status in ("miss", "rebuilt"):
        info["key"] = entry_key
    if note:
        info["cache_note"] = note
    return model, hierarchy, info


# --------------------------------------------------------------------------- fingertip masks


def _mask_path(entry_key: str, finger: Any) -> Path:
    spec = f"{entry_key}|r={finger.radius!r}|l={finger.length!r}|t={finger.shrink!r}|format={FORMAT}"
    return cache_dir() / f"{entry_key}-tip-{hashlib.sha256(spec.encode()).hexdigest()[:16]}.npz"


def load_masks(entry_key: str, finger: Any, hierarchy: hier.Hierarchy) -> list[np.ndarray] | None:
    """The fingertip masks (one bool array per level) cached for this hierarchy entry and finger
    model, or None when there are none or they do not prove themselves (then they are recomputed)."""
    path = _mask_path(entry_key, finger)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            masks = [z[f"a{i}"] for i in range(len(hierarchy.levels))]
    except Exception:  # missing, unreadable, incomplete: recomputed, never trusted
        return None
    payload = {f"a{i}": m for i, m in enumerate(masks)}
    if meta.get("path") != path.name or meta.get("checksum") != checksum(payload):
        return None
    if [len(m) for m in masks] != hierarchy.faces_per_level or any(m.dtype != np.bool_ for m in masks):
        return None
    return masks


def save_masks(entry_key: str, finger: Any, masks: list[np.ndarray]) -> None:
    """Store fingertip masks beside their hierarchy entry (atomically; a failure only costs time)."""
    path = _mask_path(entry_key, finger)
    arrays = {f"a{i}": np.asarray(m, dtype=np.bool_) for i, m in enumerate(masks)}
    meta = {"path": path.name, "checksum": checksum(arrays)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    try:
        atomic_write(path, lambda fh: np.savez(fh, **arrays), "wb", private=True)
    except OSError:
        pass
