"""graspkit's default run (issue 11): hard objective, repair, beam, feasible-first ranking, budgets."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process

from graspkit import default_run, kicks, multilevel, restarts, result, strands
from graspkit import hierarchy as hier
from graspkit import mesh as meshmod
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive, Ring, ring
from graspkit.quality import FORCE_CLOSURE_TOL, L1, l1_quality
from graspkit.reachability import Centroid, centroid_reach, penalty
from graspkit.repair import best_met, repair
from graspkit.search import HARD_OFFSET, Climb, LevelObjective, level_quality, product
from graspkit.shapes import bean, write_off


def graspkit(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def bean_hierarchy():
    return hier.build(meshmod.prepare(*bean(3)), steps=2, top_faces=100)


def problem_for(h, reach=0.5, objective="feasible", beam=3):
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=reach, objective=objective, beam=beam)
    return multilevel.Problem(h, s)


def _repaired(p, run, objective):
    """The default run's level-0 ending: the repair climb, then the best feasible grasp met."""
    return best_met(p, repair(p, run, objective), objective)


def recomputed(h, faces):
    """(Q, R) of level-0 faces by the public functions, independent of the search's tables."""
    lv0 = h.levels[0]
    q = float(l1_quality(lv0.midpoints[faces][None], lv0.normals[faces][None], h.center)[0])
    return (q if q > FORCE_CLOSURE_TOL else 0.0), float(centroid_reach(lv0.midpoints[faces][None])[0])


def test_hard_objective_orders_feasible_above_everything(bean_hierarchy):
    level = bean_hierarchy.levels[0]
    evaluator = level_quality(L1(), level, bean_hierarchy.center)
    hard = LevelObjective(level, evaluator, Centroid(), 0.6, 4.0, hard=True)
    rng = np.random.default_rng(3)
    rows = np.array([rng.choice(level.n_faces, 3, replace=False) for _ in range(400)])
    q = hard.exact(np.sort(rows, axis=1))
    reach, pen = hard.penalties(rows)
    theta = hard.theta(q, pen)
    fc = q > FORCE_CLOSURE_TOL
    assert np.all(np.isneginf(theta[~fc]))  # not force-closed: never chosen
    ok = fc & (reach <= 0.6)
    far = fc & (reach > 0.6)
    assert ok.any() and far.any()
    assert theta[ok].min() > theta[far].max()  # every reachable force-closed grasp first
    assert np.allclose(theta[ok], q[ok])  # and among those, Q itself
    assert np.allclose(theta[far], q[far] - HARD_OFFSET - 10.0 * (reach[far] - 0.6))


def test_pruned_hard_best_is_the_exhaustive_hard_best(bean_hierarchy):
    level = bean_hierarchy.levels[0]
    center = bean_hierarchy.center
    rng = np.random.default_rng(8)
    for _ in range(5):
        anchor = rng.choice(level.n_faces, 3, replace=False)
        rows = product([ring(level.adjacency, int(f), 1) for f in anchor])
        fast = LevelObjective(level, level_quality(L1(), level, center), Centroid(), 0.45, 4.0, hard=True)
        slow = LevelObjective(level, level_quality(L1(), level, center), Centroid(), 0.45, 4.0, True, hard=True)
        assert fast.best(rows, anchor) == slow.best(rows, anchor)


def test_repair_makes_an_unreachable_grasp_reachable_and_keeps_force_closure(bean_hierarchy):
    """Set the bound just below a force-closed grasp's R: the repair must reach it, closed."""
    p0 = problem_for(bean_hierarchy, reach=0.5, objective="paper")
    repaired = 0
    for seed in range(6):
        run = multilevel.refine_multilevel(p0, multilevel.starts_for(p0, 3, seed)[0], seed)
        if not run.quality > FORCE_CLOSURE_TOL:
            continue
        bound = run.reachability - 0.01
        p = problem_for(bean_hierarchy, reach=bound)
        run.feasible = p.feasible(run.quality, run.reachability)
        assert not run.feasible
        run.strands = 5
        out = _repaired(p, run, p.objective(0))
        assert out.strands == 5  # the repaired run still says how many strands it started
        q, r = recomputed(bean_hierarchy, out.faces)
        assert q > FORCE_CLOSURE_TOL  # force closure kept
        assert out.quality == pytest.approx(q, abs=1e-9) and out.reachability == pytest.approx(r)
        _check_level0_record(out)  # the record ends at the repaired grasp, no repeated entry
        if out.feasible:
            repaired += 1
            assert r <= bound and out.repaired
    assert repaired >= 3


