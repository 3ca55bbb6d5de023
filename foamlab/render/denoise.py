"""Denoising path mode's images with Intel Open Image Denoise (the ``denoise`` extra).

Path mode (path.py) is a Monte Carlo estimate: at a few samples per pixel its picture is grainy, and
its error against its own converged image falls slowly (docs/path.md). Open Image Denoise (OIDN), the
denoiser production renderers ship (Blender's Cycles, Arnold, RenderMan among them), removes most of
that grain: its ``RT`` filter, a neural network trained on path-traced images, takes the noisy
linear HDR image and returns an estimate of the converged one. foamlab calls it through the ``oidn``
package (ctypes bindings around Intel's own ``libOpenImageDenoise`` 1.4 binary, CPU only) on the
image alone (no albedo or normal buffers), with ``hdr`` on, on one thread: with more, OIDN 1.4's
result varies in the last bit from run to run (measured: up to 1.2e-6 at 400x315), and path mode
promises the same image for the same seed. One thread takes about 0.27 s at 400x315 on this
project's 2-core machine (two: 0.15 s).

``render.denoise``: ``"auto"`` (the default: path-mode images are denoised when the extra is
installed), ``true`` (denoise; a PresetError naming ``render.denoise`` without the extra) or
``false``. Paper mode is never denoised: its images are not Monte Carlo noise.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import threading
import warnings

import numpy as np

from ..errors import PresetError

INSTALL = "pip install -e '.[denoise]'"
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


def denoise(image: np.ndarray) -> np.ndarray:
    """The linear HDR image (H, W, 3) through OIDN's ``RT`` filter (``hdr`` on): float64 (H, W, 3).
    Raises RuntimeError with OIDN's message when it fails."""
    loaded = _load()
    if loaded is None:
        raise PresetError("render.denoise", f"needs Open Image Denoise, the 'denoise' extra ({INSTALL})")
    oidn, lib = loaded
    a = np.ascontiguousarray(np.nan_to_num(np.maximum(image, 0.0), nan=0.0, posinf=1e6), dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: must have shape (H, W, 3), got {a.shape}")
    out = np.zeros_like(a)
    h, w = a.shape[:2]
    with _LOCK:  # one device at a time: it runs its own threads
        dev = oidn.NewDevice(oidn.DEVICE_TYPE_CPU)
        try:
            lib.oidnSetDevice1i(dev, b"numThreads", 1)  # bit-for-bit repeatable (threads reorder sums)
            oidn.CommitDevice(dev)
            f = oidn.NewFilter(dev, "RT")
            try:
                oidn.SetSharedFilterImage(f, "color", a, oidn.FORMAT_FLOAT3, w, h)
                oidn.SetSharedFilterImage(f, "output", out, oidn.FORMAT_FLOAT3, w, h)
                lib.oidnSetFilter1b(f, b"hdr", True)
                oidn.CommitFilter(f)
                oidn.ExecuteFilter(f)
                msg = ctypes.c_char_p()
                if lib.oidnGetDeviceError(dev, ctypes.byref(msg)) != 0:
                    raise RuntimeError(f"Open Image Denoise: {(msg.value or b'error').decode(errors='replace')}")
            finally:
                oidn.ReleaseFilter(f)
        finally:
            oidn.ReleaseDevice(dev)
    return out.astype(np.float64)
