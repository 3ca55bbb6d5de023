"""The frames of a clip: their times, their files, and the key that says a file is finished.

A clip of ``S`` seconds at ``fps`` frames a second has ``n = round(S * fps)`` frames; frame ``k``
shows the foam at ``t0 + k / fps`` (``t0``: the start state's time, 0 for a preset's own start), so
frame 0 is the start itself. Frame ``k`` is ``frame_00042.png`` in the frames folder.

Each PNG carries foamlab's metadata (foamlab/render/image.py ``save_png``): the scene, the render
settings, the frame number and time, and ``frame_key``, a digest of everything that decides the
picture (the scene as simulated, the simulation's seed and start, the frame's number and time, the
render settings). A rerun of the same command computes the keys first and renders only frames whose
file is missing, unreadable or carries another key: a killed run resumes where it stopped, and a
changed setting renders again exactly the frames it changes (all of them, for most settings).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass

from ..render.image import read_png_metadata

FRAME_NAME = "frame_{:05d}.png"


def frame_count(seconds: float, fps: float) -> int:
    """``round(seconds * fps)`` (at least 1 for any positive clip)."""
    return max(1, int(round(seconds * fps))) if seconds > 0 else 0


def frame_key(scene_dict: dict, render: dict, start: str, seed: int, k: int, t: float) -> str:
    """The digest of what frame ``k``'s picture depends on; ``start`` names the start state (a
    digest of a ``--from`` frame, or ``"preset"``)."""
    blob = json.dumps({"scene": scene_dict, "render": render, "start": start, "seed": int(seed),
                       "frame": int(k), "time": round(float(t), 9)}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def is_done(path, key: str) -> bool:
    """Whether ``path`` is a readable PNG whose metadata carries ``key``."""
    try:
        return read_png_metadata(path).get("frame_key") == key
    except Exception:  # a truncated or foreign file: render it again  # noqa: BLE001
        return False


@dataclass
class FramePlan:
    """Frame ``k`` of a clip: its time, its file and its key."""

    folder: str
    t0: float
    fps: float
    count: int

    def time(self, k: int) -> float:
        return self.t0 + k / self.fps

    def path(self, k: int) -> str:
        return os.path.join(self.folder, FRAME_NAME.format(k))

    def paths(self) -> list[str]:
        return [self.path(k) for k in range(self.count)]

    def missing(self, keys: list[str]) -> list[int]:
        """The frames whose file does not carry its key."""
        return [k for k in range(self.count) if not is_done(self.path(k), keys[k])]


def check_fps(fps: float) -> float:
    if not (math.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"fps: must be a number of frames a second above 0 and at most 240, got {fps}")
    return float(fps)
