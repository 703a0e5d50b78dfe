"""`graspkit warm`: compile every numba kernel into numba's on-disk cache, ahead of the first run."""

from __future__ import annotations

import time

import typer


def warm_command() -> None:
    """Compile graspkit's numba kernels once (into numba's cache), so that no run has to."""
    from graspkit import kernels

    def say(item: kernels.Warmed) -> None:
        how = f"compiled in {item.seconds:.1f} s" if item.compiled else "already in numba's cache"
        typer.echo(f"graspkit: warm: {item.name} {how}")

    t0 = time.perf_counter()
    done = kernels.warm(say)
    compiled = sum(item.compiled for item in done)
    typer.echo(f"graspkit: warm: {len(done)} kernels ready, {compiled} compiled, in {time.perf_counter() - t0:.1f} s")
