"""A dataset batch on your own Dask client, resumable: run it twice and the second run reuses everything.

`graspkit.batch` takes a `distributed.Client` you own (a notebook's, a cluster's); without one it
starts its own LocalCluster. Either way, a script must call it under
``if __name__ == "__main__":``: Dask's worker processes import the main module again, and without
the guard each would start the batch anew (``RuntimeError: Nanny failed to start``).

    python examples/dataset_batch.py [OUT_DIR]      # writes OUT_DIR/batch/results/*.json, summary.csv
"""

from __future__ import annotations

import sys
from pathlib import Path

import graspkit

MESHES = Path(__file__).resolve().parent.parent / "meshes"


def main(out: Path) -> None:
    from distributed import Client, LocalCluster

    inputs = sorted(str(p) for p in MESHES.glob("*.off"))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:  # fmt: skip
        rows = graspkit.batch(inputs, out=out / "batch", client=client, timeout=120, reach=0.5, restarts=1)
        for row in rows:
            print(f"{row['name']:28s} {row['status']:8s} Q {row['Q']:.4f} reused {row['reused']}")
        again = graspkit.batch(inputs, out=out / "batch", client=client, timeout=120, reach=0.5, restarts=1)
        print(f"second run: {sum(bool(r['reused']) for r in again)} of {len(again)} results reused")
    print(f"wrote {out / 'batch' / 'summary.csv'}")


if __name__ == "__main__":  # required: Dask's workers import this module again
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
