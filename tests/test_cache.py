"""The on-disk hierarchy cache returns exactly what a fresh build gives."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from graspkit import cache, files
from graspkit.shapes import bean, write_off


def test_miss_then_hit_gives_identical_mesh_and_levels(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    path = tmp_path / "b.off"
    write_off(str(path), *bean(3))
    m1, h1, s1 = cache.load_hierarchy(path, 2, 100)
    m2, h2, s2 = cache.load_hierarchy(path, 2, 100)
    assert s1["cache"] == "miss" and s2["cache"] == "hit"
    assert np.array_equal(m1.vertices, m2.vertices) and np.array_equal(m1.faces, m2.faces)
    assert m1.scale == m2.scale and m1.closed == m2.closed and m1.notes == m2.notes
    assert np.array_equal(m1.source_faces, m2.source_faces) and np.array_equal(h1.center, h2.center)
    for a, b in zip(h1.levels, h2.levels, strict=True):
        assert np.array_equal(a.faces, b.faces) and np.array_equal(a.midpoints, b.midpoints)
        assert np.array_equal(a.normals, b.normals) and (a.adjacency != b.adjacency).nnz == 0
    # other parameters or other content: another entry
    assert cache.load_hierarchy(path, 1, 100)[2]["cache"] == "miss"
    write_off(str(path), *bean(2))
    assert cache.load_hierarchy(path, 2, 100)[2]["cache"] == "miss"


def test_damaged_entry_is_rebuilt_and_cache_can_be_off(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    path = tmp_path / "b.off"
    write_off(str(path), *bean(2))
    cache.load_hierarchy(path, 1, 100)
    entry = next((tmp_path / "c").glob("*.npz"))
    entry.write_bytes(b"garbage")
    m, h, status = cache.load_hierarchy(path, 1, 100)
    assert status["cache"] == "rebuilt" and "not a graspkit cache entry" in status["cache_note"] and len(h.levels) == 2
    assert cache.load_hierarchy(path, 1, 100, use_cache=False)[2]["cache"] == "off"


def test_an_entry_must_prove_its_key_and_payload(tmp_path, monkeypatch):
    """Another mesh's entry under this key, or an altered one, is rebuilt with a note, never used."""
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    a, b = tmp_path / "a.off", tmp_path / "b.off"
    write_off(str(a), *bean(3))
    write_off(str(b), *bean(2))
    cache.load_hierarchy(a, 1, 100)
    cache.load_hierarchy(b, 1, 100)
    entry_a = tmp_path / "c" / f"{cache.key(a, 1, 100)}.npz"
    entry_b = tmp_path / "c" / f"{cache.key(b, 1, 100)}.npz"
    entry_a.write_bytes(entry_b.read_bytes())  # b's entry copied under a's key
    m, h, status = cache.load_hierarchy(a, 1, 100)
    assert status["cache"] == "rebuilt" and "another key" in status["cache_note"]
    assert len(m.faces) == len(bean(3)[1])  # a's own mesh, not b's
    assert cache.load_hierarchy(a, 1, 100)[2]["cache"] == "hit"  # and the rebuilt entry proves itself

    meta, arrays = cache.read_entry(entry_a, 1 << 30)  # alter the payload (face winding), keep key and checksum
    arrays["f0"] = arrays["f0"][:, ::-1].copy()
    cache.write_entry(entry_a, arrays, meta)
    status = cache.load_hierarchy(a, 1, 100)[2]
    assert status["cache"] == "rebuilt" and "checksum" in status["cache_note"]


def test_a_fifo_is_neither_hashed_nor_read_from_the_cache(tmp_path, monkeypatch):
    import os

    import pytest

    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    fifo = tmp_path / "mesh.off"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match="not a regular file"):
        cache.key(fifo, 1, 100)
    path = tmp_path / "b.off"
    write_off(str(path), *bean(2))
    (tmp_path / "c").mkdir()
    os.mkfifo(tmp_path / "c" / f"{cache.key(path, 1, 100)}.npz")
    status = cache.load_hierarchy(path, 1, 100)[2]
    assert status["cache"] == "rebuilt" and "not a regular file" in status["cache_note"]


