"""``python -m foamlab bench look``: foamlab's picture against a path-traced reference, per preset.

For each preset (``presets/*.json``) the foam is simulated for a fixed time (:data:`FRAMES`, seed 0)
and rendered twice from the same camera (the preset's, or the auto-framed one, resolved once and
handed to both renderers):

- foamlab in ``paper`` mode (the §5 shader) and in ``path`` mode (light transport along the same
  reconstruction, foamlab/render/path.py), :func:`foamlab.render.render`; path mode gets the
  samples per pixel that fit in the stricter of two budgets: paper mode's wall time and a tenth of
  the reference's (timed at 1 and 4 samples first);
- the reference, ``foamlab.reference.render_reference`` (Mitsuba path tracing the exact film
  geometry of ``foamlab.geometry``), with the same contract: linear RGB (H, W, 3), already times
  ``2^exposure``.

All are rendered at exposure 0 and then given one exposure: the preset's, or where it is ``auto``
the reference's automatic exposure (:func:`foamlab.render.image.resolve_exposure`), so the
comparison does not depend on each image's own metering. All are tone-mapped with the preset's tone map and sRGB-encoded by the project's own functions
(:mod:`foamlab.render.image`), then compared with FLIP (``flip-evaluator``, LDR: the mean and the 95th
percentile of the error map) and SSIM (scikit-image, on the sRGB images). Wall times are medians of
warm renders (one small render of each renderer first, which compiles foamlab's kernels and loads
Mitsuba). A sweep of foamlab's samples per pixel against the same reference, and the reference's own
noise floor (two reference renders with different seeds), close the study.

Outputs (``--out DIR``, default ``docs/``; with ``--quick`` a new temporary folder unless ``--out``
is given), written atomically: ``look.md`` and ``img/look-<preset>.png`` (foamlab | reference | FLIP
map). Needs the ``reference`` extra (``pip install -e '.[reference]'``); without it: one line and
exit status 2.
"""

from __future__ import annotations

import datetime
import importlib
import inspect
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
import types

import numpy as np

from ..cliutil import Parser, UsageError, check_writable_folder, positive_ints
from . import REPO, shown_command

PROG = "foamlab bench look"
INSTALL = "pip install -e '.[reference]'"
DEFAULT_CACHE = os.path.join(REPO, "out", "look-cache")  # /out/ is git-ignored

PRESETS = ("slide", "slide-3000", "glass", "wet", "dry")
# simulated seconds before the compared frame: long enough for the foam to settle (slide) and for
# glass's source to have added to its head
FRAMES = {"slide": 2.0, "slide-3000": 2.0, "glass": 4.0, "wet": 1.0, "dry": 1.0}

# The full bench renders at half the paper's 800x630: on this 2-core machine Mitsuba's reference took
# 87 s (16 spp) and 210 s (64 spp) for slide at 800x630 and 176 s (16 spp) for slide-3000
# (2026-12-16, maximum depth 64), so five presets at 800x630 would take most of an hour.
# --width/--height override.
SIZE_NOTE = ("half the paper's 800x630: at 800x630 the reference alone took 87 s (16 spp) and 210 s "
             "(64 spp) for slide and 176 s (16 spp) for slide-3000 on this 2-core machine "
             "(2026-12-16, maximum depth 64); `--width 800 --height 630` renders the paper's size")
FULL = dict(presets=PRESETS, width=400, height=315, samples=16, ref_samples=64, repeats=3,
            sweep=(1, 4, 16, 64), sweep_presets=("slide", "glass"), max_depth=None, budget_s=30.0)
QUICK = dict(presets=("slide", "dry"), width=160, height=126, samples=4, ref_samples=4, repeats=1,
             sweep=(1, 4), sweep_presets=("slide",), max_depth=None, budget_s=5.0)


class MissingExtra(Exception):
    """A module of the ``reference`` extra does not import."""

    def line(self) -> str:
        return f"{PROG}: needs {self} (not installed): {INSTALL}"


# ----------------------------------------------------------------------------- dependencies

def missing_modules(names) -> list[str]:
    """The names among ``names`` that do not import."""
    out = []
    for n in names:
        try:
            importlib.import_module(n)
        except ImportError:
            out.append(n)
    return out


def require(names) -> None:
    missing = missing_modules(names)
    if missing:
        raise MissingExtra(", ".join(missing))


def default_reference():
    """``foamlab.reference.render_reference`` (Mitsuba); raises :class:`MissingExtra`."""
    require(("mitsuba",))
    from ..reference import render_reference

    return render_reference


