"""Warm ``kpamctl serve`` against the cold command line, in one run on this machine.

Usage: python benchmarks/serve_bench.py [--spec specs/mug_in_box.yaml] [--frame examples/mug_in_box.npz] [--n 20] [--cold 3]

Starts ``kpamctl serve`` on a free loopback port (a child process), sends ``--n`` plan requests for
the frame (perception included: the service perceives the frame each time, with the networks
already loaded) and times each from request to answer; then runs ``kpamctl plan SPEC --rgbd FRAME``
as ``--cold`` fresh processes. Last line: ``warm_plan_median_s=… cold_plan_median_s=… requests=…
ratio=…`` (cold over warm). Issue #22's bar: warm median ≤ 1.0 s.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KPAMCTL = Path(sys.executable).parent / "kpamctl"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(url: str, timeout: float = 120.0) -> None:
    end = time.time() + timeout
    while time.time() < end:
        try:
            with urllib.request.urlopen(url + "/health", timeout=2):
                return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError("kpamctl serve did not come up")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default=str(ROOT / "specs" / "mug_in_box.yaml"))
    ap.add_argument("--frame", default=str(ROOT / "examples" / "mug_in_box.npz"))
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--cold", type=int, default=3)
    args = ap.parse_args()
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen([str(KPAMCTL), "serve", "--port", str(port)], stderr=subprocess.DEVNULL)
    warm: list[float] = []
    try:
        _wait(url)
        body = json.dumps({"spec": args.spec, "rgbd": args.frame}).encode()
        for i in range(args.n):
            t = time.perf_counter()
            req = urllib.request.Request(url + "/plan", data=body, headers={"Content-Type": "application/json"})
            with urllib.request.urlopen(req, timeout=300) as r:
                ans = json.loads(r.read())
            warm.append(time.perf_counter() - t)
            print(f"warm {i + 1:2d}: {warm[-1]:.3f} s  {ans['status']}")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    cold: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.cold):
            t = time.perf_counter()
            subprocess.run([str(KPAMCTL), "plan", args.spec, "--rgbd", args.frame, "-o", f"{tmp}/t{i}.json"],
                           check=True, capture_output=True)
            cold.append(time.perf_counter() - t)
            print(f"cold {i + 1}: {cold[-1]:.3f} s")
    w, c = statistics.median(warm), statistics.median(cold)
    print(f"warm_plan_median_s={w:.3f} cold_plan_median_s={c:.3f} requests={len(warm)} ratio={c / w:.2f}")


if __name__ == "__main__":
    main()
