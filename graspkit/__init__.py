"""graspkit: multilevel contact-level grasp synthesis (Hang, Stork, Pokorny, Kragic, ICRA 2014).

    import graspkit
    result = graspkit.synthesize("meshes/bean.off", reach=0.5)   # or an Open3D/trimesh mesh, (V, F)
    result.grasp.points, result.grasp.normals, result.grasp.quality

The names below are imported on first use, so ``import graspkit`` (and the command line) stays
fast; see `graspkit.api` for the facade, `graspkit.settings` for every parameter and
`graspkit.plugin` for writing strategies.
"""

from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "load": "graspkit.api",
    "synthesize": "graspkit.api",
    "sample": "graspkit.api",
    "close": "graspkit.api",
    "certify": "graspkit.certification",
    "batch": "graspkit.batch",
    "Settings": "graspkit.settings",
    "Result": "graspkit.result",
    "Grasp": "graspkit.result",
    "RunRecord": "graspkit.result",
    "Mesh": "graspkit.mesh",
    "GraspkitError": "graspkit.errors",
    "register": "graspkit.plugin",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'graspkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = ["__version__", *_EXPORTS]
