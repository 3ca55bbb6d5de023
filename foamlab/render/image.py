"""Images: exposure, tone mapping to sRGB, PNG files with the scene and parameters as metadata,
OpenEXR files of the linear image.

Exposure multiplies the linear image by ``2^exposure`` (stops). ``exposure = "auto"`` (the default of
``render.exposure``) chooses the stops from the image itself (:func:`auto_exposure`), as a camera's
averaging meter with highlight protection would:

1. luminance ``Y = 0.2126 R + 0.7152 G + 0.0722 B`` (Rec.709 / sRGB primaries, linear), negative
   values and NaN as 0, infinities as 1e6 (as the tone map treats them);
2. ``Y99``, the 99th percentile of ``Y`` (numpy's linear interpolation). If it is 0 (an all-black
   image, or fewer than 1 % of its pixels lit) there is nothing to meter: 0 stops;
3. the key, the log-average (geometric mean) luminance ``exp(mean(log(max(Y, Y99 / 2^12))))``:
   Reinhard et al. 2002's key, with pixels darker than 12 stops below ``Y99`` counted at that floor
   (instead of Reinhard's small additive delta), so black pixels cannot drag it to zero;
4. the key is mapped to middle grey: ``log2(0.18 / key)`` stops;
5. but no more than ``log2(4 / Y99)``: the brightest 1 % of the pixels may lie above 4 after
   exposure, the rest stays below it. 4 is where the ``aces`` curve has flattened to 0.973 (252 of
   255 in sRGB; it reaches white at 7.24), so the picture keeps out of flat clipping; under
   ``reinhard`` 4 maps to 0.8, under ``clamp`` everything above 1 clips whatever the exposure;
6. clamped to [-20, 20] stops.

Each step depends only on the pixel values (no state, no randomness): the same image gives the same
stops, and scaling an image by ``2^k`` lowers its automatic exposure by ``k`` stops (to rounding,
within the clamp), so the auto-exposed picture does not depend on the lights' overall intensity.
:func:`resolve_exposure` says which stops an exposure setting gives for an image (the command line
and the lab write that value into the PNG's metadata as ``exposure``).

Tone maps (applied to the linear image after exposure): ``clamp`` (``min(x, 1)``), ``reinhard``
(``x / (1 + x)``) and ``aces`` (Narkowicz's fit, ``x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)``,
clamped). Then the sRGB transfer function and rounding to 8 bits.
"""

from __future__ import annotations

import io
import json
import math
import os

import numpy as np

from ..state import atomic_path, atomic_write_bytes
from .params import TONEMAPS

PNG_KEY = "foamlab"


AUTO = "auto"
LUMA = (0.2126, 0.7152, 0.0722)  # Rec.709 luminance of linear RGB
MIDDLE_GREY = 0.18  # where the key (the log-average luminance) goes
HIGHLIGHT_PERCENTILE = 99.0
HIGHLIGHT_LIMIT = 4.0  # the highlight percentile goes no higher than this after exposure
FLOOR_STOPS = 12  # darker pixels count as this many stops below the highlight percentile
MAX_STOPS = 20.0


def luminance(image) -> np.ndarray:
    """Rec.709 luminance ``Y`` (H, W) of a linear RGB image (H, W, 3), float64, NaN and negative
    values as 0, infinities as 1e6."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    a = np.nan_to_num(a.astype(np.float64, copy=False), nan=0.0, posinf=1e6, neginf=0.0)
    return np.maximum(a @ np.array(LUMA), 0.0)


def auto_exposure(image) -> float:
    """The automatic exposure of a linear RGB image (H, W, 3), in stops: its log-average luminance
    to middle grey 0.18, lowered where needed so that the 99th percentile of its luminance lands no
    higher than 4; 0 for a black image; within [-20, 20]. The rule, step by step, is in this
    module's docstring and in docs/render.md."""
    y = luminance(image).ravel()
    if y.size == 0:
        return 0.0
    y99 = float(np.percentile(y, HIGHLIGHT_PERCENTILE))
    if not y99 > 0.0:
        return 0.0
    key = math.exp(float(np.mean(np.log(np.maximum(y, y99 * 2.0 ** -FLOOR_STOPS)))))
    stops = min(math.log2(MIDDLE_GREY / key), math.log2(HIGHLIGHT_LIMIT / y99))
    return float(min(max(stops, -MAX_STOPS), MAX_STOPS))


