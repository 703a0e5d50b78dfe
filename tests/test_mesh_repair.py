"""Real-world mesh repair (issue 27): per-component orientation, mass properties in a safe frame,
scale and offset handling, sealed cavities kept out of the candidates, checked construction.

Every expectation is derived independently of graspkit's orientation code: the parts are
icospheres and boxes with known centres, so "into the material" is a dot product with the vector
to a known centre, and the centre of mass of scaled copies of one symmetric polyhedron is the
volume-weighted mean of their centres (the volumes scale with the radius cubed).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import graspkit
from graspkit import api
from graspkit import mesh as meshmod
from graspkit.errors import GraspkitError
from graspkit.shapes import box, combine, hollow_box, icosphere, inverted, spherical_cap, write_off

FAST = {"levels": 1, "top_faces": 120, "neighborhood": "1", "workers": 1, "kicks": 0, "beam": 1}
CLI_FAST = ["--levels", "1", "--top-faces", "120", "--neighborhood", "1", "--workers", "1", "--kicks", "0"]


def two_spheres(second_inverted: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """Unit sphere at the origin and a radius-0.5 sphere at x = 3 (its winding inverted), and
    the first sphere's face count."""
    v, f = icosphere(2)
    second = (v * 0.5 + [3.0, 0.0, 0.0], f)
    verts, faces = combine((v, f), inverted(second) if second_inverted else second)
    return verts, faces, len(f)


def input_component(m: meshmod.Mesh, split: int) -> np.ndarray:
    """(F,) 0 or 1: which input part each kept face came from (faces before `split` are part 0)."""
    assert m.source_faces is not None
    return (m.source_faces >= split).astype(int)


def corners(m: meshmod.Mesh) -> np.ndarray:
    """(F, 3, 3) normalised corners of the kept faces in input-face order (vertex order free)."""
    return m.vertices[m.faces][np.argsort(m.source_faces)]


def into(m: meshmod.Mesh, centre: np.ndarray) -> np.ndarray:
    """inward normal . (centre - point), in input coordinates: > 0 when the normal points to the centre."""
    return np.einsum("ij,ij->i", m.inward_normals, centre - m.to_input(m.midpoints))


# --------------------------------------------------------------------------- several components


def test_two_spheres_with_an_inverted_second_are_both_outward_and_the_com_is_analytic():
    v, f, split = two_spheres()
    m = meshmod.prepare(v, f)
    part = input_component(m, split)
    assert np.all(into(m, np.zeros(3))[part == 0] > 0)
    assert np.all(into(m, np.array([3.0, 0, 0]))[part == 1] > 0)
    assert "component 2 of 2 had inverted winding: flipped" in m.notes
    # equal polyhedra scaled by 1 and 0.5: volumes 1 : 1/8, centres 0 and 3
    assert np.allclose(m.to_input(m.center_of_mass), [3.0 * 0.125 / 1.125, 0, 0], atol=1e-12)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    exponent=st.integers(-300, 300),
    offset=st.sampled_from([0.0, 1.0, 1e3, 1e6]),
    flips=st.tuples(st.booleans(), st.booleans()),
    duplicates=st.integers(0, 30),
)
def test_random_motions_scales_flips_and_duplicates_keep_normals_into_the_material(
    seed, exponent, offset, flips, duplicates
):
    rng = np.random.default_rng(seed)
    v, f = icosphere(2)
    c0, c1 = np.zeros(3), np.array([3.0, 0.5, -0.25])
    parts = [(v, f), (v * 0.5 + c1, f)]
    parts = [inverted(p) if flip else p for p, flip in zip(parts, flips, strict=True)]
    verts, faces = combine(*parts)
    scatter = rng.random(len(faces)) < 0.3  # single faces wound the wrong way too
    faces[scatter] = faces[scatter][:, [0, 2, 1]]
    faces = np.vstack([faces, faces[rng.integers(0, len(faces), duplicates)]])
    rot, scale = random_rotation(rng), 2.0**exponent
    move = (offset * rng.normal(size=3)) * scale
    m = meshmod.prepare(verts @ rot.T * scale + move, faces)
    centres = [c0 @ rot.T * scale + move, c1 @ rot.T * scale + move]
    part = input_component(m, len(f))
    for k, centre in enumerate(centres):
        # normalised to the mesh's size so the margin is scale-free
        assert np.all(into(m, centre)[part == k] / scale > 1e-3)
    assert np.allclose(np.linalg.norm(m.inward_normals, axis=1), 1.0)
    want = (centres[0] + 0.125 * centres[1]) / 1.125
    tol = 1e-9 * scale + 64 * np.finfo(float).eps * float(np.abs(move).max())
    assert np.all(np.abs(m.to_input(m.center_of_mass) - want) <= tol)
    if duplicates and len(np.unique(np.sort(faces, axis=1), axis=0)) < len(faces):
        assert any("duplicate faces" in n for n in m.notes)


