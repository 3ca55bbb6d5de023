"""What a render shows and saves: the scene's tone map and exposure, and snapshot files (the PNG
with its parameters, and the linear image as OpenEXR)."""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np


def tonemap_of(scene) -> str:
    tm = scene.render.get("tonemap", "aces") if isinstance(scene.render, dict) else "aces"
    return tm if isinstance(tm, str) else "aces"


def exposure_of(scene):
    """The scene's ``render.exposure``: stops, or "auto" (the default; checked when it was loaded)."""
    from ..render_schema import SCHEMA_DOC

    default = SCHEMA_DOC["exposure"][0]
    ex = scene.render.get("exposure", default) if isinstance(scene.render, dict) else default
    return ex if ex == "auto" or isinstance(ex, (int, float)) and not isinstance(ex, bool) else default


def picture8(image, scene):
    """What the panel shows of a linear ``image`` of ``scene``: its sRGB uint8 picture after the
    scene's exposure (auto: metered on the image) and tone map, and the stops used."""
    from .. import render
    from ..render.image import resolve_exposure

    stops = resolve_exposure(image, exposure_of(scene))
    return render.to_srgb8(image, tonemap_of(scene), stops), stops


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if hasattr(x, "__dataclass_fields__") or hasattr(x, "__struct_fields__"):
        import msgspec

        return msgspec.to_builtins(x)
    return x


def write_snapshot(result, folder, exr: bool):
    """Write ``result`` (a RenderResult) as ``folder/<name>-<time>.png`` with its parameters, and
    with ``exr`` its linear image beside it; a new name, never over a file. Returns the PNG's path;
    raises OSError (and the writers' errors) when a file cannot be written."""
    from .. import render
    from ..render.image import apply_exposure, resolve_exposure, save_exr
    from .presets import sanitize_preset_name

    job = result.job
    folder = Path(folder)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = sanitize_preset_name(job.scene.name) or "foam"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}-{stamp}.png"
    k = 2
    while path.exists() or path.with_suffix(".exr").exists():
        path = folder / f"{name}-{stamp}-{k}.png"
        k += 1
    stops = resolve_exposure(result.image, exposure_of(job.scene))  # what the panel showed
    metadata = {"scene": job.scene.to_dict(), "time": job.state.time,
                "bubbles": int(job.state.count), "camera": jsonable(job.camera),
                "width": job.width, "height": job.height, "samples": job.samples,
                "render_seconds": round(result.seconds, 3), "exposure": stops}
    linear = np.asarray(result.image, dtype=np.float64)
    target = path
    try:
        render.save_png(path, apply_exposure(linear.copy(), stops), metadata, tonemap_of(job.scene))
        if exr:
            target = path.with_suffix(".exr")
            save_exr(target, linear, metadata)
    except Exception as e:  # a full disk: the caller says so, naming the file
        raise OSError(f"{target}: {e}") from e
    return path
