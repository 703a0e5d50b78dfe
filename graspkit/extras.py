"""Optional dependencies ("extras"): one place that imports them and says what to install.

The core install carries what ``graspkit run``, reports and the Python API need; Dask (``batch``),
pyarrow and pandas (``parquet``), VTK (``osmesa``) and FastAPI, uvicorn and httpx (``serve``) are
extras. `require` imports one of their modules or raises `MissingExtra` naming the feature and
the ``pip install`` that brings it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from graspkit.errors import MissingExtra

#: Each extra of pyproject.toml and the import names (top-level modules) it provides.
EXTRAS: dict[str, tuple[str, ...]] = {
    "batch": ("dask", "distributed"),
    "parquet": ("pyarrow", "pandas"),
    "osmesa": ("vtkmodules",),
    "serve": ("fastapi", "uvicorn", "httpx"),
}


def install_command(extra: str) -> str:
    """The pip command that installs `extra`."""
    return f"pip install 'graspkit[{extra}]'"


def require(module: str, extra: str, feature: str) -> ModuleType:
    """Import `module` (e.g. ``"distributed"``); `MissingExtra` naming `feature` and `extra` if absent.

    Only a missing module itself (or its top-level package) is reported as a missing extra; an
    ImportError raised inside an installed package propagates unchanged, since no pip install of
    the extra would fix it.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        if exc.name is None or exc.name.split(".")[0] != top:
            raise
        raise MissingExtra(feature, f"needs the {extra} extra: {install_command(extra)}") from None


def available(extra: str) -> bool:
    """Whether every top-level module of `extra` can be imported (without importing it)."""
    import importlib.util

    return all(importlib.util.find_spec(name) is not None for name in EXTRAS[extra])
