"""The on-disk hierarchy cache returns exactly what a fresh build gives."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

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
    assert status["cache"] == "rebuilt" and "unreadable" in status["cache_note"] and len(h.levels) == 2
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

    with np.load(entry_a) as z:  # alter the payload (face winding) but keep the recorded key
        arrays = {n: z[n] for n in z.files}
    arrays["f0"] = arrays["f0"][:, ::-1].copy()
    with open(entry_a, "wb") as fh:
        np.savez(fh, **arrays)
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
