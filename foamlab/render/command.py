"""``python -m foamlab render PRESET [--state FILE.npz --frame K | --seconds S] --out IMAGE.png
[--width W --height H --samples S --seed N] [--time-limit S] [--mode paper|path] [--denoise auto|true|false]
[--aperture R [--focus D]] [--exposure STOPS|auto] [--exr] [--reference [--max-depth N] [--variant V]
[--border-width matched|D]]``: render one frame to a PNG with its metadata.

``--time-limit S`` renders passes of ``--samples`` each, with the seeds ``seed, seed + 1, ...``,
for as long as the next is expected to end within ``S`` seconds (at least one) and averages them
(foamlab/render/renderer.py ``time_limited``); the PNG's metadata records ``passes`` and
``samples_done``.

``--aperture`` and ``--focus`` set the camera's thin lens (``render.camera.aperture_radius`` and
``focus_distance``, foamlab/render/camera.py): depth of field, in both modes and the reference.

``--denoise`` overrides the preset's ``render.denoise`` (path mode's images through Open Image
Denoise, foamlab/render/denoise.py): ``false`` keeps the raw Monte Carlo image, e.g. for a
compositor's own denoiser together with ``--exr``.

``--exposure`` overrides the preset's ``render.exposure`` (a number of stops from -20 to 20, or
``auto``: chosen from the image, foamlab/render/image.py ``auto_exposure``); the stops used are in the
PNG's metadata as ``exposure``. ``--exr`` also writes the scene-linear image, before exposure and tone
mapping, beside the PNG (same name, ``.exr``; OpenEXR RGB float32, the same metadata in its header),
so a compositor gets the radiance and the PNG is ``tonemap(exr * 2^exposure)``.

``--reference`` writes Mitsuba 3's path-traced reference (foamlab/reference.py) instead of the §5
render, with the same parameters, tone mapping and metadata, plus a ``reference`` entry (variant,
maximum depth, the Plateau border tubes' diameter: ``--border-width``, default ``matched``, see
``foamlab.reference.matched_border_width``); it needs the ``reference`` extra, and without it prints
one line naming the extra.

The state is frame ``K`` (default 0) of a frames file written by ``foamlab simulate``, or the
preset's foam after ``S`` simulated seconds, or (neither given) the preset's initial foam. Bad
input prints one line, ``foamlab render: error: ...``, and returns 2.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time

from ..cliutil import (Parser, UsageError, add_denoise_flag, add_lens_flags, check_writable_file,
                       denoise_setting, lens_settings, with_lens)
from . import warm

PROG = "foamlab render"


def _parser() -> Parser:
    p = Parser(prog=PROG, description="Render one frame of a preset with the §5 foam shader.")
    p.add_argument("preset", help="preset JSON file")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--state", metavar="FILE.npz", help="frames file written by 'foamlab simulate'")
    src.add_argument("--seconds", type=float, metavar="S", help="simulate S seconds from the preset first")
    p.add_argument("--frame", type=int, metavar="K", help="frame index in --state (default 0; -1 = last)")
    p.add_argument("--out", required=True, metavar="IMAGE.png", help="PNG to write (atomically)")
    p.add_argument("--width", type=int, metavar="W")
    p.add_argument("--height", type=int, metavar="H")
    p.add_argument("--samples", type=int, metavar="S", help="samples per pixel")
    p.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="render passes of --samples each (new seeds) for as long as they fit in "
                        "SECONDS, at least one, and average them (the denoiser runs after)")
    p.add_argument("--seed", type=int, metavar="N", help="sampling seed (default: the preset's, 0)")
    p.add_argument("--mode", choices=("paper", "path"),
                   help="paper: the §5 shader; path: light transport along the same reconstruction "
                        "(default: the preset's render.mode, paper)")
    p.add_argument("--radiance-cache", action="store_true",
                   help="path mode with its radiance cache (render.radiance_cache, its defaults): a "
                        "converged-looking frame in a few samples, biased (implies --mode path)")
    add_denoise_flag(p, "path mode's image")
    add_lens_flags(p)
    p.add_argument("--exposure", metavar="STOPS|auto",
                   help="stops from -20 to 20, or auto (default: the preset's render.exposure, auto)")
    p.add_argument("--exr", action="store_true",
                   help="also write the linear image before exposure and tone map beside the PNG, as .exr")
    p.add_argument("--reference", action="store_true",
                   help="write Mitsuba 3's path-traced reference instead (needs the 'reference' extra)")
    p.add_argument("--max-depth", type=int, metavar="N",
                   help="with --reference: the path tracer's maximum depth (default 128)")
    p.add_argument("--variant", metavar="V",
                   help="with --reference: the Mitsuba variant (default llvm_ad_rgb if it works, "
                        "else scalar_rgb)")
    p.add_argument("--border-width", metavar="matched|D",
                   help="with --reference: the Plateau border tubes' diameter, 'matched' (default: as "
                        "much border as the §5 rules find on camera rays) or a number >= 0")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _load_state(args, scene):
    from ..state import load_frames

    if args.state is not None:
        try:
            frames, _ = load_frames(args.state)
        except FileNotFoundError:
            raise UsageError(f"--state: no such file: {args.state}") from None
        except Exception as e:  # a damaged or foreign file
            raise UsageError(f"--state: cannot read {args.state} as a frames file ({e})") from None
        if not frames:
            raise UsageError(f"--state: {args.state} holds no frames")
        k = 0 if args.frame is None else args.frame
        if not -len(frames) <= k < len(frames):
            raise UsageError(f"--frame: must be from 0 to {len(frames) - 1} (or -1 for the last), got {k}")
        return frames[k]
    if args.frame is not None:
        raise UsageError("--frame needs --state")
    if args.seconds is not None:
        if not (math.isfinite(args.seconds) and args.seconds >= 0):
            raise UsageError(f"--seconds: must be a finite number >= 0, got {args.seconds}")
        import foamlab

        sim = foamlab.Simulator(scene)
        if args.seconds > 0:
            sim.advance(args.seconds)
        return sim.state
    return scene.initial_state()


def _warm_child(args, scene):
    """foamlab/render/warm.py's child for the mode this command renders in, where a simulation
    runs first (``--seconds`` above 0) and the kernels are not cached yet; else None."""
    if args.reference or not args.seconds or args.state is not None:
        return None
    if args.mode is not None:
        scene = scene.replace(render=dict(scene.render or {}, mode=args.mode))
    return warm.start(scene)


def run(argv: list[str]) -> int:
    """Entry point (``argv`` without the word ``render``); returns the exit status."""
    from ..errors import PresetError, SimulationError
    from ..scene import Scene

    try:
        args = _parser().parse_args(argv)
        for name in ("width", "height", "samples"):
            v = getattr(args, name)
            if v is not None and v < 1:
                raise UsageError(f"--{name}: must be a positive integer, got {v}")
        if args.seed is not None and args.seed < 0:
            raise UsageError(f"--seed: must be an integer >= 0, got {args.seed}")
        if args.radiance_cache and (args.mode == "paper" or args.reference):
            raise UsageError("--radiance-cache: path mode's estimator, not with "
                             + ("--reference" if args.reference else "--mode paper"))
        if not args.reference:
            for flag, v in (("--max-depth", args.max_depth), ("--variant", args.variant),
                            ("--border-width", args.border_width)):
                if v is not None:
                    raise UsageError(f"{flag} needs --reference")
        elif args.max_depth is not None and args.max_depth < 1:
            raise UsageError(f"--max-depth: must be a positive integer, got {args.max_depth}")
        args.border_width = _border_width_arg(args.border_width)
        exposure = _exposure_arg(args.exposure)
        lens = lens_settings(args.aperture, args.focus)
        if args.time_limit is not None:
            if not (math.isfinite(args.time_limit) and 0 < args.time_limit <= 86400):
                raise UsageError(f"--time-limit: must be a number of seconds > 0 and at most 86400, "
                                 f"got {args.time_limit}")
            if args.reference:
                raise UsageError("--time-limit: not with --reference (Mitsuba takes --samples)")
        check_writable_file(args.out, "--out")
        if not args.out.lower().endswith(".png"):
            raise UsageError(f"--out: must name a .png file, got {args.out}")
        scene = with_lens(Scene.load(args.preset), lens)
        # a fresh install compiles the shader in a child process while the foam is simulated here
        child = _warm_child(args, scene)
        try:
            state = _load_state(args, scene)
        except BaseException:
            warm.stop(child)
            raise
        warm.wait(child)  # then the render below loads the kernels from numba's cache

        from . import renderer
        from .params import resolve

        over = {"seed": args.seed} if args.seed is not None else {}
        if exposure is not None:
            over["exposure"] = exposure
        if args.mode is not None:
            over["mode"] = args.mode
        if args.radiance_cache:  # foamlab/render/cache.py
            over["mode"] = "path"
            over["radiance_cache"] = True
        if args.denoise is not None:
            over["denoise"] = denoise_setting(args.denoise)
        params = resolve(scene, state, width=args.width, height=args.height, samples=args.samples,
                         overrides=over or None)
        if args.reference:
            return _reference(args, scene, state, params)
        # the image before exposure (kept for --exr); _write applies the exposure
        frame = renderer.prepare(scene, state, dataclasses.replace(params, exposure=0.0))
        bar = None
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=100, desc="render", unit="%", file=sys.stderr, leave=False,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")

        def progress(f):
            if bar is not None:
                bar.n = round(100 * f)
                bar.refresh()

        t0 = time.perf_counter()
        passes = 1
        try:
            if args.time_limit is not None:
                img, passes = renderer.time_limited(frame, args.time_limit, progress=progress)
            else:
                img = renderer.render_frame(frame, progress=progress)
        finally:
            if bar is not None:
                bar.close()
        dt = time.perf_counter() - t0
        meta = {"scene": scene.to_dict(), "render": params.to_dict(), "state_time": state.time,
                "bubbles": int(state.count), "seconds": dt}
        if args.time_limit is not None:  # passes of `samples` with seeds seed, seed + 1, ...
            meta.update(time_limit=args.time_limit, passes=passes, samples_done=passes * params.samples)
        stops = _write(args, img, meta, params)
        if not args.quiet:
            print(f"{args.out}: {params.width}x{params.height}, {passes * params.samples} spp"
                  + (f" ({passes} passes in the {args.time_limit:g}-s limit)" if args.time_limit else "") + ", "
                  f"{state.count} bubbles, exposure {_stops(stops, params)}, {dt:.2f} s"
                  + (f"; linear image in {exr_path(args.out)}" if args.exr else ""), file=sys.stderr)
        return 0
    except (UsageError, PresetError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"{PROG}: error: simulation failed: {e}", file=sys.stderr)
        return 2


def _exposure_arg(text):
    """``--exposure``: None (not given), ``"auto"`` or a number of stops from -20 to 20."""
    if text is None:
        return None
    if text == "auto":
        return "auto"
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and -20.0 <= x <= 20.0):
        raise UsageError(f'--exposure: must be a number of stops from -20 to 20, or "auto", got {text!r}')
    return x


def exr_path(png_path) -> str:
    """Where ``--exr`` writes: the PNG's name with ``.exr`` for ``.png``."""
    return os.path.splitext(os.fspath(png_path))[0] + ".exr"


