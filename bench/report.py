"""How every benchmark reports: one JSON document with the machine it ran on."""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def service(name: str, *args: str) -> list[str]:
    """The command of one zencomp service."""
    return [sys.executable, "-m", f"services.{name}", *args]


@contextmanager
def running(commands: list[list[str]]) -> Iterator[list[subprocess.Popen]]:
    """Each command as a quiet process; every one terminated and reaped on the way out."""
    procs = [subprocess.Popen(c, cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for c in commands]
    try:
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)


def machine() -> dict:
    cpu = "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions = {p: metadata.version(p) for p in ("eclipse-zenoh", "pybullet", "numpy")}
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "system": platform.platform(), **versions}


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[index]


def emit(name: str, results: dict, out: str | None = None) -> None:
    """Print the JSON report (and write it to ``out`` when given)."""
    doc = json.dumps({"benchmark": name, "machine": machine(), "results": results}, indent=2)
    print(doc)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(doc + "\n")
    sys.stdout.flush()


def free_port() -> int:
    """A free loopback port for a benchmark's own router."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client_config(endpoint: str, timeout_ms: int = -1):
    """A plain Zenoh client of ``endpoint`` (multicast off) that waits for the router
    (``timeout_ms``, -1: for ever)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    return conf


def latency_stats(values_ms: list[float]) -> dict:
    """n, p50, p99 and max of latencies in ms."""
    if not values_ms:
        return {"n": 0}
    return {"n": len(values_ms), "p50_ms": round(percentile(values_ms, 50), 3),
            "p99_ms": round(percentile(values_ms, 99), 3), "max_ms": round(max(values_ms), 3)}

