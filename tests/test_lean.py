"""graspkit.lean: SciPy's Qhull and k-d tree and numba's njit without the packages around them,
the same objects as the ordinary imports give, and the ordinary imports when the lean way fails."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap


def fresh(code: str) -> dict:
    """Run `code` in a fresh interpreter; it prints one JSON line last, which is returned."""
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


LOADED = "{m: m in sys.modules for m in ('scipy.spatial', 'scipy.linalg', 'scipy.special', 'scipy.sparse')}"


def test_qhull_and_kdtree_come_without_their_packages_and_are_scipys_own():
    out = fresh(
        f"""
        import json, sys
        import numpy as np
        from graspkit import lean
        cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        hull = lean.ConvexHull(cube)
        tree = lean.cKDTree(cube)
        counts = tree.query_ball_point(np.zeros((1, 3)), 1.8, return_length=True)
        before = {LOADED}
        import scipy.spatial, scipy.linalg
        print(json.dumps({{
            "before": before,
            "offsets": sorted(set(np.round(-hull.equations[:, -1], 12).tolist())),
            "facets": len(hull.simplices),
            "counts": counts.tolist(),
            "same": [scipy.spatial.ConvexHull is lean.ConvexHull, scipy.spatial.QhullError is lean.QhullError,
                     scipy.spatial.cKDTree is lean.cKDTree],
            "attributes": [scipy.spatial._qhull is sys.modules["scipy.spatial._qhull"],
                           scipy.spatial._ckdtree is sys.modules["scipy.spatial._ckdtree"],
                           scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]],
            "fallbacks": lean.FALLBACKS,
        }}))
        """
    )
    assert not out["before"]["scipy.spatial"] and not out["before"]["scipy.linalg"]
    assert not out["before"]["scipy.special"]
    assert out["offsets"] == [1.0] and out["facets"] == 12  # 6 square faces of the cube, 2 triangles each
    assert out["counts"] == [8]  # every corner is sqrt(3) = 1.73 from the centre
    assert all(out["same"]) and all(out["attributes"]) and out["fallbacks"] == []


def test_a_qhull_error_is_scipys_error():
    out = fresh(
        """
        import json
        import numpy as np
        from graspkit import lean
        try:
            lean.ConvexHull(np.zeros((5, 3)))  # all points equal: no hull
            raised = None
        except lean.QhullError as exc:
            raised = type(exc).__module__
        print(json.dumps({"raised": raised}))
        """
    )
    assert out["raised"] == "scipy.spatial._qhull"


def test_an_unexpected_scipy_layout_falls_back_to_the_ordinary_import():
    out = fresh(
        """
        import json, sys
        import numpy as np
        from graspkit import lean
        lean._HOMES["ConvexHull"] = ("scipy.spatial._moved_elsewhere", "scipy.spatial")
        lean._BLAS = ("scipy.linalg._no_such_blas",)
        hull = lean.ConvexHull(np.eye(4)[:, :3] * 2 - 0.5)
        import scipy.spatial
        print(json.dumps({"same": lean.ConvexHull is scipy.spatial.ConvexHull, "fallbacks": lean.FALLBACKS,
                          "volume": hull.volume}))
        """
    )
    assert out["same"] and "ConvexHull" in out["fallbacks"] and "scipy.linalg._no_such_blas" in out["fallbacks"]
    assert abs(out["volume"] - 8 / 6) < 1e-12  # the corner tetrahedron with legs of length 2


def test_a_package_imported_before_is_used_as_it_is():
    out = fresh(
        """
        import json, sys
        import scipy.spatial
        from graspkit import lean
        print(json.dumps({"same": lean.cKDTree is scipy.spatial.cKDTree, "fallbacks": lean.FALLBACKS}))
        """
    )
    assert out["same"] and out["fallbacks"] == []


def test_numba_kernels_compile_without_scipy_linalg():
    out = fresh(
        """
        import json, sys
        import numpy as np
        from graspkit import lean

        def total(a):
            s = 0.0
            for x in a:
                s += x
            return s

        kernel = lean.njit(total)
        value = kernel(np.arange(5.0))
        print(json.dumps({"value": value, "linalg": "scipy.linalg" in sys.modules, "fallbacks": lean.FALLBACKS}))
        """
    )
    assert out["value"] == 10.0 and not out["linalg"] and out["fallbacks"] == []


def test_loading_a_mesh_module_does_not_import_numba_until_a_mesh_is_cleaned():
    out = fresh(
        """
        import json, sys
        from graspkit import mesh
        from graspkit.shapes import icosphere
        before = "numba" in sys.modules
        v, f = icosphere(1)
        f = f.copy()
        f[1::3] = f[1::3, ::-1]  # every third face (1, 4, ..., 79) wound the wrong way
        m = mesh.prepare(v, f)
        print(json.dumps({"before": before, "after": "numba" in sys.modules, "notes": list(m.notes),
                          "closed": m.closed}))
        """
    )
    assert not out["before"] and out["after"] and out["closed"]
    assert "re-oriented 27 faces for consistency" in out["notes"]  # face 0 kept as read


KERNEL = """
import numpy as np
from graspkit.lean import njit