def _stops(stops, params) -> str:
    return f"{stops:+.2f}" + (" (auto)" if params.exposure == "auto" else "")


def _write(args, img, meta, params) -> float:
    """``img`` is the linear image before exposure. The PNG (exposed, tone-mapped sRGB, with the
    metadata and the stops used as ``exposure``) and with ``--exr`` the linear image itself as
    OpenEXR, each written atomically; a failure names the flag. Returns the stops used."""
    from .image import apply_exposure, resolve_exposure, save_exr, save_png

    stops = resolve_exposure(img, params.exposure)
    meta = {**meta, "exposure": stops}
    try:
        save_png(args.out, apply_exposure(img.copy() if args.exr else img, stops), meta, params.tonemap)
    except OSError as e:
        raise UsageError(f"--out: cannot write {args.out}: {e.strerror or e}") from None
    if args.exr:
        try:
            save_exr(exr_path(args.out), img, meta)
        except OSError as e:
            raise UsageError(f"--exr: cannot write {exr_path(args.out)}: {e.strerror or e}") from None
    return stops


def _border_width_arg(text):
    """``--border-width``: None or ``matched`` -> "matched", else a number >= 0."""
    if text is None or text == "matched":
        return "matched"
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise UsageError(f"--border-width: must be 'matched' or a number >= 0, got {text}")
    return v