def describe_reference(fn) -> str:
    """What rendered the reference: the Mitsuba version and variant, or the stand-in's name."""
    if getattr(fn, "__module__", "") == "foamlab.reference":
        try:
            import mitsuba as mi

            variant = mi.variant()
            if variant is None:  # none set yet: the one the reference will choose (a stable cache key)
                from ..reference import choose_variant

                variant = choose_variant()
            return f"Mitsuba {mi.__version__}, variant {variant}"
        except Exception:  # noqa: BLE001 - a description only
            return "foamlab.reference (Mitsuba)"
    return f"stand-in {getattr(fn, '__name__', type(fn).__name__)} (not Mitsuba)"


def reference_max_depth(fn, asked):
    """The path depth the reference used: ``asked``, or the module's default when it names one."""
    if asked is not None:
        return asked
    mod = sys.modules.get(getattr(fn, "__module__", ""), None)
    for name in ("MAX_DEPTH", "DEFAULT_MAX_DEPTH"):
        if mod is not None and hasattr(mod, name):
            return getattr(mod, name)
    return "the reference's default"


# ------------------------------------------------------------------------------------ images

def to_srgb(linear, tonemap_kind: str) -> np.ndarray:
    """Linear RGB (already times 2^exposure) -> tone map -> sRGB in [0, 1], float32 (H, W, 3)."""
    from ..render.image import linear_to_srgb, tonemap

    return linear_to_srgb(tonemap(linear, tonemap_kind)).astype(np.float32)


def flip_stats(ref_srgb, test_srgb):
    """FLIP (LDR) of ``test`` against ``ref``: (mean, 95th percentile, error map (H, W))."""
    import flip_evaluator as flip

    ref = np.ascontiguousarray(ref_srgb, dtype=np.float32)
    test = np.ascontiguousarray(test_srgb, dtype=np.float32)
    err, mean, _ = flip.evaluate(ref, test, "LDR", applyMagma=False)
    err = np.asarray(err, dtype=np.float32).reshape(ref.shape[:2])
    return float(mean), float(np.percentile(err, 95)), err


def ssim(ref_srgb, test_srgb) -> float:
    from skimage.metrics import structural_similarity

    return float(structural_similarity(np.asarray(ref_srgb, np.float64), np.asarray(test_srgb, np.float64),
                                       channel_axis=-1, data_range=1.0))


