"""The centre of mass of intersecting closed components (`mesh.union_center_of_mass`) against
values found another way: boxes' unions exactly, by cutting space at every box face and adding up
the cells inside some box (our own point-in-box test, no ray parity), or by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from graspkit import cache
from graspkit import mesh as meshmod
from graspkit.shapes import box, combine, icosphere, inverted, write_off

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def solid(lo, hi, divisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    v, f = box(tuple(hi - lo), divisions)
    return v + (lo + hi) / 2.0, f


def union_centre(boxes: list[Box], holes: tuple[Box, ...] = ()) -> np.ndarray:
    """The centroid of the union of `boxes` less `holes` (each hole lies in the first box only and
    another box may fill it again), exactly: every cell between consecutive face planes is wholly
    in or out, judged at its centre."""
    cuts = [sorted({b[s][a] for b in (*boxes, *holes) for s in (0, 1)}) for a in range(3)]

    def inside(b: Box, p: np.ndarray) -> bool:
        return bool(np.all((p > np.asarray(b[0])) & (p < np.asarray(b[1]))))

    moment, volume = np.zeros(3), 0.0
    for cell in itertools.product(*[list(zip(c[:-1], c[1:], strict=True)) for c in cuts]):
        lo, hi = np.array([c[0] for c in cell]), np.array([c[1] for c in cell])
        p = (lo + hi) / 2.0
        first = inside(boxes[0], p) and not any(inside(h, p) for h in holes)
        if first or any(inside(b, p) for b in boxes[1:]):
            dv = float(np.prod(hi - lo))
            moment, volume = moment + dv * p, volume + dv
    return moment / volume


def centre(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, meshmod.Mesh]:
    """(union's centre as graspkit has it, the plain divergence-theorem centre, mesh), in input units."""
    m = meshmod.prepare(v, f)
    plain = meshmod.center_of_mass(m.vertices, m.faces, m.closed)
    return m.to_input(m.center_of_mass), m.to_input(plain), m


THREE = [((0, 0, 0), (2, 2, 2)), ((1, 0.5, 0.3), (3, 2.5, 1.7)), ((0.4, 1.2, 1), (1.6, 3.1, 2.9))]


@pytest.mark.parametrize(
    ("boxes", "tol"),
    [
        (THREE, 3e-3),  # three mutually intersecting: a grid over the hull of the shared boxes
        ([((0, 0, 0), (4, 1, 1)), ((-0.5, 0.2, 0.2), (0.7, 2, 0.8)), ((3.1, -1, 0.1), (3.6, 0.6, 1.5))], 4e-3),
        ([((0, 0, 0), (2, 2, 2)), ((1, 1, 1), (3, 2.5, 2.5)), ((5, 5, 5), (6, 7, 5.5))], 1e-9),  # + a disjoint one
        ([((0, 0, 0), (10, 10, 10)), ((9.9, 4, 4), (10.3, 4.3, 4.2))], 1e-9),  # a small one on a big one
    ],
)
def test_unions_of_boxes_match_the_exact_centroid(boxes, tol):
    """Plain counting of the shared volumes would be off by 1.3e-2 to 1.7e-2 (and 3e-5 for the small
    box); the grid keeps within `tol`, exact where the shared volume is one box of grid cells."""
    got, plain, m = centre(*combine(*[solid(*b) for b in boxes]))
    want = union_centre(boxes)
    assert m.center is not None and np.abs(got - want).max() < tol < np.abs(plain - want).max()


def test_a_cavity_in_one_of_two_intersecting_shells():
    """A 3-cube with a 2-cube cavity, pierced by a bar whose end reaches into the cavity: by hand,
    moments 27 (1.5) - 8 (1.5) + 3 (3.5) - 0.5 (2.75) over 21.5 put the centre at x = 1.75; the bar
    fills the part of the cavity it crosses. A cell layer on the cavity's face costs 3e-4."""
    bar = ((2, 1, 1), (5, 2, 2))
    v, f = combine(solid((0, 0, 0), (3, 3, 3)), inverted(solid((0.5, 0.5, 0.5), (2.5, 2.5, 2.5), 3)), solid(*bar))
    got, plain, m = centre(v, f)
    want = np.array([1.75, 1.5, 1.5])
    assert np.allclose(want, union_centre([((0, 0, 0), (3, 3, 3)), bar], holes=(((0.5, 0.5, 0.5), (2.5, 2.5, 2.5)),)))
    assert m.center is not None and np.abs(got - want).max() < 1e-3 < 0.02 < np.abs(plain - want).max()


def test_an_inside_out_component_is_flipped_before_the_union_is_taken():
    boxes = [((0, 0, 0), (2, 2, 2)), ((1, 1, 1), (3, 2.5, 2.5))]
    got, _, m = centre(*combine(solid(*boxes[0]), inverted(solid(*boxes[1]))))
    assert np.abs(got - union_centre(boxes)).max() < 1e-9
    assert any("flipped" in n or "inside out" in n for n in m.notes)


def test_coarse_boxes_crossing_like_a_plus_sign_are_found_to_intersect():
    """12 triangles a box: no face midpoint of either bar lies inside the other, only their edges
    cross the other's faces. The union's centre is x = (7.2 * 2 - 1 * 2) / 12.2; counting the shared
    cube twice gives 14.4 / 13.2, 0.075 away."""
    boxes = [((-3, -0.5, -0.5), (3, 0.5, 0.5)), ((1.5, -3, -0.6), (2.5, 3, 0.6))]
    got, plain, m = centre(*combine(*[solid(*b, divisions=1) for b in boxes]))
    want = np.array([12.4 / 12.2, 0.0, 0.0])
    assert np.allclose(union_centre(boxes), want)
    assert np.abs(plain - want).max() > 0.07
    assert np.abs(got - want).max() < 1e-9
    assert "components 1 and 2 intersect" in " ".join(m.notes)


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


def test_bounding_boxes_that_share_a_volume_do_not_make_an_intersection():
    """Two unit spheres 2.26 apart on a diagonal: their bounding boxes share a 0.4 x 0.4 x 2 box,
    their solids nothing. No union is taken: the plain centre, midway by symmetry."""
    s, f = icosphere(2)
    got, plain, m = centre(*combine((s, f), (s + [1.6, 1.6, 0.0], f)))
    assert m.center is None and np.array_equal(got, plain)
    assert np.abs(got - [0.8, 0.8, 0.0]).max() < 1e-12
    assert not any("intersect" in n for n in m.notes)


@pytest.mark.parametrize(("offset", "scale"), [(1e6, 1.0), (0.0, 1e-4), (1e6, 1e-4)])
def test_files_far_from_the_origin_and_tiny(tmp_path, offset, scale):
    """Read from a file at 1e6 offsets and 1e-4 scales, the three boxes keep their centre to the
    same fraction of their size as at the origin."""
    v, f = combine(*[solid(*b) for b in THREE])
    path = tmp_path / "three.off"
    write_off(str(path), v * scale + offset, f)
    m = meshmod.load(str(path))
    err = np.abs(m.to_input(m.center_of_mass) - (union_centre(THREE) * scale + offset)).max() / scale
    assert m.center is not None and err < 3e-3


@pytest.fixture
def crossing(tmp_path, monkeypatch):
    """A cached entry for the two plus-sign bars: (mesh path, entry path, the centre on a miss)."""
    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    boxes = [((-3, -0.5, -0.5), (3, 0.5, 0.5)), ((1.5, -3, -0.6), (2.5, 3, 0.6))]
    path = tmp_path / "cross.off"
    write_off(str(path), *combine(*[solid(*b, divisions=2) for b in boxes]))
    m, h, status = cache.load_hierarchy(path, 1, 100)
    assert status["cache"] == "miss" and m.center is not None
    return path, tmp_path / "c" / f"{cache.key(path, 1, 100)}.npz", h.center


def test_a_hit_after_a_miss_gives_the_same_centre(crossing):
    path, _, first = crossing
    m, h, status = cache.load_hierarchy(path, 1, 100)
    assert status["cache"] == "hit" and np.array_equal(h.center, first) and np.array_equal(m.center_of_mass, first)


def _drop_union(meta, arrays):  # an entry that says "no intersection" and holds the plain centre
    meta["union_center"] = False
    arrays["center"] = meshmod.center_of_mass(arrays["vertices"], arrays["faces"], True)


def _open(meta, arrays):  # an entry that calls the closed mesh open and holds its surface centroid
    meta["closed"], meta["union_center"] = False, False
    arrays["center"] = meshmod.center_of_mass(arrays["vertices"], arrays["faces"], False)


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (_drop_union, "does not record the intersecting components"),
        (_open, "closed flag is not its faces'"),
        (lambda meta, arrays: arrays.__setitem__("center", arrays["center"] + 1e-3), "centre of mass is not"),
    ],
)
def test_an_edited_entry_is_rebuilt_not_trusted(crossing, edit, reason):
    """Each edit keeps the entry self-consistent (checksum recomputed): only recomputing the
    intersection and the closed flag from the faces tells it from a build."""
    path, target, first = crossing
    meta, arrays = cache.read_entry(target, 1 << 30)
    edit(meta, arrays)
    meta["checksum"] = cache.checksum(arrays)
    cache.write_entry(target, arrays, meta)
    m, h, status = cache.load_hierarchy(path, 1, 100)
    assert status["cache"] == "rebuilt" and reason in status["cache_note"]
    assert np.array_equal(h.center, first)


def test_the_intersection_note_says_what_the_centre_of_mass_is():
    """Two intersecting boxes: the note says their union was taken; the same boxes with an open patch
    beside them make an open mesh, whose centre of mass is the surface centroid, and the note says so
    rather than claiming the union."""
    a, b = solid((0, 0, 0), (2, 2, 2)), solid((0.5, 0.25, 0.25), (3.5, 2.25, 2.25))
    v, f = icosphere(1)
    patch = (v * 0.3 + [8.0, 0, 0], f[::2])  # half a small sphere's faces: open
    closed = meshmod.prepare(*combine(a, b))
    opened = meshmod.prepare(*combine(a, b, patch))
    assert closed.closed and closed.center is not None
    assert not opened.closed and opened.center is None
    note = [n for n in closed.notes if "intersect" in n]
    assert note == ["components 1 and 2 intersect: the centre of mass is their union's, the volume they share "
                    "estimated on a grid"]  # fmt: skip
    note = [n for n in opened.notes if "intersect" in n]
    assert note == ["components 1 and 2 intersect: the mesh is open, so the centre of mass is its surface centroid"]
    plain = meshmod.center_of_mass(opened.vertices, opened.faces, False)
    assert np.allclose(opened.center_of_mass, plain)
