"""Console lines of the lab, each written whole (threads print too)."""

from __future__ import annotations

import sys
import threading

_SAY_LOCK = threading.Lock()


def say(line: str, file=None) -> None:
    """One console line, written whole: ``print`` writes the text and its newline separately, so
    lines from the simulation thread and the main thread could run together ("...cache)foamlab:
    open ..."); here each line is one write under a lock."""
    f = file or sys.stdout
    with _SAY_LOCK:
        f.write(line + "\n")
        f.flush()
