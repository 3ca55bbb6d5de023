"""Denoising path mode's images with Intel Open Image Denoise (the ``denoise`` extra).

Path mode (path.py) is a Monte Carlo estimate: at a few samples per pixel its picture is grainy, and
its error against its own converged image falls slowly (docs/path.md). Open Image Denoise (OIDN), the
denoiser production renderers ship (Blender's Cycles, Arnold, RenderMan among them), removes most of
that grain: its ``RT`` filter, a neural network trained on path-traced images, takes the noisy
linear HDR image and returns an estimate of the converged one. foamlab calls it through the ``oidn``
package (ctypes bindings around Intel's own ``libOpenImageDenoise`` 1.4 binary, CPU only) on the
image alone (no albedo or normal buffers), with ``hdr`` on. A device with more than one thread
gives a result that varies in the last bit from run to run (OIDN 1.4, measured: up to 1.2e-6 at
400x315), and path mode promises the same image for the same seed, so each device runs one thread
and the cores share the image instead: it is cut across its longer side into bands (of whole rows,
or of whole columns for a wide image), one a core (numba's thread count), each band denoised with
``OVERLAP`` rows (columns) of its neighbours around it and only its own kept. The network sees no
further than that overlap, so with one exposure for the whole image (:func:`autoexposure`, OIDN's
own rule, passed to every band as ``inputScale``) and cuts on multiples of ``ALIGN`` the stitched
image is the whole image's denoised bit for bit, for any number of bands
(tests/render/test_denoise.py). On this project's 2-core machine two bands take 0.67 x the one
thread's time at 800x630 and 0.77 x at 400x315 (docs/render.md).

``render.denoise``: ``"auto"`` (the default: path-mode images are denoised when the extra is
installed), ``true`` (denoise; a PresetError naming ``render.denoise`` without the extra) or
``false``. Paper mode is never denoised: its images are not Monte Carlo noise.
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import os
import threading
import warnings

import numba
import numpy as np

from ..errors import PresetError

INSTALL = "pip install -e '.[denoise]'"
#: rows of the neighbouring bands each band is denoised with: the overlap OIDN 1.4 gives its own
#: tiles (half the RT network's receptive field, rounded up to ALIGN). Measured on an 800x630 path
#: frame cut in two: 96 and more rows give the whole image's result bit for bit, 64 do not (2.8e-2).
OVERLAP = 96
#: band cuts fall on multiples of this many rows, so that each band's rows meet the network's
#: pooling grid where the whole image's do
ALIGN = 16
#: a band holds at least this many of its own rows: with fewer, a band and its overlap would be about
#: the whole image, denoised again on another core for nothing (smaller images are denoised whole)
MIN_BAND = OVERLAP
_LOCK = threading.Lock()
_LIB = None


def _load():
    """The ``oidn`` module with its library loaded, or None when the extra is not installed. The
    wheel ships ``libtbb.so.12.5`` without the ``libtbb.so.12`` name the denoiser links to, so the
    TBB library is loaded first, by its file."""
    global _LIB
    with _LOCK:
        if _LIB is not None:
            return _LIB or None
        spec = importlib.util.find_spec("oidn")
        if spec is None or spec.origin is None:
            _LIB = False
            return None
        libdir = os.path.join(os.path.dirname(spec.origin), "lib.linux.x64")
        try:  # numba chooses its threading layer first, so the denoiser's older TBB does not confuse it
            from numba.np.ufunc import parallel

            parallel._launch_threads()
        except Exception:  # a numba without that function: at worst one warning from numba  # noqa: BLE001
            pass
        try:
            for name in sorted(os.listdir(libdir)) if os.path.isdir(libdir) else ():
                if name.startswith("libtbb.so"):
                    ctypes.CDLL(os.path.join(libdir, name), mode=ctypes.RTLD_GLOBAL)
                    break
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                import oidn
            lib = getattr(oidn, "__lib_oidn")
            lib.oidnSetFilter1b.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_bool]
            lib.oidnSetFilter1b.restype = None
            lib.oidnGetDeviceError.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_char_p)]
            lib.oidnGetDeviceError.restype = ctypes.c_int
            lib.oidnSetDevice1i.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int]
            lib.oidnSetDevice1i.restype = None
            lib.oidnSetFilter1f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_float]
            lib.oidnSetFilter1f.restype = None
        except (OSError, ImportError, AttributeError):
            _LIB = False
            return None
        _LIB = (oidn, lib)
        return _LIB


def available() -> bool:
    """Whether the ``denoise`` extra is installed and its library loads."""
    return _load() is not None


def wanted(setting) -> bool:
    """Whether a path-mode image is denoised under ``render.denoise = setting``."""
    if setting == "auto":
        return available()
    if setting and not available():
        raise PresetError("render.denoise", f"true needs Open Image Denoise, the 'denoise' extra ({INSTALL}); "
                          "or set it to false or \"auto\"")
    return bool(setting)


def autoexposure(image: np.ndarray) -> float:
    """OIDN's automatic exposure of a linear HDR image (H, W, 3): ``0.18 / 2^mean(log2 L_b)`` over
    the bins ``b`` of at most 16 x 16 pixels (``ceil(H / 16)`` x ``ceil(W / 16)`` of them, bin ``i``
    spanning rows ``i H / n_H .. (i + 1) H / n_H``) whose mean luminance ``L_b`` (Rec. 709 weights)
    exceeds 1e-8; 1 when none does. The same rule as the library's own, computed here once for the
    whole image so that every band of :func:`denoise` is scaled alike."""
    a = np.asarray(image, dtype=np.float64)
    h, w = a.shape[:2]
    if h == 0 or w == 0:
        return 1.0
    lum = 0.212671 * a[..., 0] + 0.715160 * a[..., 1] + 0.072169 * a[..., 2]
    nh, nw = -(-h // 16), -(-w // 16)
    rows = (np.arange(nh + 1) * h) // nh
    cols = (np.arange(nw + 1) * w) // nw
    sums = np.add.reduceat(np.add.reduceat(lum, rows[:-1], axis=0), cols[:-1], axis=1)
    counts = np.diff(rows)[:, None] * np.diff(cols)[None, :]
    mean = sums / counts
    keep = mean > 1e-8
    if not np.any(keep):
        return 1.0
    return float(0.18 / math.exp2(float(np.mean(np.log2(mean[keep])))))


def band_cuts(height: int, bands: int) -> list[int]:
    """Cuts ``[0, c_1, .., height]`` of :func:`denoise`'s bands along a side of ``height`` pixels:
    ``bands`` of about equal size (fewer where a band would hold under ``MIN_BAND``), each inner cut
    on a multiple of ``ALIGN``."""
    k = max(1, min(int(bands), height // MIN_BAND))
    cuts = [0]
    for i in range(1, k):
        c = int(round(height * i / k / ALIGN)) * ALIGN
        if cuts[-1] < c < height:
            cuts.append(c)
    cuts.append(height)
    return cuts


def _filter(oidn, lib, a: np.ndarray, out: np.ndarray, scale: float) -> None:
    """One OIDN device of one thread running the ``RT`` filter on ``a`` into ``out`` (float32, (h, w,
    3), contiguous) with ``inputScale`` = ``scale``."""
    h, w = a.shape[:2]
    dev = oidn.NewDevice(oidn.DEVICE_TYPE_CPU)
    try:
        lib.oidnSetDevice1i(dev, b"numThreads", 1)  # bit-for-bit repeatable (threads reorder sums)
        oidn.CommitDevice(dev)
        f = oidn.NewFilter(dev, "RT")
        try:
            oidn.SetSharedFilterImage(f, "color", a, oidn.FORMAT_FLOAT3, w, h)
            oidn.SetSharedFilterImage(f, "output", out, oidn.FORMAT_FLOAT3, w, h)
            lib.oidnSetFilter1b(f, b"hdr", True)
            lib.oidnSetFilter1f(f, b"inputScale", scale)
            oidn.CommitFilter(f)
            oidn.ExecuteFilter(f)
            msg = ctypes.c_char_p()
            if lib.oidnGetDeviceError(dev, ctypes.byref(msg)) != 0:
                raise RuntimeError(f"Open Image Denoise: {(msg.value or b'error').decode(errors='replace')}")
        finally:
            oidn.ReleaseFilter(f)
    finally:
        oidn.ReleaseDevice(dev)


def denoise(image: np.ndarray, bands: int | None = None) -> np.ndarray:
    """The linear HDR image (H, W, 3) through OIDN's ``RT`` filter (``hdr`` on, the exposure of
    :func:`autoexposure`): float64 (H, W, 3). ``bands``: how many bands (across the longer side)
    run at once, one thread each (default: numba's thread count); the result does not depend on
    it. Raises RuntimeError with OIDN's message when it fails."""
    loaded = _load()
    if loaded is None:
        raise PresetError("render.denoise", f"needs Open Image Denoise, the 'denoise' extra ({INSTALL})")
    oidn, lib = loaded
    a = np.ascontiguousarray(np.nan_to_num(np.maximum(image, 0.0), nan=0.0, posinf=1e6), dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    if bands is not None and (isinstance(bands, bool) or not isinstance(bands, int) or bands < 1):
        raise ValueError(f"bands: must be a whole number >= 1, got {bands!r}")
    axis = 1 if a.shape[1] > a.shape[0] else 0  # cut across the longer side: less overlap to redo
    size = a.shape[axis]
    scale = autoexposure(a)
    out = np.zeros_like(a)
    cuts = band_cuts(size, numba.get_num_threads() if bands is None else bands)
    errors: list[BaseException] = []

    def band(k: int) -> None:
        lo, hi = max(0, cuts[k] - OVERLAP), min(size, cuts[k + 1] + OVERLAP)
        try:
            if lo == 0 and hi == size:
                _filter(oidn, lib, a, out, scale)
                return
            src = a[lo:hi] if axis == 0 else a[:, lo:hi]
            part = np.zeros(src.shape, np.float32)
            _filter(oidn, lib, np.ascontiguousarray(src), part, scale)
            own = slice(cuts[k] - lo, cuts[k + 1] - lo)
            if axis == 0:
                out[cuts[k]:cuts[k + 1]] = part[own]
            else:
                out[:, cuts[k]:cuts[k + 1]] = part[:, own]
        except BaseException as e:  # noqa: BLE001 - handed to the caller below
            errors.append(e)

    with _LOCK:  # one image at a time: its bands already use the cores
        if len(cuts) == 2:
            band(0)
        else:
            workers = [threading.Thread(target=band, args=(k,), daemon=True) for k in range(len(cuts) - 1)]
            for t in workers:
                t.start()
            for t in workers:
                t.join()
    if errors:
        raise errors[0]
    return out.astype(np.float64)