def test_repair_never_worsens_a_feasible_grasp(bean_hierarchy):
    p = problem_for(bean_hierarchy, reach=0.5)
    checked = 0
    for seed in range(6):
        objective = p.objective(0)
        run = multilevel.refine_multilevel(p, multilevel.starts_for(p, 3, seed)[0], seed)
        if not run.feasible:
            continue
        checked += 1
        out = _repaired(p, run, objective)
        assert out.feasible and out.quality >= run.quality
    assert checked >= 3


def test_default_run_returns_the_best_feasible_grasp_it_met(bean_hierarchy):
    """Whatever level-0 grasp the run's look-up table holds that is feasible, the result is at least as good."""
    for reach in (0.5, 0.33):
        p = problem_for(bean_hierarchy, reach=reach)
        for seed in range(3):
            tables = []
            orig = p.objective

            def spy(lv, hard=False, orig=orig, tables=tables):
                obj = orig(lv, hard)
                if lv == 0 and not hard:
                    tables.append(obj)
                return obj

            p.objective = spy
            run = restarts.run_one(p, multilevel.starts_for(p, 3, seed)[0], seed)
            p.objective = orig
            met = [
                q
                for obj in tables
                for key, q in obj.table.items()
                if q > FORCE_CLOSURE_TOL and recomputed(bean_hierarchy, list(key))[1] <= reach
            ]
            if met:
                assert run.feasible and run.quality >= max(met) - 1e-12
            q, r = recomputed(bean_hierarchy, run.faces)
            assert run.quality == pytest.approx(q, abs=1e-9) and run.reachability == pytest.approx(r)


def _descend(problem, grasp, entry):
    """One strand by hand: a climb on `entry`, then extend and climb on every level down to 0."""
    for lv in range(entry, -1, -1):
        if lv < entry:
            grasp = problem.extend(grasp, lv)
        climb = problem.refine(grasp, lv)[0]
        grasp = climb.faces
    return climb


def _beam_by_hand(problem, seed, entry):
    """The run's start, the entry objective, its beam's 3 starts (the initialiser's first face
    carried down to `entry`, then 2 random faces) and the strand rng after drawing them."""
    start = multilevel.starts_for(problem, 3, seed)[0]
    anchor = start
    for lv in range(problem.top - 1, entry - 1, -1):
        anchor = problem.extend(anchor, lv)
    objective = problem.objective(entry)
    rng = np.random.default_rng([seed, 1])
    starts = [strands.face_start(objective, 3, int(anchor[0]))]
    starts += list(strands.beam_starts(problem, 3, rng, 2, entry, objective))
    return start, objective, starts, rng


@pytest.mark.slow
def test_the_beam_compares_its_strands_on_level_0():
    """Every strand is carried to level 0 (a coarse level's ranking of strands often misleads), so
    the run is at least as good as the best of its strands descended one by one. (At r = 0.33 on
    this hierarchy a beam halved on the way down, 3-2-1-1, kept the wrong strand on 18 of 20 seeds.)"""
    h = hier.build(meshmod.prepare(*bean(3)), steps=3, top_faces=60)
    for reach in (0.5, 0.33):
        problem = problem_for(h, reach=reach)
        entry = problem.entry_level()
        for seed in range(8):
            start, _, firsts, _ = _beam_by_hand(problem, seed, entry)
            ends = [_descend(problem, g, entry) for g in firsts]
            feasible = [c.quality for c in ends if problem.feasible(c.quality, c.reachability)]
            run = restarts.run_one(problem, start, seed)
            assert run.feasible and run.quality >= max(feasible) - 1e-12, (reach, seed)


@pytest.mark.slow
def test_strands_are_added_until_the_best_grasp_is_met_twice():
    """Beyond the beam's 3 strands a run starts one more at a time (from the entry level's other
    faces, in a random order drawn after the beam's) until two strands end at or within 1% of the
    best grasp, at most beam_max: replayed by hand, strand by strand, each descended on its own."""
    h = hier.build(meshmod.prepare(*bean(3)), steps=3, top_faces=60)
    counts = set()
    for reach in (0.5, 0.33):
        problem = problem_for(h, reach=reach)
        problem.strategies.beam_max = 6
        entry = problem.entry_level()
        for seed in range(8):
            start, objective, starts, rng = _beam_by_hand(problem, seed, entry)
            ids = np.arange(h.levels[entry].n_faces)
            rest = iter(rng.permutation(ids[~np.isin(ids, np.concatenate(starts))]).tolist())
            ends = [_descend(problem, g, entry) for g in starts]

            def met_twice(problem, ends):
                feasible = [c.theta for c in ends if problem.feasible(c.quality, c.reachability)]
                return bool(feasible) and sum(t >= max(feasible) * 0.99 for t in feasible) >= 2

            while len(ends) < 6 and not met_twice(problem, ends):
                g = next(g for f in rest if (g := strands.face_start(objective, 3, f)) is not None)
                ends.append(_descend(problem, g, entry))
            run = restarts.run_one(problem, start, seed)
            assert run.strands == len(ends), (reach, seed)
            best = max(c.quality for c in ends if problem.feasible(c.quality, c.reachability))
            assert run.feasible and run.quality >= best - 1e-12
            counts.add(len(ends))
    assert 3 in counts and max(counts) > 3  # both branches ran: confirmed at once, and strands added


