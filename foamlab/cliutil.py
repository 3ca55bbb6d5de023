"""One-line command-line errors, shared by every foamlab command: a bad flag gives one line and exit
status 2, never a traceback or a usage dump."""

from __future__ import annotations

import argparse
import math
import os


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


def check_writable_folder(folder: str, flag: str, prog: str = "") -> None:
    """Before any work: ``folder`` exists and this process may create files in it; else a
    UsageError naming ``flag`` (every command checks where it will write before it starts)."""
    if not os.path.isdir(folder):
        raise UsageError(f"{flag}: folder does not exist: {folder}", prog)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{flag}: cannot write in folder {folder}", prog)


def check_writable_file(path: str, flag: str, prog: str = "") -> None:
    """:func:`check_writable_folder` for the folder a file ``path`` will be written into."""
    check_writable_folder(os.path.dirname(os.path.abspath(path)), flag, prog)


#: the choices of ``--denoise`` (render and animate) and the ``render.denoise`` value each stands for
DENOISE_CHOICES = {"auto": "auto", "true": True, "false": False}


def add_denoise_flag(p: argparse.ArgumentParser, what: str) -> None:
    """``--denoise auto|true|false``, overriding the preset's ``render.denoise`` for ``what``;
    :func:`denoise_setting` turns the parsed text into the preset's value."""
    p.add_argument("--denoise", choices=tuple(DENOISE_CHOICES),
                   help=f"{what} through Open Image Denoise (auto: when the 'denoise' extra is installed; "
                        "default: the preset's render.denoise, auto)")


def denoise_setting(text: str | None):
    """``--denoise``'s text as ``render.denoise``'s value (``"auto"``, True, False), or None."""
    return None if text is None else DENOISE_CHOICES[text]


def add_lens_flags(p: argparse.ArgumentParser) -> None:
    """``--aperture R`` and ``--focus D``: the camera's thin lens (``render.camera.aperture_radius``
    and ``focus_distance``, foamlab/render/camera.py); :func:`lens_settings` checks them."""
    p.add_argument("--aperture", metavar="R",
                   help="depth of field: the camera's lens radius in scene units, >= 0 (0: a pinhole; "
                        "default: the preset's render.camera.aperture_radius, 0)")
    p.add_argument("--focus", metavar="D",
                   help="with a lens: the distance in focus along the view, > 0 (default: the "
                        "preset's render.camera.focus_distance, else the look-at point's)")


def lens_settings(aperture: str | None, focus: str | None) -> dict:
    """``--aperture`` and ``--focus`` as ``render.camera`` keys (only those given); UsageError
    naming the flag for a value that is not a distance in range."""
    out = {}
    for flag, text, key, lo_open in (("--aperture", aperture, "aperture_radius", False),
                                     ("--focus", focus, "focus_distance", True)):
        if text is None:
            continue
        try:
            x = float(text)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and (x > 0 if lo_open else x >= 0) and x <= 1e6):
            what = "> 0" if lo_open else ">= 0"
            raise UsageError(f"{flag}: must be a distance in scene units, {what} and at most 1e6, got {text!r}")
        out[key] = x
    return out


def with_lens(scene, lens: dict):
    """``scene`` with ``lens`` (:func:`lens_settings`) in its ``render.camera``."""
    if not lens:
        return scene
    r = dict(scene.render or {})
    return scene.replace(render={**r, "camera": {**(r.get("camera") or {}), **lens}})
