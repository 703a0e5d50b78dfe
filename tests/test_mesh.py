"""Mesh reading, validation, cleaning, orientation and normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit import arrays
from graspkit import mesh as meshmod
from graspkit.errors import GraspkitError
from graspkit.shapes import box, icosphere, write_off


def test_normalisation_and_inverse_transform(tmp_path):
    v, f = box((4.0, 2.0, 1.0), 2)
    v = v + np.array([10.0, -3.0, 2.0])
    path = tmp_path / "b.off"
    write_off(str(path), v, f)
    m = meshmod.load(path)
    assert np.allclose(m.vertices.mean(axis=0), 0, atol=1e-12)
    assert np.linalg.norm(m.vertices, axis=1).max() == pytest.approx(1.0)
    assert m.scale == pytest.approx(np.linalg.norm([2.0, 1.0, 0.5]))
    # every normalised vertex maps back onto an input vertex
    back = m.to_input(m.vertices)
    d = np.linalg.norm(back[:, None] - v[None], axis=2).min(axis=1)
    assert d.max() < 1e-9


def test_closed_box_is_outward_and_center_of_mass_is_the_volume_centroid():
    v, f = box((2.0, 1.0, 1.0), 3)
    m = meshmod.prepare(v + [0.3, 0.0, 0.0], f[:, [0, 2, 1]])  # every face flipped inward
    assert m.closed
    assert meshmod.signed_volume(m.vertices, m.faces) > 0
    # inward normals point towards the centre: dot(midpoint, normal) < 0 for a convex body
    assert np.all(np.einsum("ij,ij->i", m.midpoints, m.inward_normals) < 0)
    assert np.allclose(m.center_of_mass, 0.0, atol=1e-12)
    assert any("flipped" in n for n in m.notes)


def test_center_of_mass_of_a_tetrahedron_and_an_open_mesh():
    v = np.array([[0, 0, 0], [3, 0, 0], [0, 3, 0], [0, 0, 3]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert np.allclose(meshmod.center_of_mass(v, f, True), [0.75, 0.75, 0.75])
    # open: one triangle, the area centroid is its centroid
    assert np.allclose(meshmod.center_of_mass(v, f[:1], False), v[f[0]].mean(axis=0))


def test_cleaning_merges_duplicates_drops_degenerate_and_repeated_faces():
    v, f = icosphere(1)
    v2 = np.vstack([v, v[f[0]]])  # duplicated vertices: a copy of face 0's corners
    f2 = np.vstack([f, f[:3], [[0, 1, 1]], [[len(v), len(v) + 1, len(v) + 2]]])
    cv, cf, kept, notes = meshmod.clean_indexed(v2, f2)
    assert len(cv) == len(v) and len(cf) == len(f)
    assert list(kept) == list(range(len(f)))
    text = " ".join(notes)
    assert "duplicate vertices" in text and "duplicate faces" in text and "degenerate" in text


def test_inconsistent_orientation_is_fixed():
    v, f = icosphere(2)
    f = f.copy()
    f[::3] = f[::3, [0, 2, 1]]
    m = meshmod.prepare(v, f)
    assert np.all(np.einsum("ij,ij->i", m.midpoints, m.inward_normals) < 0)


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("", "empty"),
        ("this is not a mesh\n", "not a valid OFF mesh"),
        ("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "no triangles"),
        ("OFF\n3 1 0\n0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n", "NaN"),
        ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "out of range"),
        ("OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n", "non-zero area"),
    ],
)
def test_bad_files_raise_one_line_errors_naming_the_file(tmp_path, content, problem):
    path = tmp_path / "bad.off"
    path.write_text(content)
    with pytest.raises(GraspkitError) as err:
        meshmod.load(path)
    assert str(path) in str(err.value) and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(GraspkitError, match="no such file"):
        meshmod.load(tmp_path / "nope.off")
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(GraspkitError, match="unsupported format"):
        meshmod.load(tmp_path / "x.xyz")


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl", ".off"])
def test_formats_read_through_open3d(tmp_path, suffix):
    import open3d as o3d

    v, f = icosphere(1)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    mesh.compute_triangle_normals()
    path = tmp_path / f"s{suffix}"
    o3d.io.write_triangle_mesh(str(path), mesh)
    m = meshmod.load(path)
    assert len(m.faces) == len(f) and m.closed


def test_unique_rows_matches_numpy():
    rng = np.random.default_rng(4)
    for a in (rng.integers(0, 5, size=(500, 3)), rng.integers(0, 4, size=(300, 2)).astype(float) / 3):
        uniq, first, inverse = arrays.unique_rows(a)
        want, want_first, want_inverse = np.unique(a, axis=0, return_index=True, return_inverse=True)
        assert np.array_equal(uniq, want) and np.array_equal(first, want_first)
        assert np.array_equal(inverse, want_inverse.reshape(-1)) and np.array_equal(uniq[inverse], a)
    # signed zeros are one vertex
    assert len(arrays.unique_rows(np.array([[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0]]))[0]) == 1


def _consistent(faces: np.ndarray) -> bool:
    """Every edge shared by two faces is traversed in opposite directions (independent check)."""
    directed = {}
    for f in faces.tolist():
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            directed[(a, b)] = directed.get((a, b), 0) + 1
    return all(count == 1 for count in directed.values())


def test_orientation_matches_open3d_and_handles_several_components():
    import open3d as o3d

    rng = np.random.default_rng(9)
    v, f = icosphere(2)
    v2, f2 = np.vstack([v, v + 3.0]), np.vstack([f, f[:, [0, 2, 1]] + len(v)])  # second shell inside out
    flipped = f2.copy()
    flip = rng.random(len(f2)) < 0.4
    flipped[flip] = flipped[flip][:, [0, 2, 1]]
    assert not _consistent(flipped)
    ours, ok = meshmod.consistent_orientation(flipped)
    assert ok and _consistent(ours)
    assert np.array_equal(np.sort(ours, axis=1), np.sort(flipped, axis=1))  # same triangles, re-wound
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(v2), o3d.utility.Vector3iVector(flipped.astype(np.int32))
    )
    assert mesh.orient_triangles()
    theirs = np.asarray(mesh.triangles)
    same = np.array([tuple(b) in {tuple(np.roll(a, r)) for r in range(3)} for a, b in zip(ours, theirs, strict=True)])
    # each shell's orientation is fixed up to one flip of the whole shell (the seed face's winding)
    for shell in (same[: len(f)], same[len(f) :]):
        assert shell.all() or not shell.any()


def test_a_moebius_strip_cannot_be_oriented():
    n = 12  # a strip of 2n triangles whose ends are glued with a half twist
    t = 2 * np.pi * np.arange(n) / n
    v = np.concatenate([np.stack([np.cos(t), np.sin(t), np.full(n, s)], axis=1) for s in (-0.2, 0.2)])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        a, b, c, d = i, j, i + n, j + n
        if j == 0:  # the twist: bottom meets top
            b, d = d, b
        faces += [[a, b, d], [a, d, c]]
    faces = np.array(faces)
    oriented, ok = meshmod.consistent_orientation(faces)
    assert not ok and np.array_equal(oriented, faces)
    _, notes = meshmod.orient_outward(v, faces, False)
    assert any("cannot be oriented" in note for note in notes)