def test_confirmation_counts_strands_merged_into_a_grasp():
    def strand(q, r=0.1, count=1):
        climb = Climb(np.array([0, 1, 2]), q, q, r, 0, [])
        return strands.Strand(climb.faces, climb, count=count)

    p = multilevel.Problem.__new__(multilevel.Problem)
    p.strategies = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=0.5)
    assert not strands.confirmed(p, [strand(0.2), strand(0.1)])  # the best met once
    assert strands.confirmed(p, [strand(0.2), strand(0.199)])  # within 1%
    assert not strands.confirmed(p, [strand(0.2), strand(0.197)])
    assert strands.confirmed(p, [strand(0.2, count=2), strand(0.1)])  # two strands merged into it
    assert not strands.confirmed(p, [strand(0.2, r=0.6, count=3)])  # not reachable: search on


def test_beam_of_one_is_alg1_plus_repair(bean_hierarchy):
    paper = problem_for(bean_hierarchy, objective="paper")
    one = problem_for(bean_hierarchy, beam=1)
    for seed in range(4):
        start = multilevel.starts_for(paper, 3, seed)[0]
        a = multilevel.refine_multilevel(paper, start, seed)
        b = restarts.run_one(one, start, seed)
        if a.feasible and not b.repaired:
            assert a.faces.tolist() == b.faces.tolist()
        assert b.quality >= (a.quality if a.feasible else 0.0) - 1e-12


def test_beam_run_is_reproducible_and_starts_on_the_entry_level(bean_hierarchy):
    p = problem_for(bean_hierarchy, reach=0.5)
    start = multilevel.starts_for(p, 3, 5)[0]
    a, b = restarts.run_one(p, start, 5), restarts.run_one(p, start, 5)
    assert a.faces.tolist() == b.faces.tolist() and a.objective == b.objective
    assert a.start == start.tolist()
    tight = problem_for(bean_hierarchy, reach=0.05)
    assert tight.entry_level() < p.entry_level() == p.top  # a tight bound starts the beam lower


def run_(seed, feasible, objective):
    return multilevel.Run(seed, [0, 1, 2], np.array([0, 1, 2]), objective, max(objective, 0.0), 0.4, feasible=feasible)


def test_feasible_first_ranking_on_hand_made_runs():
    runs = [run_(0, False, 0.30), run_(1, True, 0.10), run_(2, True, 0.20), run_(3, False, 0.25), run_(4, True, 0.20)]
    assert [r.seed for r in multilevel.ranked(runs)] == [2, 4, 1, 0, 3]
    assert [r.seed for r in multilevel.ranked(runs, feasible_first=False)] == [0, 3, 2, 4, 1]


def test_result_document_ranks_by_its_objective(bean_hierarchy):
    m = meshmod.prepare(*bean(3))
    runs = [run_(0, False, 0.30), run_(1, True, 0.10)]
    base = {"reach": 0.5}
    doc = result.build("x.off", m, bean_hierarchy, runs, {**base, "objective": "feasible"}, {})
    assert [r["seed"] for r in doc["runs"]] == [1, 0] and doc["runs"][0]["feasible"]
    doc = result.build("x.off", m, bean_hierarchy, runs, {**base, "objective": "paper"}, {})
    assert [r["seed"] for r in doc["runs"]] == [0, 1]


def test_time_budget_runs_what_fits_on_a_counting_clock(bean_hierarchy):
    """A clock that advances 1 per reading: each run 'takes' 1, and the budget of 10 fits 4 runs
    (start after 0, 3, 6, 9 readings; a fifth would end at 13)."""
    p = problem_for(bean_hierarchy, beam=1)
    ticks = iter(range(10_000))
    runs = restarts.run_budget(
        p, lambda i: [(multilevel.starts_for(p, 3, 7 + i)[0], 7 + i)], 10.0, clock=lambda: float(next(ticks))
    )
    assert [r.seed for r in runs] == [7, 8, 9, 10]
    late = iter([0.0] + [100.0] * 10)  # the first run already overran the budget: no second
    assert (
        len(restarts.run_budget(p, lambda i: [(multilevel.starts_for(p, 3, i)[0], i)], 0.5, clock=lambda: next(late)))
        == 1
    )