def _reference(args, scene, state, params) -> int:
    """The ``--reference`` path: Mitsuba's image, written like the §5 render."""
    from .. import reference

    try:
        linear = dataclasses.replace(params, exposure=0.0)  # _write applies the exposure
        img, info = reference.render_reference_resolved(scene, state, linear, max_depth=args.max_depth,
                                                        variant=args.variant, border_width=args.border_width)
    except reference.ReferenceUnavailable as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    meta = {"scene": scene.to_dict(), "render": params.to_dict(), "state_time": state.time,
            "bubbles": int(state.count), "seconds": info.seconds, "reference": info.to_dict()}
    stops = _write(args, img, meta, params)
    if not args.quiet:
        print(f"{args.out}: Mitsuba reference ({info.variant}, max depth {info.max_depth}, border tubes "
              f"{info.border_width:.3g} wide), "
              f"{params.width}x{params.height}, {params.samples} spp, {state.count} bubbles, "
              f"exposure {_stops(stops, params)}, "
              f"{info.seconds:.2f} s (mesh {info.mesh_seconds:.2f}, scene {info.scene_seconds:.2f}, "
              f"render {info.render_seconds:.2f})", file=sys.stderr)
    return 0


def main() -> None:  # pragma: no cover
    raise SystemExit(run(sys.argv[1:]))


if __name__ == "__main__":  # pragma: no cover
    main()
