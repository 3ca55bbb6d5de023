"""Encoding a clip's PNG frames: MP4 (H.264, yuv420p: plays in every browser) and GIF.

MP4 goes through ``imageio-ffmpeg`` (a dependency of foamlab): its wheel carries a static FFmpeg
with libx264, so nothing has to be installed on the system, and it streams raw frames into FFmpeg's pipe
one at a time (a long clip never sits in memory). PyAV would do as well but binds FFmpeg's libraries
into the process, a larger install for no gain here. yuv420p needs even sizes: an odd width or height
is padded by one row or column repeating the edge. GIF is written by Pillow (a palette per frame),
at most ``max_width`` pixels wide. Both are written atomically (foamlab/state.py ``atomic_path``),
so a failed encode never leaves half a video under the final name.
"""

from __future__ import annotations

import io

import numpy as np

from ..state import atomic_path, atomic_write_bytes

INSTALL = "pip install imageio-ffmpeg (a dependency of foamlab: pip install -e . installs it)"


class EncoderUnavailable(RuntimeError):
    """imageio-ffmpeg is not installed."""


def read_frame(path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _even(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[:2]
    if h % 2:
        a = np.concatenate([a, a[-1:]], axis=0)
    if w % 2:
        a = np.concatenate([a, a[:, -1:]], axis=1)
    return np.ascontiguousarray(a)


def encode_mp4(paths, out, fps: float, quality: float = 8.0) -> int:
    """Encode the PNG files ``paths`` (in order, one size) as an H.264 MP4 at ``fps``; returns the
    number of frames written. ``quality`` is imageio-ffmpeg's 0-10 scale (8: visually clean)."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise EncoderUnavailable(f"MP4 encoding needs imageio-ffmpeg; {INSTALL}") from None
    paths = list(paths)
    if not paths:
        raise ValueError("encode_mp4: no frames")
    first = _even(read_frame(paths[0]))
    h, w = first.shape[:2]
    with atomic_path(out, ".mp4") as tmp:
        writer = imageio_ffmpeg.write_frames(tmp, (w, h), fps=float(fps), codec="libx264",
                                             pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=quality,
                                             macro_block_size=2, ffmpeg_log_level="error",
                                             output_params=["-movflags", "+faststart"])
        writer.send(None)
        n = 0
        try:
            for i, p in enumerate(paths):
                a = first if i == 0 else _even(read_frame(p))
                if a.shape[:2] != (h, w):
                    raise ValueError(f"{p}: {a.shape[1]}x{a.shape[0]}, the clip's frames are {w}x{h}")
                writer.send(a.tobytes())
                n += 1
        finally:
            writer.close()
    return n


def encode_gif(paths, out, fps: float, max_width: int = 480) -> int:
    """Encode the PNG files as a looping GIF at ``fps`` (GIF counts in hundredths of a second),
    scaled down to at most ``max_width`` pixels wide; returns the number of frames."""
    from PIL import Image

    frames = []
    for p in paths:
        with Image.open(p) as im:
            im = im.convert("RGB")
            if im.width > max_width:
                im = im.resize((max_width, max(1, round(im.height * max_width / im.width))), Image.LANCZOS)
            frames.append(im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))
    if not frames:
        raise ValueError("encode_gif: no frames")
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                   duration=max(2, round(100.0 / fps)) * 10, disposal=1)
    atomic_write_bytes(out, buf.getvalue())
    return len(frames)


def count_video_frames(path) -> int:
    """The number of frames FFmpeg decodes from a video (for tests and the bench)."""
    import imageio_ffmpeg

    n, _secs = imageio_ffmpeg.count_frames_and_secs(path)
    return int(n)
