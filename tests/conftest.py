"""Shared fixtures: the shared meshes (through GRASPKIT_SHARED) and brute-force references."""

from __future__ import annotations

import itertools
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent


def shared_dir() -> Path | None:
    value = os.environ.get("GRASPKIT_SHARED")
    return Path(value).resolve() if value else None


@pytest.fixture
def shared_mesh():
    """Path of a mesh in $GRASPKIT_SHARED/meshes; skips, saying why, when it is unavailable."""

    def get(name: str) -> Path:
        base = shared_dir()
        if base is None:
            pytest.skip("GRASPKIT_SHARED is not set: the shared test meshes are not available")
        path = base / "meshes" / name
        if not path.exists():
            pytest.skip(f"{path} does not exist")
        return path

    return get


def cli_in_process(*args: str) -> subprocess.CompletedProcess:
    """`graspkit ARGS` run by typer's test runner in this process: its exit code, stdout and stderr.
    For tests of what a command computes or writes, not of the process (start-up, signals, the
    one-line error formatting of `graspkit.cli.main`), which saves the interpreter's start-up and
    numba's cache loads per call. An exception the command does not turn into an exit code
    propagates, with its traceback, as a failure of the calling test."""
    from typer.testing import CliRunner

    from graspkit.cli import app

    res = CliRunner().invoke(app, list(args), catch_exceptions=False)
    return subprocess.CompletedProcess(["graspkit", *args], res.exit_code, res.stdout, res.stderr)


def brute_force_quality(wrenches: np.ndarray, tol: float = 1e-9) -> float:
    """Q by enumerating every hyperplane through 6 wrenches: independent of Qhull.

    A hyperplane through 6 points with all points on one side is a facet's plane; Q is the
    smallest distance from the origin to such a plane when the origin is strictly inside.
    """
    w = np.asarray(wrenches, dtype=np.float64).reshape(-1, 6)
    best = np.inf
    combos = np.array(list(itertools.combinations(range(len(w)), 6)))
    for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
        a = w[chunk]  # (C, 6, 6)
        # plane n . x = d through the six points: solve a @ x = 1, n = x/|x|, d = 1/|x|
        det = np.linalg.det(a)
        ok = np.abs(det) > 1e-12
        # singular sets: a plane through the origin with every point on one side means the
        # origin is on the hull's boundary, so the grasp is not force-closed
        _, _, vt = np.linalg.svd(a[~ok])
        through = w @ vt[:, -1, :].T  # (N, C')
        if np.any(np.all(through <= 1e-9, axis=0) | np.all(through >= -1e-9, axis=0)):
            return 0.0
        x = np.linalg.solve(a[ok], np.ones((ok.sum(), 6, 1)))[..., 0]
        norm = np.linalg.norm(x, axis=1)
        n, d = x / norm[:, None], 1.0 / norm
        side = w @ n.T - d  # (N, C): <= 0 for all points when the origin's side holds the hull
        facet = np.all(side <= 1e-9, axis=0)
        # planes with the hull on the far side put the origin outside: not force-closed
        outside = np.all(side >= -1e-9, axis=0)
        if np.any(outside & ~facet):
            return 0.0
        if facet.any():
            best = min(best, float(d[facet].min()))
    return best if np.isfinite(best) and best > tol else 0.0


def brute_force_facets(wrenches: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Every facet (n, d) of the hull, n . x <= d inside, one row per facet, by enumerating every
    hyperplane through 6 affinely independent wrenches (null vector by SVD): independent of
    Qhull and of `bounds.cone_facets`."""
    w = np.asarray(wrenches, dtype=np.float64).reshape(-1, 6)
    combos = np.array(list(itertools.combinations(range(len(w)), 6)))
    out = []
    for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
        p = w[chunk]
        _, s, vt = np.linalg.svd(p[:, 1:] - p[:, :1])
        ok = s[:, -1] > 1e-7 * s[:, 0]
        n = vt[ok, -1]
        d = np.einsum("cd,cd->c", n, p[ok, 0])
        side = w @ n.T - d
        below, above = np.all(side <= tol, axis=0), np.all(side >= -tol, axis=0)
        sign = np.where(below, 1.0, -1.0)[below | above]
        out.append(np.c_[n[below | above] * sign[:, None], d[below | above] * sign])
    rows = np.concatenate(out)
    return np.unique(np.round(rows, 7), axis=0)


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Keep the hierarchy cache of test runs out of the user's cache directory."""
    os.environ["GRASPKIT_CACHE"] = str(tmp_path_factory.mktemp("cache"))
