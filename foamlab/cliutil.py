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