@njit(cache=True)
def doubled(n):
    out = np.empty(n)  # an array: numba's runtime (its memory management) is needed
    for i in range(n):
        out[i] = 2.0 * i
    return out
"""


def run_kernel(tmp_path, before: str = "") -> dict:
    """Import the cached kernel module in `tmp_path` in a fresh interpreter and call it."""
    return fresh(
        f"""
        import json, sys
        sys.path.insert(0, {str(tmp_path)!r})
        {before}
        import kern
        from graspkit import lean
        value = kern.doubled(5).tolist()
        stats = kern.doubled.stats
        print(json.dumps({{"value": value, "hits": sum(stats.cache_hits.values()),
                          "misses": sum(stats.cache_misses.values()), "quick_fallbacks": lean.QUICK_FALLBACKS,
                          "registries": "numba.np.arraymath" in sys.modules}}))
        """
    )


def test_a_cached_kernel_loads_without_numbas_compiler_registries(tmp_path):
    (tmp_path / "kern.py").write_text(KERNEL)
    first = run_kernel(tmp_path)
    assert first["value"] == [0.0, 2.0, 4.0, 6.0, 8.0] and first["misses"] == 1 and first["registries"]
    again = run_kernel(tmp_path)
    assert again["value"] == [0.0, 2.0, 4.0, 6.0, 8.0] and again["hits"] == 1 and again["misses"] == 0
    assert not again["registries"] and again["quick_fallbacks"] == []  # loaded without the target's set-up


def test_a_kernel_that_does_not_load_the_quick_way_is_loaded_numbas_way(tmp_path):
    (tmp_path / "kern.py").write_text(KERNEL)
    run_kernel(tmp_path)  # compiled and cached
    broken = (
        "from numba.core.caching import FunctionCache\n"
        "def fail(self, sig, target_context):\n"
        "    raise RuntimeError('numba internals changed')\n"
        "FunctionCache._load_overload = fail"
    )
    out = run_kernel(tmp_path, before=broken.replace("\n", "\n        "))
    assert out["value"] == [0.0, 2.0, 4.0, 6.0, 8.0] and out["quick_fallbacks"] == ["doubled"]
    assert out["misses"] == 1 and out["registries"]  # numba's own set-up, then it compiled


def test_numba_compiles_as_usual_after_a_quick_load(tmp_path):
    (tmp_path / "kern.py").write_text(KERNEL)
    run_kernel(tmp_path)
    out = fresh(
        f"""
        import json, sys
        import numpy as np
        sys.path.insert(0, {str(tmp_path)!r})
        import kern
        from graspkit import lean
        loaded = kern.doubled(3).tolist()

        def cumulative(a):
            return np.cumsum(a * 2.0)  # compiled now: needs numba's registries, set up by the compiler

        fresh_kernel = lean.njit(cumulative)
        print(json.dumps({{"loaded": loaded, "compiled": fresh_kernel(np.arange(4.0)).tolist(),
                          "again": kern.doubled(2).tolist()}}))
        """
    )
    assert out == {"loaded": [0.0, 2.0, 4.0], "compiled": [0.0, 2.0, 6.0, 12.0], "again": [0.0, 2.0]}