def test_time_budget_on_two_workers_keeps_start_order(bean_hierarchy):
    p = problem_for(bean_hierarchy, beam=1)
    runs = restarts.run_budget(p, lambda i: [(multilevel.starts_for(p, 3, i)[0], i)], 2.0, workers=2)
    assert [r.seed for r in runs] == list(range(len(runs))) and len(runs) >= 2


@pytest.fixture(scope="module")
def small_mesh(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "bean2.off"
    v, f = bean(2)
    write_off(str(path), v * 30.0, f)
    return path


def test_cli_objective_and_budget_options(small_mesh, tmp_path):
    out = tmp_path / "g.json"
    p = cli_in_process("run", str(small_mesh), "--levels", "1", "--time-budget", "1.5", "--json", str(out), "-q")
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["params"]["objective"] == "feasible" and doc["params"]["time_budget"] == 1.5
    assert doc["params"]["restarts"] == len(doc["runs"]) >= 1
    assert [r["feasible"] for r in doc["runs"]] == sorted((r["feasible"] for r in doc["runs"]), reverse=True)
    for bad, flag in ((["--time-budget", "0"], "--time-budget"), (["--objective", "best"], "--objective")):
        p = graspkit("run", str(small_mesh), *bad, "--json", str(tmp_path / "no.json"))
        assert p.returncode == 2 and flag in p.stderr and len(p.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "no.json").exists()
    p = cli_in_process("run", str(small_mesh), "--levels", "1", "--objective", "paper", "--json", str(out), "-q")
    assert p.returncode == 0 and json.loads(out.read_text())["params"]["objective"] == "paper"


@pytest.mark.slow
def test_best_known_experiment_on_a_small_mesh(small_mesh, tmp_path):
    args = ["--levels", "1", "--top-faces", "60", "--runs", "2", "--restarts", "2", "--samples", "300"]
    p = graspkit("experiment", "best-known", str(small_mesh), *args, "--out", str(tmp_path), "-q", "--workers", "1")
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "best-known.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 * (5 + 2)  # per r: 3 sample batches, restarts, restarts ring 3, 2 default runs
    table = json.loads((tmp_path / "best-known.json").read_text())["best_known"]
    assert {t["setting"] for t in table} == {"r=0.133", "r=0.33", "r=0.5"}
    m = meshmod.load(str(small_mesh))
    level = hier.make_level(m.vertices, m.faces)
    for t in table:
        mine = [r for r in rows if r["setting"] == t["setting"]]
        feasible = [float(r["objective"]) for r in mine if r["force_closed"] == "1" and r["reachable"] == "1"]
        assert t["best_known"] == pytest.approx(max(feasible, default=0.0))
        defaults = [
            float(r["objective"]) if r["force_closed"] == "1" and r["reachable"] == "1" else 0.0
            for r in mine
            if r["method"] == "default"
        ]
        assert t["default_median"] == pytest.approx(float(np.median(defaults)))
        for r in mine:  # every reported grasp's Q and R, recomputed from its faces
            faces = [int(x) for x in r["faces"].split(";")]
            q = float(l1_quality(level.midpoints[faces][None], level.normals[faces][None], m.center_of_mass)[0])
            assert float(r["quality"]) == pytest.approx(q if q > FORCE_CLOSURE_TOL else 0.0, abs=1e-9)
            reach = float(centroid_reach(level.midpoints[faces][None])[0])
            assert float(r["reachability"]) == pytest.approx(reach, abs=1e-12)


def test_quick_run_climbs_on_level_0_from_the_best_sampled_grasp(bean_hierarchy):
    p = problem_for(bean_hierarchy, reach=0.2)
    start = multilevel.starts_for(p, 3, 4)[0]
    run = restarts.run_one(p, start, 4, 1, True)
    assert [lv.level for lv in run.levels] == [0]
    sampled = default_run.sampled_start(p, p.objective(0), 3, np.random.default_rng([4, 2]))
    assert run.levels[0].start_faces == sampled.tolist()
    q, r = recomputed(bean_hierarchy, run.faces)
    assert run.quality == pytest.approx(q, abs=1e-9) and run.reachability == pytest.approx(r)
    assert run.feasible and run.quality >= recomputed(bean_hierarchy, sampled)[0] - 1e-12


def test_sampled_start_is_the_exact_best_of_its_draws(bean_hierarchy, monkeypatch):
    p = problem_for(bean_hierarchy, reach=0.3)
    objective = p.objective(0)
    drawn = []
    best = objective.best
    monkeypatch.setattr(objective, "best", lambda rows, anchor: (drawn.append(rows.copy()), best(rows, anchor))[1])
    got = default_run.sampled_start(p, objective, 3, np.random.default_rng(7), size=300)
    rows = drawn[0]
    assert len(rows) == 300
    assert np.all(np.sort(rows, axis=1)[:, 1:] != np.sort(rows, axis=1)[:, :-1])  # distinct faces
    level = bean_hierarchy.levels[0]
    assert np.all(centroid_reach(level.midpoints[rows]) <= 0.3)
    q = l1_quality(level.midpoints[rows], level.normals[rows], bean_hierarchy.center)  # every hull, directly
    assert recomputed(bean_hierarchy, got)[0] == pytest.approx(q.max(), abs=1e-9)


def test_sampled_start_respects_allowed_faces_and_returns_none_without_closure(bean_hierarchy):
    allowed = [np.zeros(lv.n_faces, dtype=bool) for lv in bean_hierarchy.levels]
    allowed[0][::3] = True
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=0.3)
    p = multilevel.Problem(bean_hierarchy, s, allowed=allowed)
    got = default_run.sampled_start(p, p.objective(0), 3, np.random.default_rng(1), size=200)
    assert got is not None and allowed[0][got].all()
    tiny = problem_for(bean_hierarchy, reach=1e-6)  # no three distinct faces fit: nothing to draw
    assert default_run.sampled_start(tiny, tiny.objective(0), 3, np.random.default_rng(1), size=50) is None


