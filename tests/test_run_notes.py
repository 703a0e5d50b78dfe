"""What a run says about itself: capped workers, a metric without a fast path."""

from __future__ import annotations

import os

import numpy as np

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


def test_a_metric_without_a_fast_path_is_said_once():
    said: list[str] = []
    res = graspkit.synthesize(icosphere(1), levels=0, fingertip=False, quality=PlainL1(), log=said.append)
    notes = [line for line in said if "no for_level fast path" in line]
    assert len(notes) == 1 and "'PlainL1'" in notes[0], said
    fast = graspkit.synthesize(icosphere(1), levels=0, fingertip=False)
    assert res.grasp.faces.tolist() == fast.grasp.faces.tolist()  # same metric, same grasp, slower route
