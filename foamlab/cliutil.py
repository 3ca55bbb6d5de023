"""One-line command-line errors, shared by every foamlab command: a bad flag gives one line and exit
status 2, never a traceback or a usage dump."""

from __future__ import annotations

import argparse


class UsageError(Exception):
    """Bad command-line input. ``prog`` is set when the parser raised it (the message then lacks it)."""

    def __init__(self, message: str, prog: str = ""):
        super().__init__(message)
        self.prog = prog

    def line(self) -> str:
        return f"{self.prog}: {self}" if self.prog else str(self)


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise :class:`UsageError` instead of printing and exiting."""

    def error(self, message):
        raise UsageError(message, self.prog)


def positive_ints(text: str, what: str, prog: str = "") -> tuple[int, ...]:
    """A comma-separated list of integers >= 1 (``--spp 1,4,16``); UsageError naming ``what``."""
    try:
        out = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UsageError(f"{what}: must be comma-separated integers, got {text!r}", prog) from None
    if not out or any(x < 1 for x in out):
        raise UsageError(f"{what}: must be integers >= 1, got {text!r}", prog)
    return out
