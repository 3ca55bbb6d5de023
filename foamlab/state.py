"""FoamState: the arrays one frame of foam is made of, and the frames file (see docs/model.md)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass

import numpy as np


@dataclass
class FoamState:
    """One frame: bubble centres, radii, velocities, stable ids and the simulated time."""

    positions: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray = None
    ids: np.ndarray = None
    time: float = 0.0

    def __post_init__(self):
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64).reshape(-1, 3)
        n = len(self.positions)
        self.radii = np.ascontiguousarray(self.radii, dtype=np.float64).reshape(n)
        if self.velocities is None:
            self.velocities = np.zeros((n, 3))
        self.velocities = np.ascontiguousarray(self.velocities, dtype=np.float64).reshape(n, 3)
        if self.ids is None:
            self.ids = np.arange(n, dtype=np.int64)
        self.ids = np.ascontiguousarray(self.ids, dtype=np.int64).reshape(n)
        self.time = float(self.time)

    @property
    def count(self) -> int:
        return len(self.radii)

    def copy(self) -> "FoamState":
        return FoamState(self.positions.copy(), self.radii.copy(), self.velocities.copy(),
                         self.ids.copy(), self.time)


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# the permissions a new file gets (``0o666`` less the umask), read once at import, while one thread
# runs: reading the umask means setting it, which other threads must not see
NEW_FILE_MODE = 0o666 & ~_read_umask()


@contextlib.contextmanager
def atomic_path(path, suffix: str = ""):
    """A temporary file name in ``path``'s folder for a writer that takes a name (FFmpeg, OpenEXR);
    when the block ends without error the file is synced, given the permissions a new file gets
    (``mkstemp`` makes it private) and renamed to ``path``; on an error it is removed."""
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=os.path.dirname(os.path.abspath(path)))
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, NEW_FILE_MODE)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename
    (:func:`atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)


def save_frames(path, frames: list[FoamState], scene_json: str = "") -> None:
    """Store frames (each may have its own bubble count) in one ``.npz``, atomically."""
    import io

    counts = [f.count for f in frames]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def cat(name, shape):
        parts = [getattr(f, name) for f in frames]
        return np.concatenate(parts) if parts else np.zeros(shape)

    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        times=np.array([f.time for f in frames], dtype=np.float64),
        offsets=offsets,
        positions=cat("positions", (0, 3)),
        radii=cat("radii", (0,)),
        velocities=cat("velocities", (0, 3)),
        ids=cat("ids", (0,)).astype(np.int64),
        scene_json=np.array(scene_json),
    )
    atomic_write_bytes(path, buf.getvalue())


def load_frames(path) -> tuple[list[FoamState], str]:
    """Read a frames file written by :func:`save_frames`: (frames, scene_json)."""
    with np.load(path, allow_pickle=False) as z:
        times, off = z["times"], z["offsets"]
        pos, rad, vel, ids = z["positions"], z["radii"], z["velocities"], z["ids"]
        scene_json = str(z["scene_json"]) if "scene_json" in z else ""
    frames = [FoamState(pos[a:b], rad[a:b], vel[a:b], ids[a:b], t)
              for t, a, b in zip(times, off[:-1], off[1:])]
    return frames, scene_json