def test_every_contact_on_two_spheres_points_into_its_sphere():
    v, f, split = two_spheres()
    result = graspkit.synthesize((v, f), restarts=4, **FAST)
    centres = np.array([[0.0, 0, 0], [3.0, 0, 0]])
    for run in result.runs:
        g = run.grasp
        centre = centres[(g.faces >= split).astype(int)]
        assert np.all(np.einsum("ij,ij->i", g.normals, centre - g.points_input) > 0)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), exponent=st.integers(-300, 300), flip_inner=st.booleans())
def test_a_moved_hollow_box_always_excludes_exactly_its_cavity_wall(seed, exponent, flip_inner):
    rng = np.random.default_rng(seed)
    outer_part, inner_part = box((2.0,) * 3, 3), box((1.4,) * 3, 2)
    v, f = combine(outer_part, inner_part if flip_inner else inverted(inner_part))
    rot, scale = random_rotation(rng), 2.0**exponent
    move = rng.normal(size=3) * 10 * scale
    m = meshmod.prepare(v @ rot.T * scale + move, f)
    part = input_component(m, len(outer_part[1]))
    assert np.array_equal(meshmod.exterior_faces(m.vertices, m.faces), part == 0)
    d = into(m, move) / scale
    assert np.all(d[part == 0] > 0) and np.all(d[part == 1] < 0)
    assert f"excluded {int((part == 1).sum())} of {len(m.faces)} faces" in " ".join(m.notes)


def test_duplicated_faces_do_not_shift_the_centre_of_mass():
    v, f, _ = two_spheres(False)
    clean = meshmod.prepare(v, f)
    dup = meshmod.prepare(v, np.vstack([f, f[:40], f[-40:, [0, 2, 1]]]))
    assert "dropped 80 duplicate faces" in dup.notes
    assert np.array_equal(dup.to_input(dup.center_of_mass), clean.to_input(clean.center_of_mass))


def test_an_open_component_is_oriented_by_its_own_area_vote():
    cap_v, cap_f = spherical_cap(35.0, 3)  # a cap of the unit sphere around +z: outward is away from the origin
    sphere = icosphere(1)
    v, f = combine(sphere, inverted((cap_v + [0, 0, 4.0], cap_f)))
    m = meshmod.prepare(v, f)
    part = input_component(m, len(sphere[1]))
    assert np.all(into(m, np.zeros(3))[part == 0] > 0)
    assert np.all(into(m, np.array([0, 0, 4.0]))[part == 1] > 0)  # the cap's sphere centre is on the material side
    assert "component 2 of 2 had inverted winding: flipped" in m.notes
    assert any("1 of 2 components are open" in n for n in m.notes)


def test_a_non_orientable_component_does_not_stop_the_others_being_oriented():
    n = 12
    t = 2 * np.pi * np.arange(n) / n
    strip_v = np.concatenate([np.stack([np.cos(t), np.sin(t), np.full(n, s)], axis=1) for s in (-0.2, 0.2)])
    strip_f = []
    for i in range(n):
        j = (i + 1) % n
        a, b, c, d = i, j, i + n, j + n
        if j == 0:
            b, d = d, b
        strip_f += [[a, b, d], [a, d, c]]
    sphere = icosphere(1)
    v, f = combine(inverted(sphere), (strip_v + [5.0, 0, 0], np.array(strip_f)))
    m = meshmod.prepare(v, f)
    part = input_component(m, len(sphere[1]))
    assert np.all(into(m, np.zeros(3))[part == 0] > 0)
    assert any("component 2 of 2: cannot be oriented" in note for note in m.notes)


# --------------------------------------------------------------------------- cavities and nesting


