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
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from graspkit import hierarchy as hier
from graspkit import mesh as meshmod

#: bump when mesh cleaning, normalisation or coarsening changes what they produce
FORMAT = 2


def cache_dir() -> Path:
    """Where cache entries live."""
    if os.environ.get("GRASPKIT_CACHE"):
        return Path(os.environ["GRASPKIT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "graspkit"


def key(path: str | os.PathLike, steps: int, top_faces: int) -> str:
    """Cache key of a mesh file and the hierarchy parameters."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    h.update(f"|{os.path.splitext(str(path))[1].lower()}|steps={steps}|top={top_faces}|format={FORMAT}".encode())
    return h.hexdigest()[:32]


def _save(target: Path, mesh: meshmod.Mesh, hierarchy: hier.Hierarchy) -> None:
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
    meta = {
        "closed": mesh.closed,
        "scale": mesh.scale,
        "notes": list(mesh.notes),
        "hierarchy_notes": list(hierarchy.notes),
        "levels": len(hierarchy.levels),
    }
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _load(target: Path) -> tuple[meshmod.Mesh, hier.Hierarchy]:
    with np.load(target) as z:
        meta = json.loads(z["meta"].tobytes().decode())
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
        return mesh, hier.Hierarchy(tuple(levels), z["center"], tuple(meta["hierarchy_notes"]))


def load_hierarchy(
    path: str | os.PathLike, steps: int, top_faces: int, use_cache: bool = True
) -> tuple[meshmod.Mesh, hier.Hierarchy, dict[str, float | str]]:
    """Mesh and hierarchy for a file, from the cache when possible.

    Also returns {"load_s", "hierarchy_s", "cache"}, the cache status being hit, miss, off or
    unwritable (built but not stored).
    """
    t0 = time.perf_counter()
    target = None
    if use_cache:
        try:
            target = cache_dir() / f"{key(path, steps, top_faces)}.npz"
        except OSError:  # missing, a directory, unreadable: load() below raises the one-line error
            target = None
        if target is not None and target.exists():
            try:
                mesh, hierarchy = _load(target)
                t1 = time.perf_counter()
                return mesh, hierarchy, {"load_s": t1 - t0, "hierarchy_s": 0.0, "cache": "hit"}
            except Exception:  # a damaged entry is rebuilt
                pass
    model = meshmod.load(path)
    t1 = time.perf_counter()
    hierarchy = hier.build(model, steps, top_faces)
    t2 = time.perf_counter()
    status = "off" if not use_cache else "miss"
    if target is not None:
        try:
            _save(target, model, hierarchy)
        except OSError:
            status = "unwritable"
    return model, hierarchy, {"load_s": t1 - t0, "hierarchy_s": t2 - t1, "cache": status}
