"""Result files that are never half-written: atomic JSON, CSV and PNG, append-only JSON lines."""

from __future__ import annotations

import csv
import io
import json
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write through a synced temporary file and a rename: readers see all or nothing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def run_folder(parent: Path, run: str, now_s: float) -> Path:
    """A new folder for one live trial: ``<UTC time>-<run>``, never an existing one."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now_s))
    name = f"{stamp}-{run or 'norun'}"
    folder, k = parent / name, 1
    while folder.exists():
        k += 1
        folder = parent / f"{name}-{k}"
    folder.mkdir(parents=True)
    return folder


def point_latest(parent: Path, folder: Path, link: str = "latest") -> None:
    """Make ``parent/<link>`` name ``folder`` (a relative symlink, swapped atomically)."""
    tmp = parent / f".{link}.tmp{os.getpid()}"
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(folder.name)
    os.replace(tmp, parent / link)


LOOPBACK = ("127.0.0.1", "localhost", "::1", "0.0.0.0", "")


def stack_key(robot: str, endpoint: str) -> str:
    """A stack's name among live results: its robot id and router port (``r0-7447``),
    with the router's host when that is not this machine (``r0-router-7447``)."""
    address = endpoint.split("#")[0].split("?")[0].rpartition("/")[2]
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    where = port if host in LOOPBACK else f"{host}-{port}"
    return re.sub(r"[^\w.-]", "_", f"{robot}-{where or 'peer'}")


def write_csv_atomic(path: Path, rows: list[dict]) -> None:
    """Rows of a summary table as CSV (header from the first row), atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["empty"])
    writer.writeheader()
    writer.writerows(rows)
    write_bytes_atomic(path, buf.getvalue().encode())


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_bytes_atomic(path, (json.dumps(data, indent=2) + "\n").encode())


class JsonLines:
    """An append-only file of one JSON object per line, safe against a crash mid-line.

    Opening it drops a trailing partial line (left by a killed writer); each
    :meth:`append` writes one whole line, flushes and syncs it.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._repair()
        self._fh = path.open("a")

    def _repair(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with self.path.open("r+b") as fh:
                fh.truncate(keep)

    def records(self) -> Iterator[dict]:
        with self.path.open() as fh:
            for line in fh:
                if line.strip():
                    yield json.loads(line)

    def append(self, record: dict) -> None:
        self._fh.write(json.dumps(record, sort_keys=True) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> JsonLines:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def encode_png(img: np.ndarray) -> bytes:
    """A BGR image as PNG bytes (OpenCV is imported on first use: campaign bookkeeping
    never loads it)."""
    import cv2
    ok, data = cv2.imencode(".png", img)
    if not ok:
        raise OSError("could not encode a PNG image")
    return data.tobytes()


def write_png_atomic(path: Path, img: np.ndarray) -> None:
    """Encode and write a PNG atomically, so a crash never leaves half an image."""
    write_bytes_atomic(path, encode_png(img))
