"""The certificate's bound is a bound: every m-tuple enumerated on small meshes, a tightened mutant
that these checks catch, and no grasp met on the shared meshes above the bound."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from graspkit import api, certification, shapes
from graspkit.errors import GraspkitError
from graspkit.quality import FORCE_CLOSURE_TOL, wrench_set_quality
from graspkit.reachability import centroid_reach, penalty
from graspkit.settings import Settings

TOL = 1e-8  # graspkit's two exact routes (cone_facets, Qhull's joggled hull) agree to ~1e-10


def _prepared(vertices_faces, reach, objective="feasible", levels=2, top_faces=20):
    s = Settings(reach=reach, fingertip=False, levels=levels, top_faces=top_faces, cache=False, objective=objective)
    prep = api.prepare(vertices_faces, s)
    return s, prep.hierarchy


class Enumerated:
    """Every unordered 3-tuple of distinct level-0 faces with its exact objective (Qhull's route,
    `quality.wrench_set_quality`, not the branch and bound's cone-facet hulls)."""

    def __init__(self, hierarchy, s, problem_of):
        level = hierarchy.levels[0]
        self.rows = np.array(list(itertools.combinations(range(level.n_faces), 3)), dtype=np.int64)
        self.r = centroid_reach(level.midpoints[self.rows])
        bb = certification.BranchAndBound(problem_of())
        self.q = np.zeros(len(self.rows))
        need = np.ones(len(self.rows), dtype=bool) if s.objective == "paper" else self.r <= s.reach
        self.q[need] = wrench_set_quality(bb.wrenches[self.rows[need]])
        self.s = s

    def values(self, allowed=None):
        if self.s.objective == "paper":
            v = self.q - penalty(self.r, self.s.reach, self.s.alpha)
        else:
            v = np.where((self.q > FORCE_CLOSURE_TOL) & (self.r <= self.s.reach), self.q, -np.inf)
        if allowed is not None:
            v = np.where(allowed[self.rows].all(axis=1), v, -np.inf)
        return v


@pytest.fixture(scope="module")
def feasible_case():
    """A bean of 80 faces, 3 levels (80, 40, 20), r = 0.3: 4,738 reachable triples of 82,160."""
    s, h = _prepared(shapes.bean(1), 0.3)

    def problem(allowed=None):
        return certification.Space(h, 3, s.mu, s.cone_edges, s.reach, s.alpha, "feasible", allowed=allowed)

    return h, problem, Enumerated(h, s, problem)


@pytest.fixture(scope="module")
def paper_case():
    """A bean of 20 faces, 2 levels (20, 10), Eq. (2) at r = 0.3: all 1,140 triples."""
    s, h = _prepared(shapes.bean(0), 0.3, "paper", levels=1, top_faces=10)

    def problem(allowed=None):
        return certification.Space(h, 3, s.mu, s.cone_edges, s.reach, s.alpha, "paper", allowed=allowed)

    return h, problem, Enumerated(h, s, problem)


def _certify(problem, scale=1.0, seeds=None):
    """Run to exhaustion (gap 0) recording the open bound at every step."""
    bb = certification.BranchAndBound(problem, seeds, scale=scale)
    steps = []
    cert = bb.run(gap=0.0, progress=steps.append, every=0.0, batch=16)
    return bb, cert, [st.upper_bound for st in steps]


def _ancestors(tree):
    """members[node] as a boolean (nodes, faces) matrix."""
    inside = np.zeros((len(tree.children), tree.n_faces), dtype=bool)
    inside[np.arange(tree.n_faces), np.arange(tree.n_faces)] = True
    for i in range(tree.n_faces, len(tree.children)):
        inside[i] = inside[tree.children[i]].any(axis=0)
    return inside


def _node_violations(bb, enum, values, samples=300, seed=0):
    """Walk random root-to-leaf paths of the branch and bound (plus the optimum's own path) and count
    the tuples whose bound is below the best exact objective of a grasp inside them."""
    rng = np.random.default_rng(seed)
    inside = _ancestors(bb.tree)
    best = int(np.argmax(values))
    target = enum.rows[best]
    bad = checked = 0
    for walk in range(samples // 10 + 1):
        t = np.full(3, bb.tree.root, dtype=np.int64)
        while True:
            kids = bb.children(t) if not bb.tree.is_leaf(t).all() else np.zeros((0, 3), dtype=np.int64)
            for node in [t, *kids[rng.permutation(len(kids))[:2]]] if walk else [t]:
                # grasps in the tuple: every slot's face inside its set (multisets: any assignment)
                masks = inside[node][:, enum.rows]  # (3 slots, G grasps, 3 faces)
                hit = np.zeros(len(enum.rows), dtype=bool)
                for perm in itertools.permutations(range(3)):
                    hit |= masks[0, :, perm[0]] & masks[1, :, perm[1]] & masks[2, :, perm[2]]
                if hit.any():
                    checked += 1
                    bad += bool(bb.bounder.bound(node[None])[0] < values[hit].max() - 1e-12)
            if not len(kids):
                break
            if walk == 0:  # the path down to the optimum
                t = next(k for k in kids if _covers(inside, k, target))
            else:
                t = kids[rng.integers(len(kids))]
    return bad, checked


def _covers(inside, tuple_, faces):
    """Whether some assignment of `faces` to the tuple's sets puts each face in its own slot's set."""
    return any(all(inside[tuple_[j], faces[p[j]]] for j in range(3)) for p in itertools.permutations(range(3)))


def test_certified_optimum_is_the_enumerated_optimum(feasible_case):
    h, problem, enum = feasible_case
    truth = float(enum.values().max())
    bb, cert, uppers = _certify(problem())
    assert cert.exhausted and cert.proven_optimal and cert.stopped == "exhausted"
    assert cert.best == pytest.approx(truth, abs=TOL)
    got = sorted(cert.faces)
    assert enum.values()[np.flatnonzero((enum.rows == got).all(axis=1))[0]] == pytest.approx(truth, abs=TOL)
    assert len(uppers) > 10
    assert min(uppers) >= truth - TOL  # the open bound never fell below the optimum
    assert all(a >= b - 1e-12 for a, b in zip(uppers, uppers[1:], strict=False))  # and never rose
    assert cert.nodes < 0.1 * len(enum.rows) * 27  # it pruned: far fewer tuples than grasps x depth


def test_every_sampled_node_bounds_its_grasps(feasible_case, paper_case):
    for _, problem, enum in (feasible_case, paper_case):
        bb = certification.BranchAndBound(problem())
        bad, checked = _node_violations(bb, enum, enum.values())
        assert checked > 50 and bad == 0


def test_paper_objective_optimum(paper_case):
    h, problem, enum = paper_case
    truth = float(enum.values().max())
    bb, cert, uppers = _certify(problem())
    assert cert.exhausted and cert.best == pytest.approx(truth, abs=TOL)
    assert min(uppers) >= truth - TOL


def test_allowed_faces_restrict_the_space(feasible_case):
    h, problem, enum = feasible_case
    allowed = np.random.default_rng(3).random(h.levels[0].n_faces) < 0.7
    truth = float(enum.values(allowed).max())
    assert truth < float(enum.values().max())  # the mask removes the unrestricted optimum
    bb, cert, uppers = _certify(problem(allowed))
    assert cert.best == pytest.approx(truth, abs=TOL) and all(allowed[cert.faces])
    assert min(uppers) >= truth - TOL


def test_a_tightened_bound_fails_these_checks(feasible_case, monkeypatch):
    """Two mutants. Q's bound scaled by 0.97: the node check catches it (the optimum's own leaf, its
    facets being directions, is bounded below its Q). R's lower bound raised by a quarter (a claim that
    the contacts lie further apart than they can): it prunes tuples holding the optimum, which lies
    near the reach bound, and the optimum check fails."""
    h, problem, enum = feasible_case
    values = enum.values()
    truth = float(values.max())
    bb = certification.BranchAndBound(problem(), [enum.rows[int(np.argmax(values))]], scale=0.97)
    bad, checked = _node_violations(bb, enum, values, samples=20)
    assert bad > 0
    real = certification.reach_lower_bound
    monkeypatch.setattr(certification, "reach_lower_bound", lambda c, r: 1.25 * real(c, r))
    monkeypatch.setattr(certification, "ENUMERATE", 0)  # every tuple split down to its grasps by this bound
    bb, cert, uppers = _certify(problem())
    assert cert.best < truth - TOL and min(uppers) < truth - TOL
    bad, checked = _node_violations(bb, enum, values)
    assert bad > 0


def test_union_descent_tightens_and_a_dropped_set_is_caught(feasible_case, monkeypatch):
    """The union-hull descent only ever lowers the direction-set bound, lowers it on most tuples, and
    reaches the optimum with fewer tuples bounded. A descent over part of the union (one set's faces
    left out: a claim that a contact cannot use faces it can) is caught by the node check."""
    h, problem, enum = feasible_case
    with_descent = certification.BranchAndBound(problem(), descend=True)
    plain = certification.BranchAndBound(problem(), descend=False)
    rng = np.random.default_rng(1)
    inner = np.flatnonzero(~with_descent.tree.is_leaf(np.arange(len(with_descent.tree.children))))
    tuples = np.sort(rng.choice(inner, size=(400, 3)), axis=1)
    a, b = with_descent.bounder.bound(tuples), plain.bounder.bound(tuples)
    both = np.isfinite(a) & np.isfinite(b)
    assert np.all(a[both] <= b[both] + 1e-15) and np.mean(a[both] < b[both] - 1e-6) > 0.5
    _, cert_d, _ = _certify(problem())
    plain_bb = certification.BranchAndBound(problem(), descend=False)
    cert_p = plain_bb.run(gap=0.0, batch=16)
    assert cert_d.best == pytest.approx(cert_p.best, abs=TOL) and cert_d.nodes < cert_p.nodes
    real = certification.union_descent

    def partial(w, faces, start, decide):
        return real(w, faces[: len(faces) * 2 // 3], start, decide)

    monkeypatch.setattr(certification, "union_descent", partial)
    bad, checked = _node_violations(certification.BranchAndBound(problem()), enum, enum.values())
    assert checked > 50 and bad > 0


def _large_descents(monkeypatch) -> list[bool]:
    """No enumeration, DESCENT_FACES = 16, and a list that records, per union descent, whether its
    tuple held more than 16 faces (a descent at the top)."""
    real, large = certification.union_descent, []

    def counted(w, faces, start, decide):
        large.append(len(faces) > 16)
        return real(w, faces, start, decide)

    monkeypatch.setattr(certification, "union_descent", counted)
    monkeypatch.setattr(certification, "ENUMERATE", 0)
    monkeypatch.setattr(certification, "DESCENT_FACES", 16)
    return large


def test_descents_at_the_top_keep_the_optimum(feasible_case, monkeypatch):
    """Tuples larger than DESCENT_FACES are descended once they reach the top of the search (up to
    DESCENT_TOP faces): with a tiny DESCENT_FACES (so most tuples take that path) and no enumeration,
    the search still exhausts to the enumerated optimum, its open bound never below it; and those
    large tuples' descents happen only with DESCENT_TOP above DESCENT_FACES."""
    h, problem, enum = feasible_case
    truth = float(enum.values().max())
    large = _large_descents(monkeypatch)
    bb, cert, uppers = _certify(problem())
    assert cert.exhausted and cert.best == pytest.approx(truth, abs=TOL)
    assert min(uppers) >= truth - TOL and sum(large) > 20
    monkeypatch.setattr(certification, "DESCENT_TOP", 16)
    large.clear()
    _, without, _ = _certify(problem())
    assert without.best == pytest.approx(truth, abs=TOL) and sum(large) == 0 and len(large) > 0


def test_top_descents_stop_where_they_do_not_prune(feasible_case, monkeypatch):
    """A size class of tuples whose descents at the top prune less than TOP_PRUNE_RATE is split
    instead, except one tuple in TOP_PROBE, descended to keep measuring: the search still exhausts to
    the enumerated optimum, and the large tuples' descents are at most the probes."""
    h, problem, enum = feasible_case
    truth = float(enum.values().max())
    large = _large_descents(monkeypatch)
    monkeypatch.setattr(certification, "TOP_PRUNE_RATE", 2.0)  # no class ever keeps its descents
    bb, cert, uppers = _certify(problem())
    assert cert.exhausted and cert.best == pytest.approx(truth, abs=TOL) and min(uppers) >= truth - TOL
    probes = int((bb._top_skipped[1:] // certification.TOP_PROBE).sum())
    assert probes > 0 and 0 < sum(large) <= probes


def test_a_class_whose_descents_fail_keeps_only_its_probes(feasible_case):
    """The running prune rate of a size class falls below TOP_PRUNE_RATE after a run of descents that
    prune nothing, and then only every TOP_PROBE-th tuple of that class is descended; prunes bring
    the class back."""
    bb = certification.BranchAndBound(feasible_case[1]())
    tuples = np.full((64, 3), bb.tree.root, dtype=np.int64)
    go, size = bb._top_descents(tuples)
    assert go.all()
    c = int(size[0])
    bb._learn_top(np.full(2000, c), np.zeros(2000, dtype=bool))
    assert bb._top_rate[c] < certification.TOP_PRUNE_RATE
    go, _ = bb._top_descents(np.repeat(tuples, 2, axis=0))
    assert go.sum() == 128 // certification.TOP_PROBE
    bb._learn_top(np.full(2000, c), np.ones(2000, dtype=bool))
    assert bb._top_descents(tuples)[0].all()


def test_the_budget_counts_the_given_clock(feasible_case):
    """`clock` is what the time budget and the certificate's seconds count: a clock that ticks one
    second per reading stops the search after a handful of readings, with its seconds."""
    h, problem, enum = feasible_case
    ticks = itertools.count()
    cert = certification.BranchAndBound(problem()).run(
        gap=0.0, time_budget=5, every=1e9, clock=lambda: float(next(ticks))
    )
    assert cert.stopped == "time budget" and 5 <= cert.seconds <= 7
    wall = certification.BranchAndBound(problem()).run(gap=0.0, time_budget=30)
    assert wall.exhausted and wall.seconds < 30
    with pytest.raises(GraspkitError, match="clock: must be a function"):
        certification.certify(shapes.bean(0), clock=5)


def _enumeration_misses(bb, enum, values, tuples, above):
    """Grasps of the tuples that score above `above` but are missing from `BranchAndBound.enumerate`'s
    leaves or bounded below their exact objective; and the leaves that are no grasp of any tuple."""
    inside = _ancestors(bb.tree)
    rows, bounds = bb.enumerate(tuples, above)
    leaves = {tuple(r): b for r, b in zip(rows.tolist(), bounds.tolist(), strict=True)}
    missed, held = 0, set()
    for t in tuples:
        masks = inside[t][:, enum.rows]
        hit = np.zeros(len(enum.rows), dtype=bool)
        for perm in itertools.permutations(range(3)):
            hit |= masks[0, :, perm[0]] & masks[1, :, perm[1]] & masks[2, :, perm[2]]
        held |= {tuple(r) for r in enum.rows[hit].tolist()}
        for g in np.flatnonzero(hit & (values > above)):
            b = leaves.get(tuple(enum.rows[g].tolist()))
            missed += b is None or b < values[g] - 1e-12
    return missed, len(set(leaves) - held), len(leaves), len(held)


def test_enumeration_keeps_every_grasp_that_can_beat_the_best(feasible_case, paper_case):
    """Small tuples are replaced by their grasps, each bounded alone: every grasp above the threshold
    is among them with a bound at least its exact objective (Qhull's route), nothing else is, and most
    grasps are ruled out. Bounds scaled by 0.97 (a mutant) lose grasps that can beat it."""
    rng = np.random.default_rng(2)
    for _, problem, enum in (feasible_case, paper_case):
        values = enum.values()
        finite = values[np.isfinite(values)]
        bb = certification.BranchAndBound(problem())
        nodes = np.arange(len(bb.tree.children))
        tuples = np.sort(rng.choice(nodes[bb.tree.size[nodes] >= 2], size=(300, 3)), axis=1)
        inside = _ancestors(bb.tree)
        apart = [
            all(a == b or not (inside[a] & inside[b]).any() for a, b in itertools.combinations(t, 2)) for t in tuples
        ]
        small = (bb.grasp_count(tuples) <= certification.ENUMERATE) & (bb.grasp_count(tuples) >= 8)
        tuples = tuples[small & np.array(apart)][:60]  # as in the search: sets the same or disjoint
        above = float(np.quantile(finite, 0.8))
        missed, foreign, kept, held = _enumeration_misses(bb, enum, values, tuples, above)
        assert len(tuples) >= 20 and missed == 0 and foreign == 0
        assert kept < 0.5 * held  # it rules grasps out
        mutant = certification.BranchAndBound(problem(), scale=0.97)
        assert _enumeration_misses(mutant, enum, values, tuples, above)[0] > 0


def test_reach_lower_bound_is_below_every_reach():
    rng = np.random.default_rng(0)
    centers = rng.normal(size=(2000, 3, 3))
    radius = rng.random((2000, 3)) * 0.5
    lb = certification.reach_lower_bound(centers, radius)
    for _ in range(20):
        d = rng.normal(size=(2000, 3, 3))
        d *= (radius * rng.random((2000, 3)) ** (1 / 3) / np.linalg.norm(d, axis=2))[..., None]
        assert np.all(centroid_reach(centers + d) >= lb)
    exact = certification.reach_lower_bound(centers, np.zeros((2000, 3)))
    assert np.median(exact / centroid_reach(centers)) > 0.95  # tight for points


def test_api_returns_a_result_with_the_certificate(tmp_path):
    import graspkit

    res = graspkit.certify(shapes.bean(0), reach=0.3, levels=1, top_faces=10, fingertip=False, cache=False, gap=0.0)
    c = res.doc["certificate"]
    assert c["proven_optimal"] and c["exhausted"] and c["gap"] == 0.0
    assert c["best"] == pytest.approx(res.doc["grasp"]["quality"], abs=TOL)
    assert c["upper_bound"] >= c["best"] and c["objective"] == "feasible" and c["relaxations"]
    out = tmp_path / "r.json"
    res.to_json(str(out))
    assert json.loads(out.read_text())["certificate"]["nodes"] == c["nodes"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--gap", "1.5"], "--gap"), (["--time-budget", "-1"], "--time-budget"), (["--mu", "-1"], "--mu")],
)
def test_cli_bad_input_is_one_line(args, needle):
    proc = subprocess.run([sys.executable, "-m", "graspkit", "certify", *args], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": os.getcwd()}, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert needle in proc.stderr and "Traceback" not in proc.stderr


def test_cli_writes_the_certificate(tmp_path):
    mesh = tmp_path / "bean.off"
    shapes.write_off(str(mesh), *shapes.bean(0))
    out = tmp_path / "c.json"
    proc = subprocess.run(
        [sys.executable, "-m", "graspkit", "certify", str(mesh), "--reach", "0.3", "--levels", "1", "--top-faces",
         "10", "--no-collision", "--gap", "0", "--time-budget", "60", "--json", str(out)],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": os.getcwd()}, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert doc["certificate"]["proven_optimal"] and doc["params"]["method"] == "certify"
    assert "certificate: best" in proc.stdout and "nodes" in proc.stderr


@pytest.mark.slow
def test_cli_no_grasp_exits_3_and_an_exhausted_search_says_optimal(tmp_path):
    """As `graspkit run`: a certified result without a usable grasp exits 3 (r = 0.2 on the 80-face bean:
    no reachable grasp is force-closed); an exhausted search says "proven optimal", not "within 0%"."""
    mesh = tmp_path / "bean1.off"
    shapes.write_off(str(mesh), *shapes.bean(1))
    base = [sys.executable, "-m", "graspkit", "certify", str(mesh), "--levels", "2", "--top-faces", "20",
            "--no-collision", "--gap", "0", "--time-budget", "60"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.run([*base, "--reach", "0.2"], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 3, proc.stderr
    assert "upper bound none" in proc.stdout and "no grasp:" in proc.stdout
    proc = subprocess.run([*base, "--reach", "0.3"], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "proven optimal (exhausted" in proc.stdout and "within 0%" not in proc.stdout


SHARED = ["teapot.off", "bunny.off", "cow.off", "dinopet.off", "genustwo.off", "holyplate.off", "octopus.off",
          "torus30x30.off", "stanford-bunny.obj"]  # fmt: skip


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.parametrize("name", SHARED)
def test_no_grasp_met_exceeds_the_bound(shared_mesh, name):
    """Default runs for a few seeds and uniform sampling never beat the bound of a short certify run."""
    import graspkit

    path = str(shared_mesh(name))
    s = Settings(reach=0.33, fingertip=False)
    res = graspkit.certify(path, s, gap=0.01, time_budget=8)
    bound = res.doc["certificate"]["upper_bound"]
    met = [r["grasp"] for r in res.doc["runs"] if r["grasp"]["force_closed"] and r["grasp"]["reachable"]]
    met += [graspkit.synthesize(path, s, seed=seed).doc["grasp"] for seed in (1, 2)]
    met += [graspkit.sample(path, s, samples=20_000).doc["grasp"]]
    feasible = [g["quality"] for g in met if g["force_closed"] and g["reachable"]]
    assert feasible and max(feasible) <= bound + TOL