def to_uint8(srgb) -> np.ndarray:
    return np.round(np.clip(srgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def magma(values) -> np.ndarray:
    """Values in [0, 1] -> uint8 RGB through matplotlib's magma (FLIP's own map); grey without it."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    try:
        import matplotlib

        if not isinstance(matplotlib, types.ModuleType):  # colour-science mocks an absent matplotlib
            raise ImportError("matplotlib is a stand-in")
        from matplotlib import colormaps

        return np.round(colormaps["magma"](v)[..., :3] * 255.0).astype(np.uint8)
    except ImportError:
        g = np.round(v * 255.0).astype(np.uint8)
        return np.stack([g, g, g], axis=-1)


GAP = 6        # pixels between panels
LABEL_H = 24   # the strip above the panels with their names
BAR_H = 34     # the strip below: the FLIP colour bar under the third panel, a caption beside it


def panel_box(i: int, w: int, h: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of panel ``i`` (the pictures in order, then the FLIP map) in
    :func:`side_by_side`."""
    x0 = i * (w + GAP)
    return x0, LABEL_H, x0 + w, LABEL_H + h


def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def side_by_side(pictures, err_map, labels, caption: str = "") -> np.ndarray:
    """One uint8 RGB image: the sRGB ``pictures`` in order, then the FLIP error map (magma, with a
    colour bar from 0 to 1 below it); ``labels`` (one per panel) above them and ``caption`` below
    the pictures."""
    from PIL import Image, ImageDraw

    h, w = np.shape(err_map)[:2]
    n = len(pictures) + 1
    W, H = n * w + (n - 1) * GAP, LABEL_H + h + BAR_H
    canvas = np.full((H, W, 3), 255, np.uint8)
    for i, panel in enumerate([to_uint8(p) for p in pictures] + [magma(err_map)]):
        x0, y0, x1, y1 = panel_box(i, w, h)
        canvas[y0:y1, x0:x1] = panel
    bx0, _, bx1, _ = panel_box(n - 1, w, h)
    by0, by1 = LABEL_H + h + 4, LABEL_H + h + 14
    canvas[by0:by1, bx0:bx1] = magma(np.linspace(0.0, 1.0, bx1 - bx0))[None, :, :]
    im = Image.fromarray(canvas, "RGB")
    d = ImageDraw.Draw(im)
    f = _font(max(9, min(15, w // 12)))
    small = _font(max(8, min(12, w // 16)))
    for i, text in enumerate(labels):
        d.text((panel_box(i, w, h)[0] + 3, 4), text, fill=(0, 0, 0), font=f)
    for frac, text in ((0.0, "0"), (0.5, "0.5"), (1.0, "1")):
        x = bx0 + frac * (bx1 - bx0 - 1)
        tw = d.textlength(text, font=small)
        d.text((min(max(bx0, x - tw / 2), bx1 - tw), by1 + 2), text, fill=(0, 0, 0), font=small)
    if caption:
        d.text((3, by0), caption, fill=(0, 0, 0), font=small)
    return np.asarray(im)


# ---------------------------------------------------------------------------------- measuring

def timed(fn, repeats: int, budget_s: float):
    """Run ``fn`` up to ``repeats`` times (at least once; no new run once ``budget_s`` is spent):
    (the last result, the median wall seconds, the number of runs)."""
    walls, out = [], None
    t_start = time.perf_counter()
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        if time.perf_counter() - t_start > budget_s:
            break
    return out, statistics.median(walls), len(walls)


def simulate(scene, seconds: float):
    """The preset's foam after ``seconds`` of simulated time, ``Simulator(scene, seed=0)``."""
    from .. import Simulator

    sim = Simulator(scene, seed=0)
    return sim.advance(seconds) if seconds > 0 else sim.state


def framed(scene, state, width: int, height: int):
    """``scene`` with its camera resolved (the preset's, or auto-framed for this state and aspect),
    so that both renderers are handed one explicit camera; and the resolved render parameters."""
    from ..render.params import resolve

    p = resolve(scene, state, width=width, height=height)
    cam = {k: [float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(v)
           for k, v in p.camera.items()}
    # every renderer at exposure 0; the preset's exposure (p.exposure) is applied to all afterwards.
    # No interference colours: the reference's thin dielectric films have none (see NOTES)
    return scene.replace(render={**(scene.render or {}), "camera": cam, "exposure": 0.0,
                                 "film_thickness": None}), p


def with_seed(scene, seed: int):
    return scene.replace(render={**(scene.render or {}), "seed": int(seed)})


def call_reference(reference, scene, state, width, height, samples, max_depth, seed=0):
    """The reference image (float64 (H, W, 3)); ``seed`` goes in as a keyword where the function
    takes one, otherwise as the scene's ``render.seed``."""
    kw = dict(width=width, height=height, samples=samples, max_depth=max_depth)
    try:
        takes_seed = "seed" in inspect.signature(reference).parameters
    except (TypeError, ValueError):
        takes_seed = False
    if takes_seed:
        kw["seed"] = seed
    elif seed:
        scene = with_seed(scene, seed)
    img = np.asarray(reference(scene, state, **kw), dtype=np.float64)
    if img.shape != (height, width, 3):
        raise ValueError(f"reference: expected an image of shape {(height, width, 3)}, got {img.shape}")
    return img


def reference_key(reference, scene, state, width, height, samples, max_depth, seed) -> str:
    """What makes a reference image: the scene, the foam, the settings, the renderer (its
    description: Mitsuba's version and variant) and the source of foamlab's reference and geometry
    modules; the key of :func:`cached_reference`."""
    import hashlib
    import json

    h = hashlib.sha256()
    h.update(json.dumps(scene.to_dict(), sort_keys=True, default=str).encode())
    for a in (state.positions, state.radii):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    h.update(repr((float(state.time), width, height, samples, max_depth, seed,
                   describe_reference(reference))).encode())
    pkg = os.path.join(REPO, "foamlab")
    for d in ("", "geometry"):
        folder = os.path.join(pkg, d)
        for f in sorted(os.listdir(folder)):
            if f.endswith(".py") and (d or f == "reference.py"):
                with open(os.path.join(folder, f), "rb") as fh:
                    h.update(fh.read())
    return h.hexdigest()[:32]


def cached_reference(cache, reference, scene, state, width, height, samples, max_depth, seed, repeats,
                     budget_s):
    """The reference image with its median wall time and number of runs, from ``cache`` (a folder,
    or None for no cache) when it holds one for the same key, else rendered (timed as
    :func:`timed`) and stored there (atomically). Returns (image, seconds, runs, date rendered,
    how thick its Plateau borders were: :func:`_last_border`)."""
    from ..state import atomic_write_bytes

    key = reference_key(reference, scene, state, width, height, samples, max_depth, seed) if cache else ""
    path = os.path.join(cache, f"ref-{key}.npz") if cache else ""
    if path and os.path.isfile(path):
        try:
            with np.load(path) as z:
                img = np.array(z["image"], dtype=np.float64)
                if img.shape == (height, width, 3):
                    border = json.loads(str(z["border"])) if "border" in z.files else None
                    return img, float(z["wall_s"]), int(z["runs"]), str(z["date"]), border
        except (OSError, ValueError, KeyError):
            pass  # unreadable: render again
    img, t, n = timed(lambda: call_reference(reference, scene, state, width, height, samples, max_depth,
                                             seed=seed), repeats, budget_s)
    date = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    border = _last_border(reference)
    if path:
        import io

        os.makedirs(cache, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, image=img.astype(np.float32), wall_s=t, runs=n, date=date,
                            border=json.dumps(border))
        atomic_write_bytes(path, buf.getvalue())
        img = img.astype(np.float32).astype(np.float64)  # as a later run reads it back
    return img, t, n, date, border


def _last_border(reference):
    """How thick the reference drew the Plateau borders in its last render (foamlab.reference's
    ``LAST_INFO``): ``{"width", "borders", "entries_at_w", ...}``, or None for another reference."""
    mod = sys.modules.get(getattr(reference, "__module__", ""), None)
    info = getattr(mod, "LAST_INFO", None)
    if info is None or not hasattr(info, "border_width"):
        return None
    out = {"width": float(info.border_width)}
    out.update(info.border_match or {})
    return out


def compare(ref_srgb, test_srgb) -> dict:
    mean, p95, err = flip_stats(ref_srgb, test_srgb)
    return {"flip": mean, "flip_p95": p95, "ssim": ssim(ref_srgb, test_srgb), "err": err}


def warm_up(scene, state, reference, max_depth) -> None:
    """Compile foamlab's kernels and load Mitsuba (variant, JIT) before anything is timed."""
    from ..render import render

    render(scene, state, width=16, height=12, samples=1)
    render(scene, state, width=16, height=12, samples=1, params={"mode": "path"})
    call_reference(reference, scene, state, 16, 12, 1, max_depth)


def path_samples(scene, state, w, h, budget_s: float) -> int:
    """The samples per pixel of a path-mode render that fit in ``budget_s``: from two timed renders
    (1 and 8 samples) the set-up ``a`` and the cost per sample ``b``, then ``(budget - a) / b``
    (at least 1, at most 4096); :func:`measure_preset` then fits it to the timed runs
    (:func:`fit_budget`)."""
    from ..render import render

    t = []
    for spp in (1, 8):
        t0 = time.perf_counter()
        render(scene, state, width=w, height=h, samples=spp, params={"mode": "path"})
        t.append(time.perf_counter() - t0)
    b = max((t[1] - t[0]) / 7.0, 1e-9)
    a = max(t[0] - b, 0.0)
    return int(min(4096, max(1, math.floor((budget_s - a) / b))))


def fit_budget(run, spp: int, first, budget: float):
    """The most samples per pixel whose timed run (``run(spp) -> (image, cost, extra)``, first done
    at ``spp``: ``first``; the cost grows in proportion to the samples, seconds or a ratio) fits in
    ``budget``: when the run used less than 85 % of it, once more with the samples its cost gives
    (kept only if that run fits too); when it ran over, fewer samples (what its cost gives, and at
    least one fewer) until a run fits or one sample is left. Returns (spp, image, cost, extra)."""
    img, t, n = first
    if t < 0.85 * budget:
        more = int(min(4096, math.floor(spp * budget / max(t, 1e-9))))
        if more > spp:
            again = run(more)
            if again[1] <= budget:
                spp, (img, t, n) = more, again
    while t > budget and spp > 1:
        spp = max(1, min(spp - 1, math.floor(spp * budget / t)))
        img, t, n = run(spp)
    return spp, img, t, n


def measure_preset(name, scene, state, cfg, reference) -> dict:
    """paper mode, path mode and the reference at the table's settings: images, metrics, times."""
    from ..render import render
    from ..render.image import resolve_exposure

    w, h = cfg["width"], cfg["height"]
    scene, p = framed(scene, state, w, h)
    paper, t_paper, n_paper = timed(lambda: render(scene, state, width=w, height=h, samples=cfg["samples"]),
                                    cfg["repeats"], cfg["budget_s"])
    ref, t_ref, n_ref, ref_date, border = cached_reference(cfg.get("ref_cache"), reference, scene, state, w, h,
                                                   cfg["ref_samples"], cfg["max_depth"], 0, cfg["repeats"],
                                                   cfg["budget_s"])
    budget = min(t_paper, t_ref / 10.0)
    spp = cfg.get("path_samples") or path_samples(scene, state, w, h, budget)

    def run_path(spp):
        """Path mode at ``spp`` timed in turn with paper mode, repeat by repeat (the machine's load
        then weighs on both): (image, the median over the repeats of the path run's time over its
        budget, min(that repeat's paper run, a tenth of the reference), (median path s, runs))."""
        walls, costs = [], []
        t_start = time.perf_counter()
        img = None
        for _ in range(max(1, cfg["repeats"])):
            t0 = time.perf_counter()
            render(scene, state, width=w, height=h, samples=cfg["samples"])
            t1 = time.perf_counter()
            img = render(scene, state, width=w, height=h, samples=spp, params={"mode": "path"})
            t2 = time.perf_counter()
            walls.append(t2 - t1)
            costs.append((t2 - t1) / min(t1 - t0, t_ref / 10.0))
            if t2 - t_start > cfg["budget_s"]:
                break
        return img, statistics.median(costs), (statistics.median(walls), len(walls))

    first = run_path(spp)
    if cfg.get("path_samples"):
        path, cost, (t_path, n_path) = first
    else:
        spp, path, cost, (t_path, n_path) = fit_budget(run_path, spp, first, 1.0)
    stops = resolve_exposure(ref, p.exposure)
    gain = 2.0 ** stops
    ref_s = to_srgb(ref * gain, p.tonemap)
    row = {"preset": name, "seconds": FRAMES.get(name, 0.0), "bubbles": len(state.radii),
           "tonemap": p.tonemap, "camera": p.camera, "exposure": stops, "samples": cfg["samples"],
           "ref_samples": cfg["ref_samples"], "path_samples": spp, "budget_s": budget, "path_cost": cost,
           "paper_s": t_paper, "paper_runs": n_paper, "path_s": t_path, "path_runs": n_path,
           "ref_s": t_ref, "ref_runs": n_ref, "ref_date": ref_date, "border": border, "scene": scene,
           "plateau_width": float(p.plateau_width), "ref_srgb": ref_s,
           "paper_srgb": to_srgb(paper * gain, p.tonemap), "path_srgb": to_srgb(path * gain, p.tonemap)}
    for mode in ("paper", "path"):
        row.update({f"{mode}_{k}": v for k, v in compare(ref_s, row[f"{mode}_srgb"]).items()})
    return row


def spp_sweep(row, state, cfg, reference) -> list[dict]:
    """Both modes at each of ``cfg['sweep']`` samples per pixel against the row's reference; last,
    the reference at seed 1 against the reference at seed 0 (its own noise floor)."""
    from ..render import render

    scene, w, h, kind = row["scene"], cfg["width"], cfg["height"], row["tonemap"]
    gain = 2.0 ** row["exposure"]
    out = []
    for mode in ("paper", "path"):
        for spp in cfg["sweep"]:
            img, t, n = timed(lambda spp=spp, mode=mode: render(scene, state, width=w, height=h, samples=spp,
                                                                params={"mode": mode}),
                              cfg["repeats"], cfg["budget_s"])
            r = compare(row["ref_srgb"], to_srgb(img * gain, kind))
            out.append({"preset": row["preset"], "what": f"foamlab {mode}", "samples": spp, "wall_s": t,
                        "runs": n, **r})
    other, t, _n, _date, _border = cached_reference(cfg.get("ref_cache"), reference, scene, state, w, h,
                                           cfg["ref_samples"], cfg["max_depth"], 1, 1, 0.0)
    other_s = to_srgb(other * gain, kind)
    r = compare(row["ref_srgb"], other_s)
    same = bool(np.array_equal(other_s, row["ref_srgb"]))
    out.append({"preset": row["preset"], "what": "reference, seed 1 vs 0", "samples": cfg["ref_samples"],
                "wall_s": t, "runs": 1, "seed_ignored": same, **r})
    return out


# ----------------------------------------------------------------------------------- writing

def _fmt(x) -> str:
    if isinstance(x, bool):
        return "yes" if x else ""
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "n/a"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        if abs(x) >= 10:
            return f"{x:.1f}"
        return f"{x:.3g}" if abs(x) >= 0.001 or x == 0 else f"{x:.2e}"
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    return str(x)


def md_table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join(" --- " for _ in headers) + "|"]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


LOOK_HEADERS = ["preset", "frame s", "bubbles", "ref spp", "reference s", "paper spp", "paper s",
                "paper FLIP", "paper SSIM", "path spp", "path s", "path FLIP", "path SSIM",
                "path / paper FLIP"]
SWEEP_HEADERS = ["preset", "render", "spp", "wall s", "FLIP mean", "FLIP p95", "SSIM"]


def look_table(rows) -> str:
    """The headline table: one row per preset."""
    return md_table(LOOK_HEADERS, [
        [r["preset"], r["seconds"], r["bubbles"], r["ref_samples"], r["ref_s"], r["samples"], r["paper_s"],
         r["paper_flip"], r["paper_ssim"], r["path_samples"], r["path_s"], r["path_flip"], r["path_ssim"],
         r["path_flip"] / max(r["paper_flip"], 1e-12)] for r in rows])


def sweep_table(rows) -> str:
    return md_table(SWEEP_HEADERS, [
        [r["preset"], r["what"] + (" (seed ignored: identical)" if r.get("seed_ignored") else ""),
         r["samples"], r["wall_s"], r["flip"], r["flip_p95"], r["ssim"]] for r in rows])


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        import numba

        threads = f", numba {numba.__version__} with {numba.get_num_threads()} threads"
    except ImportError:  # pragma: no cover - numba is a dependency
        threads = ""
    return f"{os.cpu_count()} CPUs ({cpu}, {platform.machine()}), Python {platform.python_version()}{threads}"


def header(cfg, info) -> str:
    frames = ", ".join(f"{n} {FRAMES.get(n, 0.0):g} s" for n in cfg["presets"])
    return (f"Generated by `python -m foamlab {info['command']}` on {info['date']} in "
            f"{info['total_s']:.0f} s; {info['machine']}; load average {info['load'][0]:.2f} at "
            f"start, {info['load'][1]:.2f} at the end.\n\n"
            f"- reference: {info['reference']}, maximum path depth {info['max_depth']}\n"
            f"- size {cfg['width']}x{cfg['height']}"
            + (f" ({SIZE_NOTE})" if (cfg['width'], cfg['height']) == (400, 315) else "")
            + f"; foamlab paper mode {cfg['samples']} samples per pixel, path mode as many as fit in "
            f"the stricter of paper mode's wall time and a tenth of the reference's (each path run timed "
            f"in turn with a paper run, repeat by repeat: the median of the pairs' ratios at most 1), "
            f"reference {cfg['ref_samples']}\n"
            "- exposure: every renderer at 0 stops, then one exposure for all three pictures (the "
            "preset's, or where it is auto the reference's automatic exposure)\n"
            f"- frames (simulated seconds, `Simulator(scene, seed=0)`): {frames}\n"
            f"- wall times: median of up to {cfg['repeats']} warm renders (one small render of each "
            f"renderer first compiles foamlab's kernels and loads Mitsuba; no new repeat once "
            f"{cfg['budget_s']:g} s are spent), including each renderer's scene setup\n"
            + (f"- reference images and their wall times from the cache (`--ref-cache`), rendered "
               f"{', '.join(sorted(set(info['ref_dates'])))}; the key is the scene, the foam, the "
               "settings, Mitsuba's version and variant and foamlab's reference and geometry code\n"
               if info.get("ref_dates") else "")
            + f"- FLIP: `flip-evaluator` {info['flip_version']}, LDR, default 67 pixels per degree, "
            f"on the tone-mapped sRGB images; SSIM: scikit-image {info['skimage_version']}, "
            "`channel_axis=-1`, `data_range=1.0`, same images\n")


NOTES = """\
FLIP is 0 for identical images and approaches 1 where they differ completely; it weights the
differences a viewer notices (edges, contrast at the viewing distance of 67 pixels per degree). SSIM
is 1 for identical images. Both compare the pictures after the preset's tone map and the sRGB curve,
so they measure what is seen, not linear radiance.

Where neither picture holds foam (sky, floor, objects) the two renderers mostly agree, so the mean
FLIP grows with the share of the picture the foam covers; the 95th percentile is the foam's.

The renderers answer different questions: the reference path-traces the exact film geometry
(`foamlab.reference`: films as thin dielectric sheets, Plateau borders as water tubes, shadows and
interreflections up to the maximum path depth; the tubes as thick as makes camera rays enter them as
often as §5's rules find Plateau borders on the same rays, at most `w`, see each preset's note); foamlab's paper mode composites the films, separating
films and Plateau borders a ray meets with the §5 rules and no global light transport; its path mode
follows light along the same §5 reconstruction (reflection by the films, scattering by the borders,
shadows, interreflection). A large FLIP is a difference in look, not necessarily an error of either;
the side-by-side images show where it lies.

Interference colours (`film_thickness`, on in `dry`) are switched off for all three pictures here:
the reference's films (Mitsuba's `thindielectric`) have no thin-film interference to compare them with;
tests/render/test_interference.py checks foamlab's film colours against `tmm` and `colour-science`
instead.

One limit of the reference to keep in mind: point and directional lights have no extent, and a path
tracer cannot reach them through a refracting surface, so in the reference they light nothing that is
seen only through a water tube (their caustics are missing). Path mode's borders scatter light about a
cone (§5.2) and see such lights; where a preset is lit mostly by them, part of path mode's difference
from the reference is the reference's.
"""


def write_markdown(path, cfg, info, rows, sweep, img_names) -> None:
    from ..state import atomic_write_bytes

    parts = ["# foamlab against a path-traced reference\n", header(cfg, info),
             "## Per preset\n", look_table(rows), NOTES]
    for r, img in zip(rows, img_names):
        cam = r["camera"]
        parts.append(f"### {r['preset']}\n\n![{r['preset']}: paper, path, reference, FLIP of path]({img})\n\n"
                     f"Camera {_vec(cam['position'])} looking at {_vec(cam['look_at'])}, fov "
                     f"{cam['fov']:g}; tone map {r['tonemap']}, exposure {r['exposure']:.2f} stops; "
                     f"FLIP p95 paper {r['paper_flip_p95']:.3f}, path {r['path_flip_p95']:.3f}; path "
                     f"mode's budget {r['budget_s']:.2f} s; timed runs: paper {r['paper_runs']}, path "
                     f"{r['path_runs']}, reference {r['ref_runs']}; path mode's runs took "
                     f"{r['path_cost']:.2f} of their paired paper runs' time (median)."
                     + border_note(r) + "\n")
    if sweep:
        parts.append("## foamlab's samples per pixel against the reference\n")
        parts.append(f"Each foamlab render against the same reference ({cfg['ref_samples']} samples per "
                     "pixel) as the table above. The last row of each preset renders the reference "
                     "again with seed 1: its FLIP against the seed-0 reference is the reference's own "
                     "noise floor, the least any picture could score against it.\n")
        parts.append(sweep_table(sweep))
    atomic_write_bytes(path, "\n".join(parts).encode())


def border_note(row) -> str:
    """The reference's Plateau border tubes of a row, in words (empty for a stand-in reference)."""
    b = row.get("border")
    if not b:
        return ""
    w = row["plateau_width"]
    text = f" The reference's Plateau borders: tubes of diameter {b['width']:.3g} ({b['width'] / w:.2f} w)"
    if b.get("entries_at_w") is not None:
        text += (f"; on {b['rays']} camera rays §5 finds {b['borders']} borders, tubes of diameter "
                 f"w = {w:.3g} would be entered {b['entries_at_w']:g} times")
        if b.get("entries_at_first") is not None:
            text += f", at {b['borders'] / b['entries_at_w'] * w:.3g} {b['entries_at_first']:g} times"
    return text + "."


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


def write_image(path, row) -> None:
    from ..render.image import save_png

    cap = (f"{row['preset']}: FLIP paper {row['paper_flip']:.3f}, path {row['path_flip']:.3f}; "
           f"SSIM paper {row['paper_ssim']:.3f}, path {row['path_ssim']:.3f}")
    img = side_by_side([row["paper_srgb"], row["path_srgb"], row["ref_srgb"]], row["path_err"],
                       labels=(f"paper {row['samples']} spp", f"path {row['path_samples']} spp",
                               f"reference {row['ref_samples']} spp", "FLIP of path"), caption=cap)
    save_png(path, img)


# ------------------------------------------------------------------------------------ command

def _ints(text, what):
    return positive_ints(text, what, PROG)


def _names(text, what):
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    for n in names:
        if not os.path.isfile(os.path.join(REPO, "presets", f"{n}.json")):
            raise UsageError(f"{what}: no preset {n!r} in presets/ (choose from "
                             f"{', '.join(PRESETS)})", PROG)
    return names


def parse(argv):
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="160x126, few samples, slide and dry (seconds, not minutes)")
    ap.add_argument("--out", help="folder for look.md and img/ (default docs/; --quick: a new "
                                  "temporary folder)")
    ap.add_argument("--presets", help=f"comma-separated (default {','.join(PRESETS)})")
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--samples", type=int, help="foamlab's samples per pixel in the table")
    ap.add_argument("--ref-samples", type=int, help="the reference's samples per pixel")
    ap.add_argument("--path-samples", type=int, help="path mode's samples per pixel in the table (default: "
                                                     "as many as fit in its time budget)")
    ap.add_argument("--sweep", help="foamlab's samples per pixel in the sweep, e.g. 1,4,16,64")
    ap.add_argument("--sweep-presets", help="presets of the sweep ('' for none)")
    ap.add_argument("--repeats", type=int, help="timed renders per figure (median)")
    ap.add_argument("--max-depth", type=int, help="the reference's maximum path depth")
    ap.add_argument("--ref-cache", metavar="DIR",
                    help="keep the reference's images and times here and reuse them while the scene, "
                         "foam, settings, Mitsuba and foamlab's reference code are the same (default "
                         "out/look-cache; --quick: none)")
    ap.add_argument("--no-ref-cache", action="store_true", help="render every reference afresh")
    a = ap.parse_args(argv)
    cfg = dict(QUICK if a.quick else FULL)
    for key in ("width", "height", "samples", "ref_samples", "path_samples", "repeats", "max_depth"):
        v = getattr(a, key)
        if v is not None:
            if v < 1:
                raise UsageError(f"--{key.replace('_', '-')} must be >= 1, got {v}", PROG)
            cfg[key] = v
    if a.presets is not None:
        cfg["presets"] = _names(a.presets, "--presets")
    if a.sweep is not None:
        cfg["sweep"] = _ints(a.sweep, "--sweep")
    if a.sweep_presets is not None:
        cfg["sweep_presets"] = _names(a.sweep_presets, "--sweep-presets")
    cfg["sweep_presets"] = tuple(n for n in cfg["sweep_presets"] if n in cfg["presets"])
    if not cfg["presets"]:
        raise UsageError("--presets: name at least one preset", PROG)
    if a.out is not None:
        check_writable_folder(a.out, "--out", PROG)
    out = a.out or (None if a.quick else os.path.join(REPO, "docs"))  # None: a temporary folder
    if a.no_ref_cache and a.ref_cache:
        raise UsageError("--ref-cache and --no-ref-cache: choose one", PROG)
    cfg["ref_cache"] = None if a.no_ref_cache else (a.ref_cache or (None if a.quick else DEFAULT_CACHE))
    if cfg["ref_cache"] and os.path.exists(cfg["ref_cache"]) and not os.path.isdir(cfg["ref_cache"]):
        raise UsageError(f"--ref-cache: {cfg['ref_cache']} is not a folder", PROG)
    return a, cfg, out


def run(argv: list[str], reference=None) -> int:
    """``foamlab bench look [--quick] [--out DIR] [--presets A,B] [--width W] [--height H]
    [--samples S] [--ref-samples S] [--sweep 1,4,..] [--sweep-presets A,B] [--repeats R]
    [--max-depth D]``. ``reference`` (for tests): a stand-in for ``render_reference``."""
    try:
        a, cfg, out = parse(argv)
        require(("flip_evaluator", "skimage"))
        if reference is None:
            reference = default_reference()
        elif a.ref_cache is None:
            cfg["ref_cache"] = None  # a stand-in reference (tests) is cached only where asked
    except UsageError as e:
        print(e.line(), file=sys.stderr)
        return 2
    except MissingExtra as e:
        print(e.line(), file=sys.stderr)
        return 2
    except ImportError as e:  # foamlab.reference itself is absent or broken
        print(f"{PROG}: the reference renderer does not import ({e}); {INSTALL}", file=sys.stderr)
        return 2
    unavailable = getattr(sys.modules.get("foamlab.reference"), "ReferenceUnavailable", ())
    try:
        return _run(a, cfg, out, argv, reference)
    except unavailable as e:  # Mitsuba there, but no variant or geometry works
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2


def _run(a, cfg, out, argv, reference) -> int:
    from ..scene import Scene

    if out is None:
        out = tempfile.mkdtemp(prefix="foamlab-look-")
    def say(text):
        print(text, flush=True)

    load0 = os.getloadavg()
    t_start = time.perf_counter()
    cmd = shown_command(["bench", "look", *argv])
    say(f"{PROG}: {cfg['width']}x{cfg['height']}, foamlab {cfg['samples']} spp, reference "
        f"{cfg['ref_samples']} spp, presets {', '.join(cfg['presets'])}; writing to {out}")
    os.makedirs(os.path.join(out, "img"), exist_ok=True)
    rows, sweep, imgs = [], [], []
    warmed = False
    for name in cfg["presets"]:
        scene = Scene.load(os.path.join(REPO, "presets", f"{name}.json"))
        t0 = time.perf_counter()
        state = simulate(scene, FRAMES.get(name, 0.0))
        if not warmed:
            warm_up(scene, state, reference, cfg["max_depth"])
            warmed = True
        row = measure_preset(name, scene, state, cfg, reference)
        rows.append(row)
        say(f"  {name}: {row['bubbles']} bubbles after {row['seconds']:g} s; FLIP paper "
            f"{row['paper_flip']:.3f} ({row['paper_s']:.2f} s), path {row['path_flip']:.3f} "
            f"({row['path_samples']} spp, {row['path_s']:.2f} s); reference {row['ref_s']:.2f} s "
            f"({time.perf_counter() - t0:.0f} s with simulation)")
        img = os.path.join("img", f"look-{name}.png")
        write_image(os.path.join(out, img), row)
        imgs.append(img)
        if name in cfg["sweep_presets"]:
            sweep += spp_sweep(row, state, cfg, reference)
    info = {"command": cmd, "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
            "machine": machine(), "reference": describe_reference(reference),
            "max_depth": reference_max_depth(reference, cfg["max_depth"]),
            "flip_version": _version("flip-evaluator"), "skimage_version": _version("scikit-image"),
            "total_s": time.perf_counter() - t_start, "load": (load0[0], os.getloadavg()[0]),
            "ref_dates": [r["ref_date"] for r in rows] if cfg.get("ref_cache") else []}
    say("")
    say(look_table(rows))
    if sweep:
        say(sweep_table(sweep))
    write_markdown(os.path.join(out, "look.md"), cfg, info, rows, sweep, imgs)
    say(f"wrote {os.path.join(out, 'look.md')} and {len(imgs)} image(s) in {os.path.join(out, 'img')}; "
        f"total {info['total_s']:.0f} s")
    return 0


def _version(dist: str) -> str:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # noqa: BLE001
        return "?"
