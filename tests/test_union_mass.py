"""The centre of mass of intersecting closed components (`mesh.union_center_of_mass`) against
values found another way: boxes' unions exactly, by cutting space at every box face and adding up
the cells inside some box (our own point-in-box test, no ray parity), or by hand."""

from __future__ import annotations

import numpy as np

from graspkit import mesh as meshmod
from graspkit.shapes import box, combine

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def solid(lo, hi, divisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    v, f = box(tuple(hi - lo), divisions)
    return v + (lo + hi) / 2.0, f


def test_a_thin_shared_slab_keeps_the_grid_to_its_budget(monkeypatch):
    """Boxes sharing a slab 1e-6 thick: the grid's thin axis gets one cell and the other two share
    the budget (spread as for a cube, they took 3e7 points). The slab is one box of cells: exact."""
    t = 1e-6
    boxes = [((0, 0, 0), (2, 2, 2)), ((0.5, 0.5, 2 - t), (3, 1.5, 3))]
    sizes = []
    real = meshmod.inside_closed

    def counted(vertices, faces, points):
        sizes.append(len(points))
        assert len(points) < 2 * meshmod.UNION_GRID_POINTS, f"{len(points)} grid points"
        return real(vertices, faces, points)

    monkeypatch.setattr(meshmod, "inside_closed", counted)
    v, f = combine(*[solid(*b) for b in boxes])
    m = meshmod.prepare(v, f)
    assert max(sizes) > meshmod.UNION_GRID_POINTS // 2  # the grid ran, on about its budget
    moment = 8 * np.array([1.0, 1, 1]) + 2.5 * (1 + t) * np.array([1.75, 1, (5 - t) / 2])
    moment -= 1.5 * t * np.array([1.25, 1, 2 - t / 2])
    want = moment / (8 + 2.5 * (1 + t) - 1.5 * t)
    assert m.center is not None and np.abs(m.to_input(m.center_of_mass) - want).max() < 1e-9
