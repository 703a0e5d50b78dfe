"""On-disk cache of loaded meshes and their hierarchies, so a repeated run skips coarsening.

The key is the SHA-256 of the mesh file's bytes with the parameters that shape the hierarchy
(coarsening steps, top faces) and a format version that changes whenever cleaning or coarsening
does. The directory is $GRASPKIT_CACHE, else $XDG_CACHE_HOME/graspkit, else ~/.cache/graspkit.
An unreadable or stale entry is rebuilt, never trusted; entries are written atomically.

An entry file is ``graspkit-cache/1``, one JSON header line (the entry's record, each array's
dtype and shape, the size and SHA-256 of what follows), then an uncompressed .npz. A reader
checks the size and the SHA-256 of the stored bytes before it decompresses anything, caps each
member at its declared shape, then checks every array against what a build gives (`check_entry`:
shapes, dtypes, finite values, index ranges, the centre of mass) and rebuilds, saying why, when
anything fails.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import stat
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from graspkit import hierarchy as hier
from graspkit import mesh as meshmod
from graspkit.errors import GraspkitError
from graspkit.files import atomic_write, sweep

#: bump when mesh cleaning, normalisation or coarsening changes what they produce, or the entry format
FORMAT = 7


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


#: the first line of an entry file
MAGIC = b"graspkit-cache/1\n"
#: the longest header line read (bytes)
MAX_HEADER = 1 << 20
#: bytes an .npy member may hold beyond its data (its own header)
NPY_SLACK = 4096
#: the dtypes an entry's arrays may have
DTYPES = frozenset({"<f8", "<i8", "<i4", "|b1", "|u1"})


def write_entry(target: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write an entry atomically: `MAGIC`, one JSON header line, then an uncompressed .npz.

    The header records `meta`, every member's dtype and shape, the npz's size and its SHA-256,
    so a reader can check the stored bytes before decompressing anything (`read_entry`).
    """
    arrays = {name: np.ascontiguousarray(a) for name, a in arrays.items()}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    body = buf.getvalue()
    header = {
        "meta": meta,
        "members": {name: [a.dtype.str, list(a.shape)] for name, a in arrays.items()},
        "size": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
    }
    line = json.dumps(header, separators=(",", ":")).encode() + b"\n"

    def write(fh: Any) -> None:
        fh.write(MAGIC)
        fh.write(line)
        fh.write(body)

    atomic_write(target, write, "wb", private=True, own=True)


