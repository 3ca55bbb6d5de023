"""Presets the lab writes: safe names, and new files written atomically, never over another."""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path

PRESET_NAME = re.compile(r"[^A-Za-z0-9_-]+")


def sanitize_preset_name(name: str) -> str:
    """Letters, digits, '-' and '_' only (other runs become '-'), at most 64 characters;
    '' when nothing usable is left."""
    stem = str(name).strip()
    if stem.lower().endswith(".json"):
        stem = stem[:-5]
    return PRESET_NAME.sub("-", stem).strip("-_")[:64]


def write_new(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, refusing (FileExistsError) to replace a file."""
    fd_path = path.with_name(f".tmp-{os.getpid()}-{threading.get_ident()}-{path.name}")
    try:
        with open(fd_path, "xb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.link(fd_path, path)  # atomic, and fails if the name exists
    finally:
        if fd_path.exists():
            fd_path.unlink()