def test_face_start_is_the_exhaustive_best_through_its_face(bean_hierarchy):
    p = problem_for(bean_hierarchy, reach=0.3)
    lv = p.top
    objective = p.objective(lv)
    level = bean_hierarchy.levels[lv]
    for face in (0, 17, 42):
        got = strands.face_start(objective, 3, face)
        d = np.linalg.norm(level.midpoints - level.midpoints[face], axis=1)
        others = [f for f in np.argsort(d, kind="stable").tolist() if f != face]
        near = max(n for n in range(2, len(others) + 1) if n * (n - 1) // 2 <= strands.BEAM_START_ROWS)
        rows = np.array([(face, a, b) for i, a in enumerate(others[:near]) for b in others[:near][i + 1 :]])
        q = l1_quality(level.midpoints[rows], level.normals[rows], bean_hierarchy.center)
        q = np.where(q > FORCE_CLOSURE_TOL, q, np.minimum(q, 0.0))
        theta = q - penalty(centroid_reach(level.midpoints[rows]), 0.3, 4.0)
        assert face in got.tolist()
        mine = theta[[sorted(r) == sorted(got.tolist()) for r in rows.tolist()]]
        assert mine[0] == pytest.approx(theta.max(), abs=1e-9)


def test_beam_starts_on_the_entry_level_from_the_initialisers_first_face(bean_hierarchy):
    p = problem_for(bean_hierarchy, reach=0.2)
    p.strategies.beam_max = 3  # the beam's own strands only (added strands: test_strands_are_added_...)
    entry = p.entry_level()
    start = multilevel.starts_for(p, 3, 4)[0]
    run = restarts.run_one(p, start, 4)
    assert [lv.level for lv in run.levels] == list(range(entry, -1, -1))
    anchor = start
    for lv in range(p.top - 1, entry - 1, -1):
        anchor = p.extend(anchor, lv)
    first = strands.face_start(p.objective(entry), 3, int(anchor[0]))
    others = strands.beam_starts(p, 3, np.random.default_rng([4, 1]), 2, entry)
    assert run.levels[0].start_faces in [first.tolist(), *others.tolist()]


def test_quick_run_falls_back_to_one_face_anchored_strand(bean_hierarchy, monkeypatch):
    p = problem_for(bean_hierarchy, reach=0.2)
    monkeypatch.setattr(default_run, "sampled_start", lambda *a, **k: None)
    entry = p.entry_level()
    start = multilevel.starts_for(p, 3, 4)[0]
    run = restarts.run_one(p, start, 4, 1, True)
    assert [lv.level for lv in run.levels] == list(range(entry, -1, -1))
    anchor = start
    for lv in range(p.top - 1, entry - 1, -1):
        anchor = p.extend(anchor, lv)
    assert run.levels[0].start_faces == strands.face_start(p.objective(entry), 3, int(anchor[0])).tolist()
    q, r = recomputed(bean_hierarchy, run.faces)
    assert run.quality == pytest.approx(q, abs=1e-9) and run.reachability == pytest.approx(r)


def test_settings_of_a_result_from_before_the_confirmation_strands_start_none():
    from graspkit.settings import Settings

    old = {"params": {"beam": 3, "reach": 0.33}}  # a result written before `beam_max` existed
    assert Settings.from_result(old).beam_max == 3  # the run it describes added no strands
    assert Settings.from_result({"params": {"beam": 3, "beam_max": 5}}).beam_max == 5
    assert Settings.from_result({"params": Settings(beam_max=4).params()}).beam_max == 4  # round trip


def _ring_distances(adjacency, face, most):
    """Breadth-first ring distance (vertex-sharing steps) of every face within `most` of `face`."""
    dist, frontier = {face: 0}, [face]
    for d in range(1, most + 1):
        nxt = []
        for f in frontier:
            for g in adjacency.indices[adjacency.indptr[f] : adjacency.indptr[f + 1]].tolist():
                if g not in dist:
                    dist[g] = d
                    nxt.append(g)
        frontier = nxt
    return dist


def _kicks_by_hand(problem, h, start, rng, count):
    """Iterated local search replayed with independent parts: shells by breadth-first distance,
    the best sample by every sample's Q from `l1_quality` and Eq. (2), then a climb (from the
    level-0 climb `start`) on a fresh level-0 objective, kept if feasible with a higher Q."""
    lv0, s = h.levels[0], problem.strategies
    best, bq = start.faces, start.quality
    feasible, improved = problem.feasible(start.quality, start.reachability), 0
    for _ in range(count):
        shells = []
        for f in best.tolist():
            dist = _ring_distances(lv0.adjacency, f, kicks.KICK_RINGS[1])
            shells.append(np.array(sorted(g for g, d in dist.items() if d >= kicks.KICK_RINGS[0])))
        rows = np.stack([rng.choice(shell, size=kicks.KICK_SAMPLES) for shell in shells], axis=1)
        rows = rows[[len(set(r)) == 3 for r in rows.tolist()]]
        q = l1_quality(lv0.midpoints[rows], lv0.normals[rows], h.center)
        q = np.where(q > FORCE_CLOSURE_TOL, q, np.minimum(q, 0.0))
        theta = q - penalty(centroid_reach(lv0.midpoints[rows]), s.reach, s.alpha)
        i = int(np.argmax(theta))
        if not theta[i] > FORCE_CLOSURE_TOL:
            continue
        climb = problem.refine(rows[i], 0)[0]
        if problem.feasible(climb.quality, climb.reachability) and (not feasible or climb.quality > bq + 1e-12):
            best, bq, feasible, improved = climb.faces, climb.quality, True, improved + 1
    return best, improved


def _check_level0_record(run):
    """The level-0 record ends at the grasp returned; its path moves at every entry, and every
    entry is a climb step or a jump's landing (a kick's start, the best grasp met)."""
    lv = run.levels[-1]
    assert lv.level == 0 and lv.end_faces == run.faces.tolist() == lv.path[-1]
    assert all(a != b for a, b in zip(lv.path, lv.path[1:], strict=False))
    assert lv.steps == len(lv.path) - 1 - len(lv.jumps) and all(0 < j < len(lv.path) for j in lv.jumps)


@pytest.mark.slow
def test_kicks_replayed_by_hand_and_never_worse():
    """`kick` from a strand's level-0 end equals the same iterated local search by hand (same
    draws), every kick moves each contact 2-4 rings, and a kick's result is never worse."""
    h = hier.build(meshmod.prepare(*bean(3)), steps=3, top_faces=60)
    gains = 0
    for reach in (0.5, 0.33, 0.25):  # at 0.25 kicked climbs often end beyond the bound
        problem = problem_for(h, reach=reach)
        entry = problem.entry_level()
        for seed in range(4):
            _, _, starts, _ = _beam_by_hand(problem, seed, entry)
            end = _descend(problem, starts[1], entry)
            run = multilevel.Run(seed, [], end.faces, end.theta, end.quality, end.reachability)
            run.feasible = problem.feasible(end.quality, end.reachability)
            out = kicks.kick(problem, run, problem.objective(0), np.random.default_rng([seed, 3]), 4)
            faces, improved = _kicks_by_hand(problem, h, end, np.random.default_rng([seed, 3]), 4)
            assert out.faces.tolist() == faces.tolist() and out.kicks.improved == improved, (reach, seed)
            assert out.feasible or not improved
            assert out.kicks.tried == 4 and out.kicks.candidates > 0
            q, r = recomputed(h, out.faces)
            assert (out.quality, out.reachability) == pytest.approx((q, r), abs=1e-9)
            if run.feasible:
                assert out.feasible and out.quality >= run.quality
            gains += improved
    assert gains > 0  # some kick found a better grasp, so both branches ran


def test_default_run_kicks_from_its_best_and_none_with_beam_one(bean_hierarchy):
    """A default run makes `kicks` kicks from its strands' best (seeded by [seed, 3]) and
    counts their hulls in its level-0 record; none with kicks = 0 or a beam of 1."""
    from graspkit.settings import Settings

    p = problem_for(bean_hierarchy, reach=0.33)
    none = problem_for(bean_hierarchy, reach=0.33)
    none.strategies.kicks = 0
    for seed in range(3):
        start = multilevel.starts_for(p, 3, seed)[0]
        a, b = restarts.run_one(p, start, seed), restarts.run_one(none, start, seed)
        assert a.kicks.tried == p.strategies.kicks == Settings().kicks and b.kicks is None
        assert (
            a.evaluations == sum(lv.evaluations for lv in a.levels) and a.levels[-1].evaluations >= a.kicks.evaluations
        )
        for r in (a, b):  # the level-0 record ends at the grasp returned, kicked or repaired
            _check_level0_record(r)
        if b.feasible and not b.repaired:
            assert a.feasible and a.quality >= b.quality - 1e-12
    one = problem_for(bean_hierarchy, beam=1)
    assert restarts.run_one(one, multilevel.starts_for(one, 3, 0)[0], 0).kicks is None


def test_kicks_option_in_results_and_on_the_command_line(small_mesh, tmp_path):
    from graspkit.settings import Settings

    assert Settings.from_result({"params": {"beam": 3}}).kicks == 0  # results from before the kicks made none
    assert Settings.from_result({"params": Settings(kicks=7).params()}).kicks == 7
    out = tmp_path / "k.json"
    p = cli_in_process("run", str(small_mesh), "--levels", "1", "--kicks", "2", "--json", str(out), "-q")
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["params"]["kicks"] == 2 and doc["runs"][0]["kicks"]["tried"] == 2
    assert result.Result(doc).runs[0].kicks["tried"] == 2
    p = graspkit("run", str(small_mesh), "--kicks", "-1", "--json", str(tmp_path / "no.json"))
    assert p.returncode == 2 and "--kicks" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "no.json").exists()