def test_a_hollow_box_faces_its_cavity_and_excludes_the_cavity_wall():
    v, f = hollow_box(2.0, 0.3, 4)
    outer = len(box((2.0,) * 3, 4)[1])
    for faces in (f, combine(box((2.0,) * 3, 4), box((1.4,) * 3, 3))[1]):  # cavity wall wound either way
        m = meshmod.prepare(v, faces)
        part = input_component(m, outer)
        assert np.all(into(m, np.zeros(3))[part == 0] > 0)
        assert np.all(into(m, np.zeros(3))[part == 1] < 0)  # into the wall's material: away from the cavity
        hidden = int((part == 1).sum())
        assert f"excluded {hidden} of {len(m.faces)} faces" in " ".join(m.notes)
        assert any("the wall of a sealed cavity" in n for n in m.notes)
        assert np.array_equal(meshmod.exterior_faces(m.vertices, m.faces), part == 0)
        assert np.allclose(m.to_input(m.center_of_mass), 0.0, atol=1e-12)
        volume = meshmod.signed_volume(m.vertices, m.faces) * m.scale**3
        assert volume == pytest.approx(2.0**3 - 1.4**3, rel=1e-12)


def test_a_ball_in_a_hollow_ball_is_outward_and_excluded():
    v, f = icosphere(2)
    parts = [(v * 2.0, f), (v * 1.5, f), (v * 0.5 + [0.4, 0, 0], f)]  # shell, cavity wall, loose ball
    verts, faces = combine(*parts)
    m = meshmod.prepare(verts, faces)
    part = np.asarray(m.source_faces) // len(f)
    d = into(m, np.zeros(3))
    assert np.all(d[part == 0] > 0) and np.all(d[part == 1] < 0)
    assert np.all(into(m, np.array([0.4, 0, 0]))[part == 2] > 0)
    assert np.array_equal(meshmod.exterior_faces(m.vertices, m.faces), part == 0)
    volumes = np.array([8.0, -(1.5**3), 0.125])  # relative to the unit icosphere's volume
    want = (volumes[2] * 0.4) / volumes.sum()
    assert np.allclose(m.to_input(m.center_of_mass), [want, 0, 0], atol=1e-12)