def test_fingertip_masks_are_cached_per_finger_model(tmp_path, monkeypatch):
    import graspkit
    from graspkit import collision
    from graspkit.shapes import bean, write_off

    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    path = tmp_path / "bean.off"
    write_off(str(path), *bean(3))
    fast = {"levels": 2, "beam": 1}
    first = graspkit.synthesize(path, **fast)
    second = graspkit.synthesize(path, **fast)
    assert (first.doc["timings"]["collision_cache"], second.doc["timings"]["collision_cache"]) == ("computed", "hit")
    assert second.doc["grasp"] == first.doc["grasp"] and second.doc["collision"]["infeasible_faces_per_level"] == \
        first.doc["collision"]["infeasible_faces_per_level"]  # fmt: skip
    other = graspkit.synthesize(path, finger_radius=0.2 * first.doc["mesh"]["normalization"]["scale"], **fast)
    assert other.doc["timings"]["collision_cache"] == "computed"  # another finger model, other masks
    # the cached masks are exactly what the fcl checks compute
    m, h, info = cache.load_hierarchy(str(path), 2, 100)
    finger = collision.Fingertip(collision.DEFAULT_RADIUS)
    masks = cache.load_masks(info["key"], finger, h)
    fresh = collision.level_masks(h, finger).allowed
    assert masks is not None and all(np.array_equal(a, b) for a, b in zip(masks, fresh, strict=True))
    # damaged or foreign mask files are recomputed, never trusted
    tips = sorted((tmp_path / "c").glob("*-tip-*.npz"))
    assert len(tips) == 2
    for tip in tips:
        tip.write_bytes(tip.read_bytes()[:100])
    again = graspkit.synthesize(path, **fast)
    assert again.doc["timings"]["collision_cache"] == "computed" and again.doc["grasp"] == first.doc["grasp"]
    assert cache.load_masks(info["key"], finger, h) is not None  # rewritten whole


def test_a_crashed_writers_temporary_file_is_swept_from_the_cache(tmp_path, monkeypatch):
    """A run killed while writing an entry leaves `.graspkit-<pid>@<host>~...`; the next write
    in that directory removes it, and never a live process's."""
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    (tmp_path / "c").mkdir()
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    dead = tmp_path / "c" / f"{files.temp_prefix(proc.pid)}abcd.npz"
    live = tmp_path / "c" / f"{files.temp_prefix()}efgh.npz"
    for p in (dead, live):
        p.write_bytes(b"half an entry")
    path = tmp_path / "b.off"
    write_off(str(path), *bean(2))
    assert cache.load_hierarchy(path, 1, 100)[2]["cache"] == "miss"
    assert not dead.exists() and live.exists()


# ---------------------------------------------------------------- crafted entries


@pytest.fixture
def entry(tmp_path, monkeypatch):
    """A real mesh with a real cache entry: (mesh path, entry path)."""
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    path = tmp_path / "b.off"
    write_off(str(path), *bean(3))
    assert cache.load_hierarchy(path, 2, 100)[2]["cache"] == "miss"
    return path, tmp_path / "c" / f"{cache.key(path, 2, 100)}.npz"


def _craft(target, edit) -> None:
    """Rewrite the entry with `edit(meta, arrays)` applied and every checksum made to match, as a
    crafted entry would."""
    meta, arrays = cache.read_entry(target, 1 << 30)
    edit(meta, arrays)
    meta["checksum"] = cache.checksum(arrays)
    cache.write_entry(target, arrays, meta)


def _set(name, index, value):
    def edit(meta, arrays):
        arrays[name] = arrays[name].copy()
        arrays[name].flat[index] = value

    return edit


def _meta(name, value):
    return lambda meta, arrays: meta.__setitem__(name, value)


