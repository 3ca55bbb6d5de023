"""Images: exposure, tone mapping to sRGB, PNG files with the scene and parameters as metadata.

Tone maps (applied to the linear image after exposure): ``clamp`` (``min(x, 1)``), ``reinhard``
(``x / (1 + x)``) and ``aces`` (Narkowicz's fit, ``x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)``,
clamped). Then the sRGB transfer function and rounding to 8 bits.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np

from ..state import atomic_write_bytes
from .params import TONEMAPS

PNG_KEY = "foamlab"


def apply_exposure(image: np.ndarray, exposure) -> np.ndarray:
    """The linear image times ``2^exposure`` (in place for a float64 array; returned)."""
    if exposure != 0.0:
        image *= 2.0 ** float(exposure)
    return image


def tonemap(x: np.ndarray, kind: str = "aces") -> np.ndarray:
    x = np.maximum(np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0, posinf=1e6), 0.0)
    if kind == "clamp":
        y = x
    elif kind == "reinhard":
        y = x / (1.0 + x)
    elif kind == "aces":
        y = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)
    else:
        raise ValueError(f"tonemap: must be one of {', '.join(TONEMAPS)}, got {kind!r}")
    return np.clip(y, 0.0, 1.0)


def linear_to_srgb(y: np.ndarray) -> np.ndarray:
    y = np.clip(y, 0.0, 1.0)
    return np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(y, 1 / 2.4) - 0.055)


def to_srgb8(image, tonemap_kind: str = "aces", exposure: float = 0.0) -> np.ndarray:
    """A linear RGB float image (H, W, 3) to 8-bit sRGB: ``* 2^exposure``, tone map, sRGB curve."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    y = tonemap(a * 2.0 ** float(exposure), tonemap_kind)
    return np.round(linear_to_srgb(y) * 255.0).astype(np.uint8)


def save_png(path, image, metadata=None, tonemap_kind: str = "aces") -> None:
    """Write ``image`` (uint8 sRGB, or linear floats converted with :func:`to_srgb8`) as a PNG with
    ``metadata`` (JSON-able: the scene and the render parameters) in an iTXt chunk named
    ``foamlab``; atomic (temporary file in the same folder, then rename)."""
    from PIL import Image, PngImagePlugin

    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = to_srgb8(a, tonemap_kind)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    info = PngImagePlugin.PngInfo()
    if metadata is not None:
        info.add_itxt(PNG_KEY, json.dumps(metadata, default=_json_default), zip=True)
    buf = io.BytesIO()
    Image.fromarray(a, "RGB").save(buf, format="PNG", pnginfo=info)
    atomic_write_bytes(path, buf.getvalue())
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)  # the temporary file was private; the image is not


def read_png_metadata(path) -> dict:
    """The ``foamlab`` metadata of a PNG written by :func:`save_png` ({} if none)."""
    from PIL import Image

    with Image.open(path) as im:
        im.load()
        text = im.text.get(PNG_KEY) if hasattr(im, "text") else None
    return json.loads(text) if text else {}


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