def _two_boxes(turn: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[0, 2]^3 and [0.5, 3.5] x [0.25, 2.25]^2, turned by `turn` and moved; and the turn."""
    a, b = box((2.0, 2.0, 2.0), 4), box((3.0, 2.0, 2.0), 4)
    v, f = combine((a[0] + [1.0, 1.0, 1.0], a[1]), (b[0] + [2.0, 1.25, 1.25], b[1]))
    c, s = math.cos(turn), math.sin(turn)
    tilt = np.array(
        [[1.0, 0, 0], [0, math.cos(0.3 * turn), -math.sin(0.3 * turn)], [0, math.sin(0.3 * turn), math.cos(0.3 * turn)]]
    )
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ tilt
    return v @ rot.T + [5.0, -3.0, 2.0], f, rot


@pytest.mark.parametrize("turn, tol", [(0.0, 1e-9), (0.5, 2e-3)])
def test_intersecting_boxes_have_their_unions_centre_of_mass(turn, tol):
    """By hand: volumes 8 and 12 at (1, 1, 1) and (2, 1.25, 1.25), sharing 1.5 x 1.75 x 1.75 at
    (1.25, 1.125, 1.125); the union's centre is their moments less the shared one over
    8 + 12 - 4.59375. Counting the shared volume twice gives (1.6, 1.15, 1.15), 0.1 away."""
    v, f, rot = _two_boxes(turn)
    shared = 1.5 * 1.75 * 1.75
    moment = 8.0 * np.array([1.0, 1, 1]) + 12.0 * np.array([2.0, 1.25, 1.25]) - shared * np.array([1.25, 1.125, 1.125])
    want = rot @ (moment / (20.0 - shared)) + [5.0, -3.0, 2.0]
    twice = rot @ np.array([1.6, 1.15, 1.15]) + [5.0, -3.0, 2.0]
    m = meshmod.prepare(v, f)
    got = m.to_input(m.center_of_mass)
    assert np.abs(got - want).max() < tol < 0.01 < np.abs(twice - want).max()
    assert "components 1 and 2 intersect: the centre of mass is their union's" in " ".join(m.notes)


def test_the_unions_centre_survives_the_cache(tmp_path):
    """A cached hierarchy of intersecting boxes carries the union's centre (recomputed on load, not
    trusted), and a run from the cache uses it."""
    v, f, _ = _two_boxes(0.5)
    path = tmp_path / "two-boxes.off"
    write_off(str(path), v, f)
    s = graspkit.Settings(fingertip=False, **FAST)
    first, second = api.prepare(str(path), s), api.prepare(str(path), s)
    assert first.loading["cache"] == "miss" and second.loading["cache"] == "hit"
    fresh = meshmod.load(str(path))
    assert fresh.center is not None
    for prep in (first, second):
        assert np.allclose(prep.hierarchy.center, fresh.center, atol=1e-12)
        assert np.allclose(prep.model.center_of_mass, fresh.center, atol=1e-12)


def test_overlapping_spheres_exclude_exactly_the_buried_faces():
    v, f = icosphere(3)
    centre, radius = np.array([0.9, 0, 0]), 0.8
    verts, faces = combine((v, f), inverted((v * radius + centre, f)))
    m = meshmod.prepare(verts, faces)
    points = m.to_input(m.midpoints)
    exterior = meshmod.exterior_faces(m.vertices, m.faces)
    part = input_component(m, len(f))
    # independently: a face of one sphere is buried when its midpoint is inside the other sphere
    # (the polyhedra differ from spheres by < 1.3% of the radius: faces that close are not judged)
    d_other = np.where(part == 0, np.linalg.norm(points - centre, axis=1) / radius, np.linalg.norm(points, axis=1))
    clear = np.abs(d_other - 1.0) > 0.02
    assert np.array_equal(exterior[clear], d_other[clear] > 1.0)
    assert (~exterior).sum() > 100
    assert "components 1 and 2 intersect" in " ".join(m.notes)
    assert np.all(into(m, centre)[part == 1] > 0)


def _input_inner(grasp_faces: np.ndarray, outer: int) -> bool:
    return bool(np.any(np.asarray(grasp_faces) >= outer))


@pytest.mark.parametrize("fingertip", [True, False])
def test_no_run_on_a_hollow_box_touches_the_cavity(fingertip):
    v, f = hollow_box(2.0, 0.3, 4)
    outer = len(box((2.0,) * 3, 4)[1])
    result = graspkit.synthesize((v, f), restarts=4, fingertip=fingertip, **FAST)
    assert result.runs and not any(_input_inner(run.grasp.faces, outer) for run in result.runs)
    assert any("excluded" in n for n in result.mesh.notes)
    prep = api.prepare((v, f), graspkit.Settings(fingertip=fingertip, **FAST))
    inner_level0 = np.asarray(prep.model.source_faces) >= outer
    assert prep.problem.allowed is not None and not prep.problem.allowed[0][inner_level0].any()
    assert prep.problem.allowed[0][~inner_level0].any()


def test_random_sampling_never_draws_the_cavity_wall():
    """`graspkit.sample` (Sec. V-E's baseline) draws from the faces a fingertip reaches from outside,
    as the runs do: over a whole batch of the hollow box's grasps, none has a face on the cavity wall."""
    v, f = hollow_box(2.0, 0.3, 4)
    outer = len(box((2.0,) * 3, 4)[1])
    result = graspkit.sample((v, f), samples=2000, batches=2, reach=0.6)
    assert len(result.runs) == 2 and not any(_input_inner(run.grasp.faces, outer) for run in result.runs)
    level = result.hierarchy.levels[0]
    exterior = meshmod.exterior_faces(level.vertices, level.faces)
    inner = np.asarray(result.mesh.source_faces) >= outer
    assert np.array_equal(exterior, ~inner)
    from graspkit.study import baselines

    rows, _ = baselines.draw_reachable(level, 3, 0.6, 2000, np.random.default_rng(0), allowed=exterior)
    assert not inner[rows].any()
    unmasked, _ = baselines.draw_reachable(level, 3, 0.6, 2000, np.random.default_rng(0))
    assert inner[unmasked].any()  # without the mask the same draws do land on the wall


@pytest.mark.parametrize("fingertip", [False, True])
def test_the_cavity_exclusion_holds_on_a_cached_hierarchy(tmp_path, fingertip):
    v, f = hollow_box(2.0, 0.3, 4)
    outer = len(box((2.0,) * 3, 4)[1])
    path = tmp_path / f"hollow-{fingertip}.off"
    write_off(str(path), v * (1.25 if fingertip else 1.5), f)  # bytes of their own: an entry of their own
    s = graspkit.Settings(fingertip=fingertip, **FAST)
    first, second = api.prepare(str(path), s), api.prepare(str(path), s)
    assert first.loading["cache"] == "miss" and second.loading["cache"] == "hit"
    if fingertip:
        assert not first.feas.cached and second.feas.cached  # the second run's masks come from the cache
    for prep in (first, second):
        inner = np.asarray(prep.model.source_faces) >= outer
        assert not prep.problem.allowed[0][inner].any()
    assert [a.tolist() for a in first.problem.allowed] == [a.tolist() for a in second.problem.allowed]


def test_single_component_meshes_exclude_nothing():
    v, f = icosphere(2)
    m = meshmod.prepare(v, f)
    assert meshmod.exterior_faces(m.vertices, m.faces).all()
    assert not any("excluded" in n for n in m.notes)
    hierarchy = graspkit.api.mesh_and_hierarchy((v, f), graspkit.Settings(**FAST))[2]
    assert api.exterior_masks(hierarchy) is None


def test_the_cli_on_two_spheres_and_a_hollow_box(tmp_path):
    v, f, split = two_spheres()
    spheres = tmp_path / "spheres.off"
    write_off(str(spheres), v, f)
    hv, hf = hollow_box(2.0, 0.3, 4)
    hollow = tmp_path / "hollow.off"
    write_off(str(hollow), hv, hf)
    outer = len(box((2.0,) * 3, 4)[1])
    for path, extra in ((spheres, []), (hollow, ["--no-collision"])):
        out = tmp_path / f"{path.stem}.json"
        proc = subprocess.run(
            [sys.executable, "-W", "error", "-m", "graspkit", "run", str(path), *CLI_FAST, "--restarts", "3",
             "--json", str(out), *extra],
            capture_output=True, text=True,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(out.read_text())
        notes = " ".join(doc["mesh"]["notes"])
        if path == spheres:
            assert "component 2 of 2 had inverted winding: flipped" in notes
            for run in doc["runs"]:
                for face, normal, point in zip(run["grasp"]["faces"], run["grasp"]["normals"],
                                               run["grasp"]["points_input"], strict=True):  # fmt: skip
                    centre = np.array([3.0, 0, 0]) if face >= split else np.zeros(3)
                    assert np.dot(normal, centre - np.asarray(point)) > 0
        else:
            assert "excluded" in notes and "sealed cavity" in notes
            assert not any(_input_inner(run["grasp"]["faces"], outer) for run in doc["runs"])


# --------------------------------------------------------------------------- offsets and scales


@pytest.mark.parametrize("offset", [1e6, 1e8, 1e12])
def test_large_offsets_agree_with_the_mesh_at_the_origin(offset):
    v, f = icosphere(3)
    grid = np.spacing(offset) * 4  # coordinates on this grid are exact at the offset
    v = np.round(v * [1.5, 1.0, 0.7] / grid) * grid
    at_zero = meshmod.prepare(v, f)
    far = meshmod.prepare(v + offset, f)
    assert np.array_equal(far.faces, at_zero.faces)
    assert far.scale == pytest.approx(at_zero.scale, rel=1e-14)
    ulp = np.spacing(offset)
    assert np.all(np.abs(far.centroid - offset - at_zero.centroid) <= 2 * ulp)
    com_far, com_zero = far.to_input(far.center_of_mass), at_zero.to_input(at_zero.center_of_mass)
    assert np.all(np.abs(com_far - offset - com_zero) <= 4 * ulp)
    assert np.allclose(corners(far), corners(at_zero), rtol=0, atol=1e-13)


@pytest.mark.parametrize("factor", [1e100, 1e-200, 1e-90, 1e-95, 1e-100, 1e90, 2.0**300, 2.0**-300, 1e300, 1e-300])
def test_any_representable_scale_gives_unit_normals_without_warnings(factor):
    v, f = icosphere(2)
    v = v * [1.5, 1.0, 0.7] + [0.25, 0, 0]
    reference = meshmod.prepare(v, f)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            m = meshmod.prepare(v * factor, f)
    assert np.allclose(np.linalg.norm(m.inward_normals, axis=1), 1.0)
    assert np.allclose(corners(m), corners(reference), rtol=0, atol=1e-14)
    assert m.scale == pytest.approx(reference.scale * factor, rel=1e-14)
    assert np.allclose(m.to_input(m.center_of_mass) / factor, [0.25, 0, 0], atol=1e-12)


@pytest.mark.parametrize(
    ("vertices", "words"),
    [
        (np.array([[-1.79e308, 0, 0], [1.79e308, 0, 0], [0, 1.79e308, 0], [0, 0, 1.79e308]]), "largest float"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]) * 1e-310, "smallest normal float"),
        (np.zeros((4, 3)), "zero extent"),
    ],
)
def test_unrepresentable_scales_are_refused_in_one_line(vertices, words):
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(GraspkitError) as err:
            meshmod.prepare(vertices, faces, "tiny.off")
    assert words in str(err.value) and "\n" not in str(err.value) and str(err.value).startswith("tiny.off: ")


