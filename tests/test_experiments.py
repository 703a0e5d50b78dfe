"""`graspkit experiment`: every experiment on a small setting, its outputs, and resuming."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from graspkit import hierarchy, mesh
from graspkit.quality import l1_quality
from graspkit.shapes import bean, write_off
from graspkit.study import experiments
from graspkit.study.experiments import Config, run_experiment
from graspkit.study.store import COLUMNS

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "bean2.off"
    v, f = bean(2)
    write_off(str(path), v * 7.0, f)
    return str(path)


def cfg(**kw) -> Config:
    base = dict(runs=1, levels=[1], top_faces=40, samples=200, contacts=[3, 4], workers=1)
    return Config(**{**base, **kw})


def read(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def check_outputs(out, name: str, summary: dict, n_rows: int) -> list[dict[str, str]]:
    rows = read(out / f"{name}.csv")
    assert len(rows) == n_rows == summary["rows"]
    assert list(rows[0]) == COLUMNS
    assert json.loads((out / f"{name}.json").read_text())["rows"] == n_rows
    assert summary["plots"]
    for png in summary["plots"]:
        assert (out / png).read_bytes()[:8] == PNG and (out / png).stat().st_size > 2000
    return rows


def check_runs(rows: list[dict[str, str]], mesh_path: str) -> None:
    """Q in range and equal to Q recomputed from the reported level-0 faces; flags consistent."""
    h = hierarchy.build(mesh.load(mesh_path), 0)
    lv = h.levels[0]
    for r in rows:
        q, reach = float(r["quality"]), float(r["reachability"])
        assert 0.0 <= q < 1.5 and reach >= 0
        assert r["reachable"] == str(int(reach <= float(r["reach"])))
        assert r["force_closed"] == str(int(q > 1e-7))
        if r["method"] in ("multilevel", "sampling"):
            faces = [int(x) for x in r["faces"].split(";")]
            ref = float(l1_quality(lv.midpoints[faces], lv.normals[faces], h.center)[0])
            assert q == pytest.approx(ref, abs=1e-9)
            assert int(r["evaluations"]) >= 0 and float(r["seconds"]) > 0


def test_levels_and_steps_table(small, tmp_path):
    s = run_experiment("levels", [small], cfg(runs=2, levels=[0, 1, 2]), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "levels", s, 6)
    check_runs(rows, small)
    assert {r["setting"] for r in rows} == {"u=0", "u=1", "u=2"}
    assert {r["levels"] for r in rows} == {"0", "1", "2"} and all(r["neighborhood"] == "1" for r in rows)
    table = s["steps"]["bean2"]
    for r in rows:  # the table's maxima cover every run's per-level steps (listed top level first)
        steps = [int(x) for x in r["steps"].split(";")]
        assert len(steps) == int(r["levels"]) + 1
        for i, st in enumerate(steps):
            assert table[r["levels"]][str(int(r["levels"]) - i)]["max"] >= st
    assert len(s["plots"]) == 3


def test_neighbors_are_ring_sizes(small, tmp_path):
    s = run_experiment("neighbors", [small], cfg(levels=[2]), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "neighbors", s, 3)
    h = hierarchy.build(mesh.load(small), 2, 40)
    for r, level in zip(sorted(rows, key=lambda r: int(r["level"])), h.levels, strict=True):
        # independent count: faces sharing a vertex with face i, i excluded
        counts = [len({j for v in fv for j in np.flatnonzero((level.faces == v).any(axis=1))} - {i})
                  for i, fv in enumerate(level.faces)]  # fmt: skip
        assert int(r["n_faces"]) == level.n_faces
        assert float(r["nb_mean"]) == pytest.approx(np.mean(counts))
        assert float(r["nb_max"]) == max(counts) and float(r["nb_min"]) == min(counts)


def test_complexity_neighborhood_contacts(small, tmp_path):
    s = run_experiment("complexity", [small], cfg(runs=2), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "complexity", s, 2)
    check_runs(rows, small)
    assert all(r["reach"] == "1.0" for r in rows)
    s = run_experiment("neighborhood", [small], cfg(), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "neighborhood", s, 5)
    check_runs(rows, small)
    assert {r["neighborhood"] for r in rows} == {"1", "2", "3", "4", "adaptive"}
    assert all(r["reach"] == "0.133" for r in rows)
    s = run_experiment("contacts", [small], cfg(), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "contacts", s, 2)
    check_runs(rows, small)
    assert sorted(len(r["faces"].split(";")) for r in rows) == [3, 4]


def test_sampling_and_heuristic_pairs(small, tmp_path):
    s = run_experiment("sampling", [small], cfg(), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "sampling", s, 2)
    check_runs(rows, small)
    sm = next(r for r in rows if r["method"] == "sampling")
    assert int(sm["draws"]) >= 200 and sm["reachable"] == "1"
    s = run_experiment("heuristic", [small], cfg(), str(tmp_path), progress=False)
    rows = check_outputs(tmp_path, "heuristic", s, 40)  # 20 kmeans starts, closing + multilevel each
    check_runs(rows, small)
    by_run: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        by_run.setdefault(r["run"], {})[r["method"]] = r
    assert len(by_run) == 20
    for pair in by_run.values():
        assert pair["closing"]["start"] == pair["multilevel"]["start"]  # the same kmeans start
    d = [float(p["multilevel"]["quality"]) - float(p["closing"]["quality"]) for p in by_run.values()]
    assert s["pairwise"]["bean2"]["multilevel_minus_baseline"]["mean"] == pytest.approx(np.mean(d))


def test_resume_adds_only_missing_runs(small, tmp_path):
    run_experiment("complexity", [small], cfg(runs=1), str(tmp_path), progress=False)
    first = (tmp_path / "complexity.csv").read_text()
    run_experiment("complexity", [small], cfg(runs=3), str(tmp_path), progress=False)
    more = (tmp_path / "complexity.csv").read_text()
    assert more.startswith(first) and len(read(tmp_path / "complexity.csv")) == 3
    run_experiment("complexity", [small], cfg(runs=3), str(tmp_path), progress=False)
    assert (tmp_path / "complexity.csv").read_text() == more  # nothing left to do
    # an interruption mid-write: the last line is cut off; that run is done again, identically
    lines = more.splitlines(keepends=True)
    (tmp_path / "complexity.csv").write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])
    run_experiment("complexity", [small], cfg(runs=3), str(tmp_path), progress=False)
    again = read(tmp_path / "complexity.csv")
    ref = {r["run"]: r for r in csv.DictReader(more.splitlines())}
    assert len(again) == 3
    for r in again:
        assert r["quality"] == ref[r["run"]]["quality"] and r["faces"] == ref[r["run"]]["faces"]


def test_csv_without_the_newest_column_is_upgraded(small, tmp_path):
    run_experiment("complexity", [small], cfg(runs=1), str(tmp_path), progress=False)
    rows = read(tmp_path / "complexity.csv")
    assert int(rows[0]["candidates"]) >= int(rows[0]["evaluations"]) > 0
    old = COLUMNS[:-1]  # what an earlier graspkit wrote
    with open(tmp_path / "complexity.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, old, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    run_experiment("complexity", [small], cfg(runs=2), str(tmp_path), progress=False)
    again = read(tmp_path / "complexity.csv")
    assert [r["run"] for r in again] == ["0", "1"] and again[0]["quality"] == rows[0]["quality"]
    assert again[0]["candidates"] == "" and again[1]["candidates"] != ""


def test_partial_task_rows_are_redone(small, tmp_path):
    """A two-row task (sampling) with only one row written is run again."""
    run_experiment("sampling", [small], cfg(runs=2), str(tmp_path), progress=False)
    text = (tmp_path / "sampling.csv").read_text().splitlines(keepends=True)
    assert len(text) == 5
    (tmp_path / "sampling.csv").write_text("".join(text[:4]))  # run 1 lost its second row
    assert len(experiments.read_rows(str(tmp_path / "sampling.csv"), "sampling")) == 2
    run_experiment("sampling", [small], cfg(runs=2), str(tmp_path), progress=False)
    assert sorted(r["run"] for r in read(tmp_path / "sampling.csv")) == ["0", "0", "1", "1"]


@pytest.mark.slow
def test_cli_parallel_and_errors(small, tmp_path):
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "graspkit", "experiment"]
    p = subprocess.run([*cmd, "complexity", small, "--runs", "2", "--levels", "1", "--top-faces", "40",
                        "--workers", "2", "--out", str(out)], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "complexity [" in p.stderr and len(read(out / "complexity.csv")) == 2
    (out / "levels.csv").write_text("a,b\n1,2\n")
    for args, word in ((["nonsense", small], "nonsense"), (["levels", str(tmp_path / "none.off")], "none.off"),
                       (["levels", small, "--levels", "x"], "--levels"), (["levels", small], "levels.csv")):  # fmt: skip
        p = subprocess.run([*cmd, *args, "--out", str(out)], capture_output=True, text=True)
        assert p.returncode == 2 and word in p.stderr and p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert not (out / "levels.json").exists()


def test_every_experiment_is_a_module_behind_the_interface():
    from graspkit.study.base import Experiment

    assert list(experiments.EXPERIMENTS) == ["levels", "neighbors", "complexity", "neighborhood", "sampling",
                                             "heuristic", "contacts", "feasibility", "best-known", "anytime"]  # fmt: skip
    modules = set()
    for name, exp in experiments.EXPERIMENTS.items():
        assert isinstance(exp, Experiment) and exp.name == name and exp.reproduces
        assert exp.settings(Config())
        modules.add(type(exp).__module__)
    assert len(modules) == len(experiments.EXPERIMENTS)  # one module per experiment


@pytest.mark.slow
def test_feasibility_and_anytime_experiments(small, tmp_path, monkeypatch):
    from graspkit.study import anytime

    s = run_experiment("feasibility", [small], cfg(runs=2), str(tmp_path), progress=False)
    rows = read(tmp_path / "feasibility.csv")
    assert len(rows) == 2 * 4 == s["rows"]  # 2 seeds x (r 0.5, 0.33) x (paper, feasible)
    assert set(s["feasible_share"]) == {f"bean2/r={r}/{o}" for r in (0.5, 0.33) for o in ("paper", "feasible")}
    for r in rows:
        assert r["method"] == r["setting"].split("/")[1]
        assert r["reachable"] == str(int(float(r["reachability"]) <= float(r["reach"])))
    monkeypatch.setattr(anytime, "BUDGET", 0.4)
    s = run_experiment("anytime", [small], cfg(runs=1), str(tmp_path), progress=False)
    assert s["plots"] == ["anytime-anytime.png"]

    def strict(name: str) -> None:
        raise AssertionError(f"{name} in anytime.json")

    summary = json.loads((tmp_path / "anytime.json").read_text(), parse_constant=strict)  # NaN is not JSON
    assert all(g["force_closed_share"] is None for g in summary["groups"])  # its rows carry no flag
    rows = read(tmp_path / "anytime.csv")
    for method in ("graspkit", "sampling"):
        for setting in ("r=0.5", "r=0.133"):
            traj = [r for r in rows if r["method"] == method and r["setting"] == setting]
            assert traj, (method, setting)
            q = [float(r["quality"]) for r in traj]
            t = [float(r["seconds"]) for r in traj]
            assert q == sorted(q) and t == sorted(t)  # best-so-far against time
