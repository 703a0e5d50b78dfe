"""What a run says about itself: capped workers, a metric without a fast path."""

from __future__ import annotations

import os

import numpy as np
import pytest

import graspkit
from graspkit.quality import l1_quality
from graspkit.shapes import icosphere


class PlainL1:
    """Q_mu without the per-level fast path: the search scores every candidate through __call__."""

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        return l1_quality(points, normals, center, 1.0, 8)


def test_more_workers_than_cores_or_runs_are_capped_and_said():
    said: list[str] = []
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    res = graspkit.synthesize(icosphere(1), levels=0, fingertip=False, restarts=2, workers=1000, log=said.append)
    capped = [line for line in said if "--workers 1000 capped at" in line]
    assert len(capped) == 1 and f"capped at {min(cores, 2)} " in capped[0], said
    same = graspkit.synthesize(icosphere(1), levels=0, fingertip=False, restarts=2, workers=1)
    assert [r.grasp.faces.tolist() for r in res.runs] == [r.grasp.faces.tolist() for r in same.runs]  # same runs
    said.clear()
    graspkit.synthesize(icosphere(1), levels=0, fingertip=False, restarts=1, workers=1, log=said.append)
    assert not [line for line in said if "capped" in line]


@pytest.mark.slow  # about 50 s: a whole search on exact hulls without the fast path
def test_a_metric_without_a_fast_path_is_said_once():
    said: list[str] = []
    res = graspkit.synthesize(icosphere(1), levels=0, fingertip=False, quality=PlainL1(), log=said.append)
    notes = [line for line in said if "no for_level fast path" in line]
    assert len(notes) == 1 and "'PlainL1'" in notes[0], said
    fast = graspkit.synthesize(icosphere(1), levels=0, fingertip=False)
    assert res.grasp.faces.tolist() == fast.grasp.faces.tolist()  # same metric, same grasp, slower route


def test_each_long_stage_of_a_large_mesh_is_announced_before_it_starts(tmp_path, monkeypatch):
    from graspkit import api
    from graspkit.shapes import bean, write_off

    path = tmp_path / "bean.off"
    write_off(str(path), *bean(3))  # 1,280 faces; "large" is lowered to that for the test
    monkeypatch.setattr(api, "LARGE_MESH", 1000)
    monkeypatch.setattr(api, "LARGE_FILE", 1000)
    said: list[str] = []
    graspkit.synthesize(str(path), levels=2, fingertip=True, cache=False, log=said.append)
    reading = [i for i, line in enumerate(said) if "reading" in line and "MiB" in line]
    building = [
        i for i, line in enumerate(said) if "1280 faces read and cleaned" in line and "building the hierarchy" in line
    ]
    fingertip = [i for i, line in enumerate(said) if "checking the fingertip model at 1280 faces" in line]
    planned = [i for i, line in enumerate(said) if "faces per level" in line]
    assert len(reading) == len(building) == len(fingertip) == len(planned) == 1, said
    assert reading[0] < building[0] < fingertip[0] < planned[0]  # in the order the stages run
    said.clear()
    monkeypatch.setattr(api, "LARGE_MESH", 10**9)
    monkeypatch.setattr(api, "LARGE_FILE", 10**12)
    graspkit.synthesize(str(path), levels=2, fingertip=False, cache=False, log=said.append)
    assert not [line for line in said if "reading" in line or "building the hierarchy" in line]  # small: quiet


@pytest.mark.slow  # about 30 s: a run long enough for progress lines
def test_a_slow_metric_shows_progress_within_a_run(monkeypatch):
    from graspkit import api
    from graspkit.shapes import bean

    monkeypatch.setattr(api, "LEVEL_PROGRESS_EVERY", 0.0)  # every level, for the test
    said: list[str] = []
    res = graspkit.synthesize(bean(2), levels=2, fingertip=False, objective="paper", quality=PlainL1(), log=said.append)
    levels = [line for line in said if line.startswith("graspkit: search: level ")]
    assert [int(line.split()[3]) for line in levels] == [2, 1, 0], said  # top down, one line per level
    assert res.runs[0].levels[-1]["level"] == 0
    said.clear()
    graspkit.synthesize(bean(2), levels=2, fingertip=False, objective="paper", log=said.append)
    assert not [line for line in said if line.startswith("graspkit: search: level ")]  # fast metrics: quiet