def read_entry(target: str | os.PathLike, max_bytes: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """An entry's `meta` and arrays; InvalidEntry unless it is a regular file of at most
    `max_bytes` whose stored bytes match the SHA-256 its header records (checked before anything
    is decompressed) and whose members are exactly the declared arrays (each member's declared
    uncompressed size capped by its declared dtype and shape)."""
    st = os.lstat(target)
    if not stat.S_ISREG(st.st_mode):
        raise InvalidEntry("not a regular file")
    if st.st_size > max_bytes:
        raise InvalidEntry(f"{st.st_size} bytes, more than the {max_bytes} an entry for this mesh may have")
    with open(target, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise InvalidEntry("not a graspkit cache entry (no header)")
        line = fh.readline(MAX_HEADER)
        body = fh.read(max_bytes + 1)
    try:
        header = json.loads(line)
        meta, members, size, digest = header["meta"], header["members"], header["size"], header["sha256"]
    except (ValueError, KeyError, TypeError, RecursionError):
        raise InvalidEntry("its header is damaged") from None
    if not isinstance(meta, dict) or not isinstance(members, dict) or len(body) != size:
        raise InvalidEntry("its header does not describe its contents (damaged or cut short)")
    if hashlib.sha256(body).hexdigest() != digest:
        raise InvalidEntry("its stored bytes do not match their checksum (damaged)")
    declared = 0
    for name, spec in members.items():
        if not (isinstance(spec, list) and len(spec) == 2 and spec[0] in DTYPES and isinstance(spec[1], list)
                and all(isinstance(d, int) and 0 <= d < 1 << 40 for d in spec[1])):  # fmt: skip
            raise InvalidEntry(f"member {name!r} is declared with a bad dtype or shape")
        declared += int(np.prod(spec[1], dtype=np.int64)) * np.dtype(spec[0]).itemsize
    if declared > max_bytes:
        raise InvalidEntry(f"it declares {declared} bytes of arrays, more than {max_bytes}")
    with zipfile.ZipFile(io.BytesIO(body)) as zf:
        infos = {i.filename: i for i in zf.infolist()}
        if set(infos) != {f"{n}.npy" for n in members}:
            raise InvalidEntry("its members are not the declared arrays")
        arrays = {}
        for name, (dtype, shape) in members.items():
            want = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
            if infos[f"{name}.npy"].file_size > want + NPY_SLACK:  # checked before inflating it
                raise InvalidEntry(f"member {name!r} is larger than its declared shape")
            with zf.open(infos[f"{name}.npy"]) as member:
                a = np.lib.format.read_array(member, allow_pickle=False)
            if a.dtype.str != dtype or list(a.shape) != shape:
                raise InvalidEntry(f"member {name!r} is not the declared {dtype} {shape}")
            arrays[name] = a
    return meta, arrays


def entry_cap(source_bytes: int) -> int:
    """The most bytes an entry for a mesh file of `source_bytes` bytes may have: a hierarchy
    stores about 300 bytes per input face and a face takes at least 12 bytes in any format."""
    return 64 * (1 << 20) + 64 * int(source_bytes)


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
    arrays = {n: np.asarray(a, dtype=np.int64 if a.dtype.kind in "iu" else a.dtype) for n, a in arrays.items()}
    meta = {
        "closed": mesh.closed,
        "scale": mesh.scale,
        "notes": list(mesh.notes),
        "hierarchy_notes": list(hierarchy.notes),
        "levels": len(hierarchy.levels),
        "key": entry_key,
        "checksum": checksum(arrays),
        "union_center": mesh.center is not None,
    }
    target.parent.mkdir(parents=True, exist_ok=True)
    sweep([str(target.parent)])  # what writers killed mid-write left here (a crashed run)
    write_entry(target, arrays, meta)


def _load(target: Path, entry_key: str, steps: int, max_bytes: int) -> tuple[meshmod.Mesh, hier.Hierarchy]:
    """The entry's mesh and hierarchy; InvalidEntry unless it records `entry_key`, its bytes and
    payload match their checksums and every array is what a build gives (`check_entry`)."""
    meta, z = read_entry(target, max_bytes)
    if meta.get("key") != entry_key:
        raise InvalidEntry("it records another key (another mesh or parameters)")
    if meta.get("checksum") != checksum(z):
        raise InvalidEntry("its payload does not match its checksum")
    check_entry(meta, z, steps)
    levels_n = int(meta["levels"])
    edges = meshmod.edge_ids(z["faces"])
    if meshmod.is_closed(z["faces"], edges) != bool(meta["closed"]):
        raise InvalidEntry("its closed flag is not its faces'")
    union = None  # intersecting closed components: recomputed, and the entry's word on them not trusted
    if bool(meta["closed"]):
        union = meshmod.union_center_of_mass(
            z["vertices"], z["faces"], meshmod.nesting(z["vertices"], z["faces"], edges)
        )
    if meta.get("union_center") is True and union is None:
        raise InvalidEntry("it records intersecting components the mesh does not have")
    if meta.get("union_center") is not True and union is not None:
        raise InvalidEntry("it does not record the intersecting components the mesh has")
    mesh = meshmod.Mesh(
        z["vertices"],
        z["faces"],
        bool(meta["closed"]),
        z["centroid"],
        float(meta["scale"]),
        tuple(meta["notes"]),
        z["source_faces"],
        union,
    )
    want = mesh.center_of_mass  # what `hierarchy.build` stores
    if not np.allclose(z["center"], want, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(mesh.vertices).max()))):
        raise InvalidEntry("its centre of mass is not the mesh's")
    levels = []
    for i in range(levels_n):
        v, f = z[f"v{i}"], z[f"f{i}"]
        n = len(f)
        adjacency = sp.csr_matrix((np.ones(len(z[f"ix{i}"])), z[f"ix{i}"], z[f"ip{i}"]), shape=(n, n))
        levels.append(hier.Level(v, f, v[f].mean(axis=1), -meshmod.face_normals(v, f), adjacency))
    nearest = tuple(z[f"nn{i}"] for i in range(levels_n - 1))
    return mesh, hier.Hierarchy(tuple(levels), z["center"], tuple(meta["hierarchy_notes"]), nearest)