def test_kicks_keep_to_allowed_faces_and_the_grasp_filter(bean_hierarchy):
    """With a mask of allowed faces (as the fingertip model gives) and a grasp filter, every grasp
    on a kicked run's level-0 path is allowed and passes the filter, and the repair's and kicks'
    records stay consistent."""
    h = bean_hierarchy
    allowed = [np.arange(lv.n_faces) % 2 == 0 for lv in h.levels]
    spread = lambda lv, rows: rows.sum(axis=1) % 7 != 0  # noqa: E731 (any rule the search must respect)
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=0.33)
    problem = multilevel.Problem(h, s, allowed=allowed, grasp_filter=spread)
    kicked = 0
    for seed in range(8):
        run = restarts.run_one(problem, multilevel.starts_for(problem, 3, seed)[0], seed)
        assert run.kicks.tried == s.kicks
        kicked += run.kicks.improved
        _check_level0_record(run)
        for g in run.levels[-1].path[1:]:
            assert allowed[0][g].all() and spread(0, np.array([g]))[0], (seed, g)
    assert kicked > 0


def _best_feasible_in_table(objective: LevelObjective, bound: float) -> float:
    keys = np.array(list(objective.table), dtype=np.int64)
    q = np.array(list(objective.table.values()))
    r, _ = objective.penalties(keys)
    return float(q[(r <= bound) & (q > FORCE_CLOSURE_TOL)].max(initial=0.0))