def _move_centre(meta, arrays):
    arrays["center"] = arrays["center"] + 0.05


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (_set("ix0", 0, 10**6), "adjacency of level 0 outside"),
        (_set("ip1", 1, -3), "adjacency of level 1 is not a valid sparse matrix"),
        (_meta("levels", 0), "0 levels for 2 coarsening steps"),
        (_meta("levels", 9), "9 levels"),
        (_meta("scale", float("nan")), "scale nan is not a positive finite number"),
        (_meta("scale", 0.0), "scale 0.0 is not a positive finite number"),
        (_set("faces", 0, 10**6), "face indices outside"),
        (_set("f1", 0, -1), "face indices of level 1 outside"),
        (_set("source_faces", 1, 0), "source face indices are negative or repeated"),
        (_set("nn0", 0, 10**7), "nearest table of level 0 outside"),
        (_set("v1", 0, float("nan")), "v1 holds NaN"),
        (_move_centre, "centre of mass is not the mesh's"),
        (lambda meta, arrays: arrays.pop("ip1"), "ip1 is missing"),
        (
            lambda meta, arrays: arrays.__setitem__("vertices", arrays["vertices"].astype(np.int64)),
            "vertices has dtype int64",
        ),
    ],
)
def test_crafted_entries_are_rebuilt_with_the_reason(entry, edit, reason):
    path, target = entry
    fresh_mesh, fresh, _ = cache.load_hierarchy(path, 2, 100, use_cache=False)
    _craft(target, edit)
    mesh, h, status = cache.load_hierarchy(path, 2, 100)
    assert status["cache"] == "rebuilt" and reason in status["cache_note"], status
    assert "\n" not in status["cache_note"]
    assert np.array_equal(h.center, fresh.center) and h.faces_per_level == fresh.faces_per_level
    assert np.array_equal(mesh.source_faces, fresh_mesh.source_faces)
    assert cache.load_hierarchy(path, 2, 100)[2]["cache"] == "hit"  # the rebuilt entry proves itself


def _bomb(size: int) -> bytes:
    """An .npz whose one member inflates to `size` bytes of zeros (a few hundred KB stored)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf, zf.open("vertices.npy", "w", force_zip64=True) as fh:
        chunk = bytes(1 << 22)
        for _ in range(size // len(chunk)):
            fh.write(chunk)
    return buf.getvalue()


def test_an_entry_is_checked_before_it_is_decompressed(entry):
    """A small stored member that inflates to 256 MB: refused from its header, before inflating."""
    path, target = entry
    bomb = _bomb(256 << 20)
    t0 = time.perf_counter()
    with zipfile.ZipFile(io.BytesIO(bomb)) as zf, zf.open("vertices.npy") as fh:
        while fh.read(1 << 24):
            pass
    inflate = time.perf_counter() - t0
    raw = target.read_bytes()
    head, _, _ = raw[len(cache.MAGIC) :].partition(b"\n")
    header = json.loads(head)
    # (1) the bytes were swapped but the header kept: the stored checksum fails
    target.write_bytes(cache.MAGIC + head + b"\n" + bomb)
    t0 = time.perf_counter()
    status = cache.load_hierarchy(path, 2, 100)[2]
    assert status["cache"] == "rebuilt" and "header does not describe" in status["cache_note"]
    # (2) a consistent header declaring a small member: the member's declared size fails
    import hashlib

    header.update(size=len(bomb), sha256=hashlib.sha256(bomb).hexdigest(), members={"vertices": ["<f8", [10, 3]]})
    target.write_bytes(cache.MAGIC + json.dumps(header).encode() + b"\n" + bomb)
    t1 = time.perf_counter()
    status = cache.load_hierarchy(path, 2, 100)[2]
    checked = time.perf_counter() - t1
    assert status["cache"] == "rebuilt" and "larger than its declared shape" in status["cache_note"], status
    build = status["hierarchy_s"] + status["load_s"]
    assert checked - build < 0.25 * inflate, (checked, build, inflate)  # nothing was inflated
    # (3) a header declaring more than an entry for this mesh may hold
    header["members"] = {"vertices": ["<f8", [1 << 30, 3]]}
    target.write_bytes(cache.MAGIC + json.dumps(header).encode() + b"\n" + bomb)
    status = cache.load_hierarchy(path, 2, 100)[2]
    assert status["cache"] == "rebuilt" and "bytes of arrays, more than" in status["cache_note"], status


def test_a_huge_entry_file_is_not_read(entry):
    path, target = entry
    with open(target, "r+b") as fh:
        fh.truncate(cache.entry_cap(path.stat().st_size) + 1)  # sparse: no disk used
    status = cache.load_hierarchy(path, 2, 100)[2]
    assert status["cache"] == "rebuilt" and "more than the" in status["cache_note"], status