def _shape(z: dict[str, np.ndarray], name: str, kind: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """Array `name` of `z`, checked: present, of dtype kind `kind` ('f' finite floats, 'i'
    integers) and of `shape` (None: any length)."""
    a = z.get(name)
    if a is None:
        raise InvalidEntry(f"{name} is missing")
    if (
        a.dtype.kind != kind
        or a.ndim != len(shape)
        or any(w is not None and w != d for w, d in zip(shape, a.shape, strict=True))
    ):
        raise InvalidEntry(f"{name} has dtype {a.dtype} and shape {a.shape}, not what a build stores")
    if kind == "f" and not np.all(np.isfinite(a)):
        raise InvalidEntry(f"{name} holds NaN or infinite values")
    return a


def _indices(a: np.ndarray, bound: int, what: str) -> None:
    if len(a) and (a.min() < 0 or a.max() >= bound):
        raise InvalidEntry(f"{what} outside 0..{bound - 1}")


def check_entry(meta: dict[str, Any], z: dict[str, np.ndarray], steps: int) -> None:
    """InvalidEntry unless the arrays and `meta` are a mesh and hierarchy a build could give:
    dtypes and shapes, finite coordinates, a positive finite scale, indices in range, 1 to
    `steps` + 1 levels with fewer faces each, level 0 the mesh itself and a valid adjacency per
    level (`_load` then checks the centre of mass against the mesh's own)."""
    try:
        levels, scale, closed = meta["levels"], meta["scale"], meta["closed"]
        notes, hnotes = meta["notes"], meta["hierarchy_notes"]
    except KeyError as exc:
        raise InvalidEntry(f"its record lacks {exc}") from None
    if isinstance(levels, bool) or not isinstance(levels, int) or not 1 <= levels <= steps + 1:
        raise InvalidEntry(f"{levels!r} levels for {steps} coarsening steps")
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not (math.isfinite(scale) and scale > 0):
        raise InvalidEntry(f"scale {scale!r} is not a positive finite number")
    if not isinstance(closed, bool) or not all(isinstance(n, str) for n in (*notes, *hnotes)):
        raise InvalidEntry("its record is damaged (closed flag or notes)")
    v = _shape(z, "vertices", "f", (None, 3))
    f = _shape(z, "faces", "i", (None, 3))
    _shape(z, "centroid", "f", (3,))
    _shape(z, "center", "f", (3,))
    src = _shape(z, "source_faces", "i", (len(f),))
    if not len(f):
        raise InvalidEntry("it has no faces")
    _indices(f, len(v), "face indices")
    if len(src) and (src.min() < 0 or len(np.unique(src)) != len(src)):
        raise InvalidEntry("source face indices are negative or repeated")
    previous = None
    for i in range(levels):
        vi = _shape(z, f"v{i}", "f", (None, 3))
        fi = _shape(z, f"f{i}", "i", (None, 3))
        n = len(fi)
        if i == 0 and not (np.array_equal(vi, v) and np.array_equal(fi, f)):
            raise InvalidEntry("level 0 is not the mesh")
        if previous is not None and not 0 < n < previous:
            raise InvalidEntry(f"level {i} has {n} faces, not fewer than level {i - 1}'s {previous}")
        _indices(fi, len(vi), f"face indices of level {i}")
        ip = _shape(z, f"ip{i}", "i", (n + 1,))
        ix = _shape(z, f"ix{i}", "i", (None,))
        if ip[0] != 0 or ip[-1] != len(ix) or np.any(np.diff(ip) < 0):
            raise InvalidEntry(f"adjacency of level {i} is not a valid sparse matrix")
        _indices(ix, n, f"adjacency of level {i}")
        if i:
            nn = _shape(z, f"nn{i - 1}", "i", (n, None))
            _indices(nn.ravel(), previous, f"nearest table of level {i - 1}")
        previous = n
    if f"nn{levels - 1}" in z or f"v{levels}" in z:
        raise InvalidEntry("it holds more levels than it records")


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
                mesh, hierarchy = _load(target, entry_key, steps, entry_cap(os.stat(path).st_size))
                t1 = time.perf_counter()
                return mesh, hierarchy, {"load_s": t1 - t0, "hierarchy_s": 0.0, "cache": "hit", "key": entry_key}
            except InvalidEntry as exc:
                note = f"cache entry {target} rebuilt: {exc}"
            except Exception as exc:  # unreadable or damaged: rebuilt, never trusted
                note = f"cache entry {target} rebuilt: unreadable ({type(exc).__name__})"
    try:
        model = meshmod.load(path)
    except (MemoryError, ImportError) as exc:
        if not _out_of_memory(exc):
            raise
        raise GraspkitError(os.fspath(path), f"out of memory loading the mesh ({_memory_limit()})") from None
    t1 = time.perf_counter()
    if on_mesh is not None:
        on_mesh(model)
    try:
        hierarchy = hier.build(model, steps, top_faces)
    except (MemoryError, ImportError) as exc:
        if not _out_of_memory(exc):
            raise
        raise GraspkitError(
            os.fspath(path), f"out of memory building the hierarchy ({len(model.faces)} faces; {_memory_limit()})"
        ) from None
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


def _out_of_memory(exc: BaseException) -> bool:
    """Whether `exc` is memory running out: a MemoryError, or a native library (Open3D) that
    could not be mapped into a capped address space."""
    if isinstance(exc, MemoryError):
        return True
    text = str(exc).lower()
    return isinstance(exc, ImportError) and ("failed to map segment" in text or "cannot allocate memory" in text)


def _memory_limit() -> str:
    """The address-space limit in words, for an out-of-memory message."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError):
        return "free some memory or use a smaller mesh"
    if soft == resource.RLIM_INFINITY:
        return "free some memory or use a smaller mesh"
    return f"address space limited to {soft / 2**20:.0f} MiB (ulimit -v); raise it or use a smaller mesh"


# --------------------------------------------------------------------------- fingertip masks


def _mask_path(entry_key: str, finger: Any) -> Path:
    spec = f"{entry_key}|r={finger.radius!r}|l={finger.length!r}|t={finger.shrink!r}|format={FORMAT}"
    return cache_dir() / f"{entry_key}-tip-{hashlib.sha256(spec.encode()).hexdigest()[:16]}.npz"


def load_masks(entry_key: str, finger: Any, hierarchy: hier.Hierarchy) -> list[np.ndarray] | None:
    """The fingertip masks (one bool array per level) cached for this hierarchy entry and finger
    model, or None when there are none or they do not prove themselves (then they are recomputed)."""
    path = _mask_path(entry_key, finger)
    want = hierarchy.faces_per_level
    try:
        meta, arrays = read_entry(path, (1 << 20) + 2 * sum(want))
    except Exception:  # missing, unreadable, incomplete, too large: recomputed, never trusted
        return None
    masks = [arrays.get(f"a{i}") for i in range(len(want))]
    if len(arrays) != len(want) or any(m is None or m.dtype != np.bool_ for m in masks):
        return None
    if meta.get("path") != path.name or meta.get("checksum") != checksum(arrays):
        return None
    if [len(m) for m in masks] != want or any(m.ndim != 1 for m in masks):
        return None
    return masks


def save_masks(entry_key: str, finger: Any, masks: list[np.ndarray]) -> None:
    """Store fingertip masks beside their hierarchy entry (atomically; a failure only costs time)."""
    path = _mask_path(entry_key, finger)
    arrays = {f"a{i}": np.asarray(m, dtype=np.bool_) for i, m in enumerate(masks)}
    meta = {"path": path.name, "checksum": checksum(arrays)}
    try:
        write_entry(path, arrays, meta)
    except OSError:
        pass