def test_pruned_search_keeps_the_best_feasible_candidate_in_its_table(bean_hierarchy):
    """With `track_feasible` (level 0 of the default run) the look-up table holds the best
    feasible grasp of every neighbourhood compared, whatever theta's pruning skipped: on 1-ring
    products around the grasps of default runs' level-0 climbs, with the reach bound just below
    the R of the product's best-Q grasp (so theta's argmax often lies beyond it, at a small
    penalty). The exhaustive search is the reference; without tracking the table misses it."""
    h = bean_hierarchy
    level = h.levels[0]
    p = problem_for(h, reach=0.33)
    anchors = []
    for seed in range(3):
        run = restarts.run_one(p, multilevel.starts_for(p, 3, seed)[0], seed)
        anchors += [np.array(g) for g in run.levels[-1].path]
    assert p.objective(0).track_feasible and not p.objective(1).track_feasible
    assert not problem_for(h, reach=0.33, objective="paper").objective(0).track_feasible
    missed = beyond = 0
    for anchor in anchors[:12]:
        rows = product([ring(level.adjacency, int(f), 1) for f in anchor])
        free = LevelObjective(level, level_quality(L1(), level, h.center), Centroid(), 10.0, 4.0, exhaustive=True)
        i, _ = free.best(rows, anchor)
        r, _ = free.penalties(rows)
        bound = float(r[i]) - 0.002
        q = free.exact(np.sort(rows, axis=1))
        ok = (r <= bound) & (q > FORCE_CLOSURE_TOL)
        want = float(q[ok].max(initial=0.0))
        reference = LevelObjective(level, free.quality, Centroid(), bound, 4.0, exhaustive=True)
        j, _ = reference.best(rows, anchor)
        beyond += bool(r[j] > bound)
        for track in (True, False):
            o = LevelObjective(
                level, level_quality(L1(), level, h.center), Centroid(), bound, 4.0, track_feasible=track
            )
            assert o.best(rows, anchor)[0] == j  # theta's argmax is unchanged
            got = _best_feasible_in_table(o, bound)
            if track:
                assert got == pytest.approx(want, abs=1e-12)
                assert o.feasible_q == pytest.approx(max(want, FORCE_CLOSURE_TOL), abs=1e-12)
            else:
                missed += got < want - 1e-12
    assert beyond and missed  # the case exists: theta's pruning alone skips the best feasible grasp


