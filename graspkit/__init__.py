"""graspkit: multilevel contact-level grasp synthesis (Hang, Stork, Pokorny, Kragic, ICRA 2014).

    import graspkit
    result = graspkit.synthesize()                  # the packaged bean; or a path, an Open3D/trimesh mesh, (V, F)
    result = graspkit.synthesize("part.stl", reach=0.5, restarts=8)
    result.grasp.points, result.grasp.normals, result.grasp.quality

`synthesize(..., progress=f)` calls ``f(done, total, run)`` after every run, with `Run` the run's
record (its seed, start faces, final faces, objective, quality, reachability, per-level records,
``feasible``; ``total`` is None under a time budget). Errors are `GraspkitError` (a `ValueError`),
`MeshNotFound` (also a `FileNotFoundError`) and `MissingExtra` (also an `ImportError`, naming the
``pip install`` of the optional part).

The names below are imported on first use (PEP 562), so ``import graspkit`` and the command line
stay fast; type checkers see them through the ``TYPE_CHECKING`` imports, which name the same
objects. See `graspkit.api` for the facade, `graspkit.settings` for every parameter and
`graspkit.plugin` for writing strategies.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: each public name and the module it lives in
_EXPORTS = {
    "load": "graspkit.api",
    "synthesize": "graspkit.api",
    "sample": "graspkit.api",
    "close": "graspkit.api",
    "default_mesh": "graspkit.api",
    "certify": "graspkit.certification",
    "batch": "graspkit.batching",
    "Settings": "graspkit.settings",
    "Result": "graspkit.result",
    "Grasp": "graspkit.result",
    "RunRecord": "graspkit.result",
    "Run": "graspkit.multilevel",
    "Mesh": "graspkit.mesh",
    "GraspkitError": "graspkit.errors",
    "MeshNotFound": "graspkit.errors",
    "MissingExtra": "graspkit.errors",
    "register": "graspkit.plugin",
    "Client": "graspkit.serve.client",
}

if TYPE_CHECKING:  # the same names, for type checkers (tests/test_package.py checks they match _EXPORTS)
    from graspkit.api import close, default_mesh, load, sample, synthesize
    from graspkit.batching import batch
    from graspkit.certification import certify
    from graspkit.errors import GraspkitError, MeshNotFound, MissingExtra
    from graspkit.mesh import Mesh
    from graspkit.multilevel import Run
    from graspkit.plugin import register
    from graspkit.result import Grasp, Result, RunRecord
    from graspkit.serve.client import Client
    from graspkit.settings import Settings


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'graspkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "Client",
    "Grasp",
    "GraspkitError",
    "Mesh",
    "MeshNotFound",
    "MissingExtra",
    "Result",
    "Run",
    "RunRecord",
    "Settings",
    "__version__",
    "batch",
    "certify",
    "close",
    "default_mesh",
    "load",
    "register",
    "sample",
    "synthesize",
]
