"""A typed use of graspkit, checked by ``mypy --strict`` (tests/test_package.py).

python examples/typed_example.py        # the packaged bean, a few seconds
"""

from __future__ import annotations

import graspkit


def best_quality(settings: graspkit.Settings, mesh: str | None = None) -> float:
    """The quality Q of the best grasp `synthesize` finds on `mesh` (default: the packaged bean)."""
    seen: list[graspkit.Run] = []

    def progress(done: int, total: int | None, run: graspkit.Run) -> None:
        seen.append(run)

    result: graspkit.Result = graspkit.synthesize(mesh, settings, progress=progress)
    grasp: graspkit.Grasp = result.grasp
    assert len(seen) == len(result.runs)
    return float(grasp.quality)


def main() -> None:
    settings = graspkit.Settings(restarts=2, seed=1)
    try:
        q = best_quality(settings)
    except graspkit.GraspkitError as exc:  # also a ValueError
        raise SystemExit(f"graspkit: error: {exc}") from None
    print(f"best grasp Q = {q:.4f}")


if __name__ == "__main__":
    main()