def test_default_run_on_exact_hulls_everywhere_is_the_same_run():
    """The whole default run (strands, confirmation, kicks, repair, best grasp met) on the pruned
    search equals the run with every candidate's Q computed exactly (no bounds, no pruning): the
    same strands, kicks and climbs on every level, and on level 0 the same Q (the best grasp met
    may be another grasp of equal Q: exact ties on the symmetric bean, found in another table order)."""
    h = hier.build(meshmod.prepare(*bean(2)), steps=1, top_faces=60)
    jumped = 0
    for reach in (0.25, 0.5):  # exact hulls everywhere cost seconds per run, even with 1-rings
        pruned, exact = (
            multilevel.Problem(h, multilevel.Strategies(L1(), Centroid(), Ring(1), Random(), reach=reach, exhaustive=e))
            for e in (False, True)
        )
        for seed in range(1):
            start = multilevel.starts_for(pruned, 3, seed)[0]
            a, b = restarts.run_one(pruned, start, seed), restarts.run_one(exact, start, seed)
            assert a.evaluations < b.evaluations  # the pruned run skipped hulls
            assert (a.strands, a.kicks.tried, a.kicks.improved) == (b.strands, b.kicks.tried, b.kicks.improved)
            assert [lv.path for lv in a.levels[:-1]] == [lv.path for lv in b.levels[:-1]]
            first = a.levels[-1].jumps[-1] if a.repaired else len(a.levels[-1].path)
            assert a.levels[-1].path[:first] == b.levels[-1].path[:first] and a.levels[-1].jumps == b.levels[-1].jumps
            assert (a.feasible, a.repaired) == (b.feasible, b.repaired)
            assert a.quality == pytest.approx(b.quality, abs=1e-12)
            jumped += bool(a.levels[-1].jumps)
    assert jumped  # some run kicked or took the best grasp met, so the level-0 steps ran


def test_a_passed_deadline_stops_every_climb_where_it_is(bean_hierarchy):
    """Past `Problem.deadline` no climb takes a step: the default run and Alg. 1 return the start
    carried down the levels (a time budget's cap on a run that would outlast it)."""
    for objective in ("feasible", "paper"):
        p = problem_for(bean_hierarchy, objective=objective)
        start = multilevel.starts_for(p, 3, 0)[0]
        free = restarts.run_one(p, start, 0)
        assert sum(rec.steps for rec in free.levels) > 0  # without a deadline the climbs move
        p.deadline = 0.0  # long past on the monotonic clock
        capped = restarts.run_one(p, start, 0)
        assert all(rec.steps == 0 for rec in capped.levels), objective
        if objective == "paper":  # Alg. 1 without climbs: the start carried down by Eq. (5) alone
            grasp = np.asarray(start)
            for lv in range(p.top - 1, -1, -1):
                grasp = p.extend(grasp, lv)
            assert list(capped.levels[-1].end_faces) == grasp.tolist()


def test_a_time_budget_sets_the_deadline_for_its_runs_only(bean_hierarchy):
    p = problem_for(bean_hierarchy, beam=1)
    seen: list[float | None] = []
    runs = restarts.run_budget(p, lambda i: [(multilevel.starts_for(p, 3, i)[0], i)], 0.2,
                               progress=lambda run: seen.append(p.deadline))  # fmt: skip
    assert runs and seen and all(d is not None for d in seen)  # the runs saw a deadline
    assert p.deadline is None  # and the problem is left as it was
