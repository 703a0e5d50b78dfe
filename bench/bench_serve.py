"""What a robot's planner waits for from `graspkit serve` (issue 28): latency and throughput.

    python bench/bench_serve.py [--requests 10] [--per-client 2] [--runs 3]

A `graspkit serve` process on 127.0.0.1 (the shipped bean under --mesh-root, so after the first
request its worker holds the hierarchy and fingertip masks in memory); httpx clients; seeds vary
per request. Reported, all from this one invocation:

- 1 client, `--requests` sequential requests: p50/p95 wall latency, against the search time
  inside the same request (the document's ``timings.search_s``) and the whole time inside the
  worker (``prepare_s + search_s``); the difference is the service's overhead per request.
- 8 concurrent clients (`--per-client` requests each): p50/p95 latency (queueing included).
- throughput (requests/s of the 8 clients) with --workers 2 against --workers 1.
- `graspkit run` as a process on the same mesh (`--runs` times, hierarchy cached on disk).
"""

from __future__ import annotations

import argparse
import os
import re
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
MESHES = ROOT / "meshes"


def start(workers: int) -> tuple[subprocess.Popen[str], str]:
    """A `graspkit serve` with `workers` workers on a free port, and its URL once warm."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "graspkit", "serve", "--port", "0", "--workers", str(workers),
           "--mesh-root", str(MESHES)]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
    end = time.monotonic() + 300
    while time.monotonic() < end:
        if select.select([proc.stdout], [], [], 1.0)[0]:
            match = re.search(r"listening on (http://\S+)", proc.stdout.readline())
            if match:
                return proc, match.group(1)
        if proc.poll() is not None:
            raise SystemExit(f"graspkit serve exited {proc.returncode}")
    raise SystemExit("graspkit serve did not start")


def stop(proc: subprocess.Popen[str]) -> None:
    proc.send_signal(signal.SIGTERM)
    proc.wait(60)


def request(client: httpx.Client, seed: int) -> tuple[float, float, float]:
    """(wall latency, search_s, prepare_s + search_s) of one grasp request on the bean."""
    t0 = time.perf_counter()
    r = client.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"seed": seed}})
    wall = time.perf_counter() - t0
    r.raise_for_status()
    timings = r.json()["timings"]
    return wall, timings["search_s"], timings["prepare_s"] + timings["search_s"]


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def concurrent(url: str, clients: int, per_client: int) -> tuple[list[float], float]:
    """Latencies of `clients` threads each making `per_client` requests, and the requests per second."""
    walls: list[float] = []
    lock = threading.Lock()

    def one(c: int) -> None:
        with httpx.Client(base_url=url, timeout=600) as client:
            for i in range(per_client):
                wall = request(client, 1000 + c * per_client + i)[0]
                with lock:
                    walls.append(wall)

    threads = [threading.Thread(target=one, args=(c,)) for c in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return walls, len(walls) / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=10)
    parser.add_argument("--per-client", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    ms = 1000.0

    proc, url = start(2)
    try:
        with httpx.Client(base_url=url, timeout=600) as client:
            request(client, 0)  # the worker that answers now holds the bean
            rows = [request(client, 1 + i) for i in range(args.requests)]
        walls, search, inside = ([r[k] for r in rows] for k in range(3))
        print(f"1 client, {args.requests} requests: latency p50 {pct(walls, .5) * ms:.0f} ms, "
              f"p95 {pct(walls, .95) * ms:.0f} ms; search_s p50 {pct(search, .5) * ms:.0f} ms; "
              f"in the worker p50 {pct(inside, .5) * ms:.0f} ms; overhead (latency - search) p50 "
              f"{statistics.median(w - s for w, s in zip(walls, search, strict=True)) * ms:.0f} ms")  # fmt: skip
        walls8, rate2 = concurrent(url, 8, args.per_client)
        print(f"8 clients x {args.per_client}, 2 workers: latency p50 {pct(walls8, .5) * ms:.0f} ms, "
              f"p95 {pct(walls8, .95) * ms:.0f} ms; {rate2:.2f} requests/s")  # fmt: skip
    finally:
        stop(proc)

    proc, url = start(1)
    try:
        with httpx.Client(base_url=url, timeout=600) as client:
            request(client, 0)
        walls1, rate1 = concurrent(url, 8, args.per_client)
        print(f"8 clients x {args.per_client}, 1 worker: latency p50 {pct(walls1, .5) * ms:.0f} ms, "
              f"p95 {pct(walls1, .95) * ms:.0f} ms; {rate1:.2f} requests/s")  # fmt: skip
    finally:
        stop(proc)
    print(f"throughput, 2 workers / 1 worker: {rate2 / rate1:.2f}x")

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = Path(tempfile.mkdtemp()) / "r.json"
    cmd = [sys.executable, "-m", "graspkit", "run", str(MESHES / "bean.off"), "--json", str(out), "-q"]
    subprocess.run([*cmd, "--seed", "0"], env=env, check=True, cwd=tempfile.gettempdir())  # the disk cache warm
    runs = []
    for i in range(args.runs):
        t0 = time.perf_counter()
        subprocess.run([*cmd, "--seed", str(1 + i)], env=env, check=True, cwd=tempfile.gettempdir())
        runs.append(time.perf_counter() - t0)
    print(f"graspkit run as a process ({args.runs} runs, cached hierarchy): median {statistics.median(runs) * ms:.0f} ms; "
          f"served p50 is {statistics.median(runs) / pct(walls, .5):.2f}x faster")  # fmt: skip


if __name__ == "__main__":
    main()