@pytest.mark.parametrize("factor", [1e90, 1e-300])
def test_a_run_at_an_extreme_scale_prints_no_warning(tmp_path, factor):
    v, f = icosphere(2)
    path = tmp_path / "scaled.off"
    write_off(str(path), v * [1.5, 1.0, 0.7] * factor, f)
    proc = subprocess.run(
        [sys.executable, "-W", "error", "-m", "graspkit", "run", str(path), *CLI_FAST, "--json", "-"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Warning" not in proc.stderr
    doc = json.loads(proc.stdout)
    assert math.isclose(doc["mesh"]["normalization"]["scale"], 1.5 * factor, rel_tol=1e-12)


# --------------------------------------------------------------------------- checked construction


def _good() -> dict:
    m = meshmod.prepare(*icosphere(1))
    return {"vertices": m.vertices, "faces": m.faces, "closed": True, "centroid": m.centroid, "scale": m.scale}


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"faces": np.array([[0, 1, 99]])}, "face indices must lie in 0..41"),
        ({"faces": np.array([[0, -1, 2]])}, "face indices"),
        ({"faces": np.zeros((0, 3), int)}, "no triangles"),
        ({"faces": np.array([[0.0, 1.0, 2.0]])}, "integer"),
        ({"scale": 0.0}, "scale must be positive and finite"),
        ({"scale": float("nan")}, "scale must be positive"),
        ({"scale": "1"}, "scale must be a real number"),
        ({"vertices": np.full((42, 3), "0.5")}, "vertices must hold real numbers"),
        ({"vertices": np.full((42, 3), np.nan)}, "non-finite"),
        ({"vertices": np.zeros((42, 2))}, "(V, 3)"),
        ({"centroid": np.zeros(2)}, "centroid"),
        ({"closed": "yes"}, "closed must be a bool"),
    ],
)
def test_a_directly_built_mesh_is_checked(change, words):
    fields = {**_good(), **change}
    with pytest.raises(GraspkitError) as err:
        graspkit.Mesh(**fields)
    assert words in str(err.value) and str(err.value).startswith("graspkit.Mesh: ")


