"""The on-disk hierarchy cache returns exactly what a fresh build gives."""

from __future__ import annotations

import numpy as np

from graspkit import cache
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
    assert status["cache"] == "miss" and len(h.levels) == 2
    assert cache.load_hierarchy(path, 1, 100, use_cache=False)[2]["cache"] == "off"
