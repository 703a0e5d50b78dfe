"""Open3D, imported where it is first needed: it costs about a second, which `--help`, `plugins`
and a run on a cached hierarchy need not pay. A plain ``import open3d``, so Open3D is exactly as
its package makes it."""

from __future__ import annotations

from typing import Any


def import_open3d() -> Any:
    """The `open3d` module (imported on the first call)."""
    import open3d

    return open3d
