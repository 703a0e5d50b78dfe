"""The off-screen PNG report of a saved result file: views, search paths, hierarchy, landscape, plots.

`graspkit.Result.from_json` reads a result (e.g. one `graspkit run --json` or `graspkit batch`
wrote); `report(directory)` re-loads its mesh, rebuilds the hierarchy from the result's parameters
and writes PNGs and an index.html without a display or GPU. Without any working renderer the plots
are still written, with a line saying what to install. The command line's equivalent is
`graspkit report RESULT.json --out DIR`.

    python examples/report_for_result.py [OUT_DIR] [RESULT.json]   # writes OUT_DIR/report/
"""

from __future__ import annotations

import sys
from pathlib import Path

import graspkit

MESH = Path(__file__).resolve().parent.parent / "meshes" / "bean.off"


def main(out: Path, result_file: Path | None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if result_file is None:  # make one, as `graspkit run meshes/bean.off --json bean.json` would
        result_file = out / "bean.json"
        graspkit.synthesize(MESH, restarts=2, fingertip=False).to_json(result_file)
    result = graspkit.Result.from_json(result_file)
    print(result)
    result.report(out / "report", width=480, height=360, log=print)
    print("wrote", ", ".join(sorted(p.name for p in (out / "report").iterdir())))


if __name__ == "__main__":
    main(
        Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"),
        Path(sys.argv[2]) if len(sys.argv) > 2 else None,
    )