def test_a_directly_built_mesh_takes_integer_vertices_as_floats():
    fields = _good()
    m = graspkit.Mesh(**{**fields, "vertices": np.round(fields["vertices"] * 10).astype(np.int32)})
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64


@pytest.mark.parametrize(
    ("source", "words"),
    [
        ((np.full((12, 3), "1.0"), icosphere(0)[1]), "vertices must hold real numbers"),
        ((icosphere(0)[0].astype(object), icosphere(0)[1]), "vertices must hold real numbers"),
        ((np.where(np.eye(12, 3) > 0, np.nan, icosphere(0)[0]), icosphere(0)[1]), "non-finite"),
        ((icosphere(0)[0], icosphere(0)[1] + 1), "face indices must lie in 0..11"),
        ((icosphere(0)[0], icosphere(0)[1].astype(bool)), "integer"),
        ((icosphere(0)[0][:, :2], icosphere(0)[1]), "(V, 3)"),
        (([[0, 0, 0], [1, 0]], [[0, 1, 2]]), "numeric array"),
    ],
)
def test_bad_arrays_are_refused_by_load_and_synthesize(source, words):
    for call in (lambda: graspkit.load(source, name="scan"), lambda: graspkit.synthesize(source, name="scan", **FAST)):
        with pytest.raises(GraspkitError) as err:
            call()
        assert words in str(err.value) and "\n" not in str(err.value) and str(err.value).startswith("scan: ")