def resolve_exposure(image, exposure) -> float:
    """The stops ``exposure`` gives for ``image``: :func:`auto_exposure` for ``"auto"``, else the
    number itself."""
    if isinstance(exposure, str):
        if exposure != AUTO:
            raise ValueError(f'exposure: must be a number of stops or "auto", got {exposure!r}')
        return auto_exposure(image)
    return float(exposure)


def apply_exposure(image: np.ndarray, exposure) -> np.ndarray:
    """The linear image times ``2^stops``, ``stops`` = :func:`resolve_exposure` (``exposure`` a
    number of stops or ``"auto"``); in place for a float array, and returned."""
    stops = resolve_exposure(image, exposure)
    if stops != 0.0:
        image *= 2.0 ** stops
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


def to_srgb8(image, tonemap_kind: str = "aces", exposure=0.0) -> np.ndarray:
    """A linear RGB float image (H, W, 3) to 8-bit sRGB: ``* 2^exposure`` (stops, or ``"auto"``:
    :func:`resolve_exposure`), tone map, sRGB curve."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    y = tonemap(a * 2.0 ** resolve_exposure(a, exposure), tonemap_kind)
    return np.round(linear_to_srgb(y) * 255.0).astype(np.uint8)


def png_bytes(image, metadata=None, tonemap_kind: str = "aces") -> bytes:
    """The PNG file :func:`save_png` writes, as bytes (a render worker sends these back)."""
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
    return buf.getvalue()


def save_png(path, image, metadata=None, tonemap_kind: str = "aces") -> None:
    """Write ``image`` (uint8 sRGB, or linear floats converted with :func:`to_srgb8`) as a PNG with
    ``metadata`` (JSON-able: the scene and the render parameters) in an iTXt chunk named
    ``foamlab``; atomic (temporary file in the same folder, then rename)."""
    atomic_write_bytes(path, png_bytes(image, metadata, tonemap_kind))


def read_png_metadata(path) -> dict:
    """The ``foamlab`` metadata of a PNG written by :func:`save_png` ({} if none)."""
    from PIL import Image

    with Image.open(path) as im:
        im.load()
        text = im.text.get(PNG_KEY) if hasattr(im, "text") else None
    return json.loads(text) if text else {}


EXR_KEY = PNG_KEY  # the header attribute (a string) that holds the metadata's JSON


def save_exr(path, image, metadata=None) -> None:
    """Write the linear float image (H, W, 3) as an OpenEXR file: channels R, G, B as float32
    (lossless ZIP compression, no clamping: values above 1 and negative ones stay), ``metadata``
    (JSON-able) as JSON in the string header attribute ``foamlab``; atomic (temporary file in the same
    folder, then rename), with the permissions a new file gets, as :func:`save_png`."""
    import OpenEXR

    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    if not np.issubdtype(a.dtype, np.floating):
        raise ValueError(f"image: must be linear floats, got {a.dtype}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    if metadata is not None:
        header[EXR_KEY] = json.dumps(metadata, default=_json_default)
    pixels = np.ascontiguousarray(a, dtype=np.float32)
    with atomic_path(path, ".exr") as tmp, OpenEXR.File(header, {"RGB": pixels}) as f:
        f.write(tmp)


def read_exr_metadata(path) -> dict:
    """The ``foamlab`` metadata of an OpenEXR file written by :func:`save_exr` ({} if none)."""
    import OpenEXR

    with OpenEXR.File(os.fspath(path)) as f:
        text = f.header().get(EXR_KEY)
    return json.loads(text) if isinstance(text, str) and text else {}


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
