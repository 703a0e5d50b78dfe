"""Memory and time per stage as meshes grow to a million faces (issue 16, target 4).

    GRASPKIT_SHARED=../shared python bench/bench_scale.py [--mesh stanford-bunny.obj] [--steps 0 1 2]

The shared mesh is subdivided (each triangle into four at its edge midpoints, `steps` times: the
69,451-face bunny becomes 277,804 and 1,111,216 faces), written as binary PLY, and `graspkit run`
is started on it as its own process, uncached (hierarchy and fingertip masks built), with default
options. Reported per size: wall seconds, the JSON's time per stage (load, hierarchy, fingertip,
search) and the process's peak resident memory.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One midpoint subdivision: each triangle into four, shared edge midpoints."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mids = len(vertices) + inverse.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
    v = np.vstack([vertices, vertices[unique].mean(axis=1)])
    a, b, c = faces.T
    ab, bc, ca = mids.T
    f = np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return v, f


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\nproperty float64 x\n"
              f"property float64 y\nproperty float64 z\nelement face {len(faces)}\n"
              "property list uchar int32 vertex_indices\nend_header\n")  # fmt: skip
    rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"], rec["i"] = 3, faces
    with open(path, "wb") as fh:
        fh.write(header.encode())
        fh.write(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
        fh.write(rec.tobytes())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", default="stanford-bunny.obj")
    ap.add_argument("--steps", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench_scale: set GRASPKIT_SHARED to the shared folder (its meshes/ are used)")
    from graspkit import readers

    vertices, faces = readers.read_mesh(Path(shared) / "meshes" / args.mesh)
    scratch = Path(tempfile.mkdtemp(prefix="graspkit-scale-"))
    print(f"{args.mesh}: uncached `graspkit run` (defaults, fingertip on, one worker) per subdivision")
    print("   faces   wall s  load s  hier s  tip s  search s  peak MiB")
    for steps in sorted(args.steps):
        v, f = vertices, faces
        for _ in range(steps):
            v, f = subdivide(v, f)
        path = scratch / f"{Path(args.mesh).stem}-x{4**steps}.ply"
        write_ply(path, v, f)
        out = scratch / "r.json"
        env = {**os.environ, "GRASPKIT_CACHE": str(scratch / f"cache{steps}")}
        t0 = time.perf_counter()
        # a fresh wrapper per size reports the peak of its own single child
        code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
                "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")  # fmt: skip
        proc = subprocess.run([sys.executable, "-c", code, sys.executable, "-m", "graspkit", "run", str(path), "-q",
                               "--workers", "1", "--json", str(out)], env=env, check=True, capture_output=True,
                              text=True)  # fmt: skip
        wall = time.perf_counter() - t0
        peak = int(proc.stdout.strip().splitlines()[-1]) / 1024
        t = json.loads(out.read_text())["timings"]
        print(f"{len(f):8d} {wall:8.1f} {t['load_s']:7.1f} {t['hierarchy_s']:7.1f} {t.get('collision_s', 0):6.1f} "
              f"{t['search_s']:9.2f} {peak:9.0f}")  # fmt: skip
        path.unlink()
    print(f"machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
