"""``python -m foamlab bench path [--quick]``: what path mode's samples cost and buy.

On one preset (default ``slide-3000`` after 2 simulated seconds, 800x630, the preset's camera or the
auto-framed one):

1. **Cost.** Full-frame path-mode renders at 1 and 4 samples per pixel (median of ``--repeats``
   warm runs each) give the frame's set-up ``a`` (flattening, grid, tables) and the time of one
   sample of every pixel ``b``: ``t(s) = a + b s``; ``b / (W H)`` is the time per sample per pixel.
   The same for paper mode, as a yardstick.
2. **Convergence.** Path mode's own ``--ref-samples`` image (default 1,024, seed 1) is the
   converged picture; renders with ``--spp`` samples (seed 0) are compared with it by FLIP (LDR,
   after one exposure, the reference's automatic one, and the preset's tone map) and by the RMS of
   the linear difference. To keep the converged image affordable it is rendered on a centred
   window (``--window``, default 200x158, a sixteenth of the frame): each pixel's samples depend
   only on the seed and the pixel's index, so a window's pixels are exactly the full frame's, and
   the low-sample images are compared on the same window.
   The floor: another image of as many samples with seed 2, against the converged one: no
   image of this estimator can be expected to score below it.
3. **The answer.** The least samples with FLIP <= ``--target`` (default 0.05) and what a full frame
   with them costs, ``a + b s``, against the issue's 10 s.

Writes ``path.md`` and ``img/path-convergence.png`` (FLIP and time against samples; needs the
``chart`` extra, matplotlib; without it the table only) into ``--out`` (default ``docs/``;
``--quick`` a temporary folder), atomically.

``--radiance-cache``: the same study of path mode with ``render.radiance_cache`` on (its default
settings; foamlab/render/cache.py), into ``path-cache.md`` and ``img/path-cache-convergence.png``;
the set-up ``a`` then includes the cache's build. Being biased, that estimator converges to an image
of its own: the study also scores its converged image against plain path mode's (as many samples,
seed 1), the distance its speed costs.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import statistics
import sys
import tempfile
import time

import numpy as np

from ..cliutil import Parser, UsageError, check_writable_folder, positive_ints
from . import REPO, shown_command

PROG = "foamlab bench path"
FULL = dict(preset="slide-3000", seconds=2.0, width=800, height=630, window=(200, 158),
            spp=(1, 2, 4, 8, 16, 32, 64, 128, 256), ref_samples=1024, repeats=3, target=0.05)
QUICK = dict(preset="slide", seconds=0.0, width=160, height=126, window=(48, 36), spp=(1, 4, 16),
             ref_samples=64, repeats=1, target=0.05)
NOTE = ("The converged image is itself a Monte Carlo estimate: FLIP against it includes its own noise, "
        "so the error of the last rows flattens towards the floor above. Path mode's grain comes mostly "
        "from the studio's contrast (a constant environment of the same mean brightness leaves an eighth of "
        "a sample's variance on this scene) and most of it from the light that films mirror; the films' "
        "next event (render key film_next_event, on by default) estimates that light by a shadow ray and "
        "takes 0.41 x the variance of the path's own reflections alone here: docs/render.md, \"Where path "
        "mode's noise comes from\").\n")
CACHE_NOTE = ("With the radiance cache the camera ray's films and borders are composited as the paper's §5 "
              "composites them and only the pixel's antialiasing, the films' exact mirror images and the "
              "objects' bounces vary from sample to sample; the light of the foam's multiple scattering comes "
              "from the cache, built once a frame from the frame's seed (docs/render.md, \"The radiance "
              "cache\"). Its converged image is therefore its own: FLIP against it measures the noise, the "
              "comparison with plain path mode above the bias.\n")
PLAIN_SAMPLES = 256  # plain path mode's image that the cache's converged one is compared with
TARGET_S = 10.0  # the budget for a converged-looking 800x630 frame on this machine


def _ints(text, what):
    return positive_ints(text, what, PROG)


def parse(argv):
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="slide's first frame, small, few samples")
    ap.add_argument("--out", help="folder for path.md and img/ (default docs/)")
    ap.add_argument("--preset")
    ap.add_argument("--seconds", type=float, help="simulated seconds before the frame")
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--window", help="WxH of the centred window of the convergence study")
    ap.add_argument("--spp", help="samples per pixel of the study, e.g. 1,4,16,64")
    ap.add_argument("--ref-samples", type=int, help="samples of the converged image")
    ap.add_argument("--repeats", type=int)
    ap.add_argument("--target", type=float, help="the FLIP that counts as converged-looking")
    ap.add_argument("--radiance-cache", action="store_true",
                    help="study path mode with render.radiance_cache on (writes path-cache.md)")
    a = ap.parse_args(argv)
    cfg = dict(QUICK if a.quick else FULL)
    cfg["cache"] = bool(a.radiance_cache)
    for key in ("width", "height", "ref_samples", "repeats"):
        v = getattr(a, key)
        if v is not None:
            if v < 1:
                raise UsageError(f"--{key.replace('_', '-')}: must be >= 1, got {v}", PROG)
            cfg[key] = v
    if a.preset is not None:
        cfg["preset"] = a.preset
    if a.seconds is not None:
        if not (math.isfinite(a.seconds) and a.seconds >= 0):
            raise UsageError(f"--seconds: must be a finite number >= 0, got {a.seconds}", PROG)
        cfg["seconds"] = a.seconds
    if a.target is not None:
        if not (0 < a.target < 1):
            raise UsageError(f"--target: must be between 0 and 1, got {a.target}", PROG)
        cfg["target"] = a.target
    if a.spp is not None:
        cfg["spp"] = _ints(a.spp, "--spp")
    if a.window is not None:
        try:
            w, h = (int(x) for x in a.window.lower().split("x"))
        except ValueError:
            raise UsageError(f"--window: must be WxH, got {a.window!r}", PROG) from None
        cfg["window"] = (w, h)
    w, h = cfg["window"]
    if not (1 <= w <= cfg["width"] and 1 <= h <= cfg["height"]):
        raise UsageError(f"--window: must fit in {cfg['width']}x{cfg['height']}, got {w}x{h}", PROG)
    if a.out is not None:
        check_writable_folder(a.out, "--out", PROG)
    out = a.out or (None if a.quick else os.path.join(REPO, "docs"))
    return cfg, out


def run(argv: list[str]) -> int:
    try:
        cfg, out = parse(argv)
        from .look import require

        require(("flip_evaluator",))
    except UsageError as e:
        print(e.line(), file=sys.stderr)
        return 2
    except Exception as e:  # look.MissingExtra
        if hasattr(e, "line"):
            print(e.line().replace("bench look", "bench path"), file=sys.stderr)
            return 2
        raise
    return _run(cfg, out, argv)


def _median_time(fn, repeats):
    walls = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def cost(frame_for, repeats):
    """(a, b): set-up seconds and seconds per sample of every pixel, from renders at 1 and 4 spp
    (prepare included, as a user's render call has it)."""
    from ..render.renderer import prepare, render_frame

    t = {}
    for spp in (1, 4):
        scene, state, params = frame_for(spp)
        render_frame(prepare(scene, state, params))  # warm: the kernels are loaded
        t[spp] = _median_time(lambda: render_frame(prepare(scene, state, params)), repeats)
    b = max((t[4] - t[1]) / 3.0, 1e-12)
    return max(t[1] - b, 0.0), b, t


def _run(cfg, out, argv) -> int:
    import dataclasses

    from .. import Simulator
    from ..errors import PresetError
    from ..render.image import resolve_exposure
    from ..render.params import resolve
    from ..render.renderer import prepare, render_frame
    from ..scene import Scene
    from ..state import atomic_write_bytes
    from .look import flip_stats, machine, md_table, to_srgb

    if out is None:
        out = tempfile.mkdtemp(prefix="foamlab-path-")
    os.makedirs(os.path.join(out, "img"), exist_ok=True)
    t_start = time.perf_counter()
    try:
        scene = Scene.load(os.path.join(REPO, "presets", f"{cfg['preset']}.json"))
    except PresetError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    sim = Simulator(scene, seed=0)
    state = sim.advance(cfg["seconds"]) if cfg["seconds"] > 0 else sim.state
    W, H = cfg["width"], cfg["height"]
    over = {"exposure": 0.0}
    if cfg["cache"]:
        over["radiance_cache"] = True
    base = resolve(scene, state, width=W, height=H, overrides=over)
    stem = "path-cache" if cfg["cache"] else "path"

    def frame_for(spp, mode="path", seed=0):
        return scene, state, dataclasses.replace(base, samples=spp, mode=mode, seed=seed, denoise=False)

    from ..render import denoise as dn

    can_denoise = dn.available()

    print(f"{PROG}: {cfg['preset']} ({state.count} bubbles after {cfg['seconds']:g} s), {W}x{H}", flush=True)
    a_path, b_path, t_path = cost(frame_for, cfg["repeats"])
    a_paper, b_paper, t_paper = cost(lambda spp: frame_for(spp, "paper"), cfg["repeats"])
    print(f"  cost: path {a_path:.2f} s + {b_path:.2f} s per sample, paper {a_paper:.2f} s + "
          f"{b_paper:.3f} s per sample", flush=True)

    ww, wh = cfg["window"]
    win = ((W - ww) // 2, (H - wh) // 2, ww, wh)
    t0 = time.perf_counter()
    ref = render_frame(prepare(*frame_for(cfg["ref_samples"], seed=1)), window=win)
    t_ref = time.perf_counter() - t0
    stops = resolve_exposure(ref, base.exposure if base.exposure != 0.0 else "auto")
    gain = 2.0 ** stops
    ref_s = to_srgb(ref * gain, base.tonemap)
    print(f"  converged image: {cfg['ref_samples']} spp on a {ww}x{wh} window in {t_ref:.0f} s", flush=True)
    # the floor: the same number of samples with another seed, against the converged image
    floor_img = render_frame(prepare(*frame_for(cfg["ref_samples"], seed=2)), window=win)
    floor, floor_p95, _ = flip_stats(ref_s, to_srgb(floor_img * gain, base.tonemap))
    floor = float(floor)
    print(f"  floor: another {cfg['ref_samples']}-spp image (seed 2) against it: FLIP {floor:.3f}", flush=True)
    t_cache, n_probes, bias = math.nan, 0, ""
    if cfg["cache"]:  # the cache's build, and its converged image against plain path mode's
        fr = prepare(*frame_for(1))
        t_cache, n_probes = fr.cache.seconds, fr.cache.probes
        n_plain = min(cfg["ref_samples"], PLAIN_SAMPLES)
        scene_, state_, plain = frame_for(n_plain, seed=1)
        t0 = time.perf_counter()
        plain_img = render_frame(prepare(scene_, state_, dataclasses.replace(plain, radiance_cache=None)),
                                 window=win)
        t_plain = time.perf_counter() - t0
        b_flip, b_p95, _ = flip_stats(to_srgb(plain_img * gain, base.tonemap), ref_s)
        b_rms = float(np.sqrt(np.mean((plain_img - ref) ** 2)))
        lum = float(np.mean(ref) / max(float(np.mean(plain_img)), 1e-12))
        bias = (f"**Against plain path mode.** The cache's converged image against plain path mode's own "
                f"{n_plain}-sample image on the same window ({t_plain:.0f} s): FLIP {float(b_flip):.3f} "
                f"(p95 {float(b_p95):.3f}), RMS {b_rms:.4f}, mean brightness {lum:.3f} x plain path mode's (the "
                f"same exposure). That is the estimator's bias (the cache's blur of the light borders scatter, "
                f"its probes' noise, fixed for the frame) plus the plain image's own noise (at 256 samples "
                f"plain path mode scores 0.061 against its own 1,024-sample image, docs/path.md).")
        print("  " + bias, flush=True)
    t_dn = math.nan
    if can_denoise:  # the denoiser's cost on a full frame
        full_img = render_frame(prepare(*frame_for(1)))
        t_dn = _median_time(lambda: dn.denoise(full_img), cfg["repeats"])
    rows = []
    for spp in cfg["spp"]:
        img = render_frame(prepare(*frame_for(spp)), window=win)
        flip, p95, _ = flip_stats(ref_s, to_srgb(img * gain, base.tonemap))
        rms = float(np.sqrt(np.mean((img - ref) ** 2)))
        full = a_path + b_path * spp
        row = {"spp": spp, "flip": float(flip), "p95": float(p95), "rms": rms, "full_s": full,
               "dn_flip": math.nan, "dn_s": full + t_dn}
        if can_denoise:
            row["dn_flip"] = float(flip_stats(ref_s, to_srgb(dn.denoise(img) * gain, base.tonemap))[0])
        rows.append(row)
        print(f"  {spp} spp: FLIP {flip:.3f} (p95 {p95:.3f}), RMS {rms:.4f}; a full frame {full:.1f} s; "
              f"denoised FLIP {row['dn_flip']:.3f}, {row['dn_s']:.1f} s", flush=True)
    hit = next((r for r in rows if r["flip"] <= cfg["target"]), None)
    dn_hit = next((r for r in rows if r["dn_flip"] <= cfg["target"]), None)
    when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    per_px = b_path / (W * H)
    lines = [
        ("# Path mode with the radiance cache: what samples cost and buy\n" if cfg["cache"]
         else "# Path mode: what samples cost and buy\n"),
        f"Generated by `python -m foamlab {shown_command(['bench', 'path', *argv])}` on {when} in "
        f"{time.perf_counter() - t_start:.0f} s; {machine()}.\n",
        f"- scene: `presets/{cfg['preset']}.json` after {cfg['seconds']:g} simulated seconds "
        f"({state.count} bubbles), {W}x{H}, the preset's render settings, `mode: path`"
        + (f", `radiance_cache: {json.dumps(base.radiance_cache)}` (its build {t_cache:.2f} s, "
           f"{n_probes:,} probes, in the set-up `a` below)" if cfg["cache"] else "") + "\n"
        f"- cost, from full-frame renders at 1 and 4 samples per pixel (median of {cfg['repeats']} warm "
        f"runs, `prepare` included): path mode `{a_path:.2f} s + {b_path:.2f} s x samples` "
        f"({per_px * 1e6:.2f} µs per sample per pixel); paper mode `{a_paper:.2f} s + {b_paper:.3f} s x "
        f"samples` ({b_paper / (W * H) * 1e6:.3f} µs); path / paper per sample: {b_path / b_paper:.1f}\n"
        f"- converged image: path mode at {cfg['ref_samples']} samples per pixel, seed 1, on the centred "
        f"{ww}x{wh} window at ({win[0]}, {win[1]}) ({t_ref:.0f} s); the images below (seed 0) on the same "
        f"window; FLIP (LDR) after {stops:+.2f} stops (its automatic exposure) and the `{base.tonemap}` "
        "tone map; RMS of the linear difference\n",
        f"- denoised: the same images through Open Image Denoise (foamlab/render/denoise.py, the "
        f"`denoise` extra; {'a full frame ' + format(t_dn, '.2f') + ' s more' if can_denoise else 'not installed here'})\n",
        md_table(["spp", "FLIP mean", "FLIP p95", "RMS", "full frame s (a + b spp)", "denoised FLIP",
                  "denoised full frame s"],
                 [[r["spp"], r["flip"], r["p95"], r["rms"], r["full_s"], r["dn_flip"], r["dn_s"]] for r in rows]),
    ]
    paper_size = (W, H) == (800, 630)

    def against(seconds):
        if not paper_size:
            return f"(the issue's {TARGET_S:g}-s target is for 800x630)"
        return f"against the target of {TARGET_S:g} s ({'met' if seconds <= TARGET_S else 'not met'})"

    if hit is not None:
        verdict = (f"FLIP <= {cfg['target']:g} from {hit['spp']} samples per pixel: a full {W}x{H} frame in "
                   f"{hit['full_s']:.1f} s, {against(hit['full_s'])}.")
    else:
        last = rows[-1]
        # extrapolate at the rate the last two points show (FLIP is not RMS: it falls slower than
        # 1/sqrt(spp))
        slope = -0.5
        if len(rows) >= 2 and rows[-2]["flip"] > last["flip"] > 0:
            slope = math.log(last["flip"] / rows[-2]["flip"]) / math.log(last["spp"] / rows[-2]["spp"])
        verdict = (f"FLIP stays above {cfg['target']:g} up to {last['spp']} samples per pixel "
                   f"({last['flip']:.3f}, FLIP ~ spp^{slope:.2f} over the last two points)")
        if floor > cfg["target"]:  # the floor below says why no extrapolation applies
            verdict += f", {against(math.inf)}."
        else:
            need = last["spp"] * (cfg["target"] / last["flip"]) ** (1.0 / slope)
            verdict += (f"; at that rate about {need:.0f} would reach it, a full frame in about "
                        f"{a_path + b_path * need:.0f} s, {against(a_path + b_path * need)}.")
    if can_denoise:
        if dn_hit is not None:
            verdict += (f" Denoised: FLIP <= {cfg['target']:g} from {dn_hit['spp']} samples per pixel, a full frame "
                        f"in {dn_hit['dn_s']:.1f} s, {against(dn_hit['dn_s'])}.")
        else:
            best = min(rows, key=lambda r: r["dn_flip"])
            verdict += (f" Denoised: the least FLIP is {best['dn_flip']:.3f} at {best['spp']} samples per pixel "
                        f"({best['dn_s']:.1f} s a full frame); not {cfg['target']:g} within the samples tried.")
    verdict += (f" The floor: another {cfg['ref_samples']}-sample image (seed 2) scores FLIP {floor:.3f} "
                f"(p95 {float(floor_p95):.3f}) against the converged one, the least any image of this "
                "estimator can score against it; "
                + (f"FLIP <= {cfg['target']:g} is below that floor, so no number of samples reaches it "
                   "without an estimator of less variance (or a converged image of many more samples)."
                   if floor > cfg["target"] else
                   f"the target of {cfg['target']:g} lies above it, so samples can reach it."))
    lines.append(verdict + "\n")
    lines.append(CACHE_NOTE if cfg["cache"] else NOTE)
    if cfg["cache"]:
        lines.append(bias + "\n")
    chart = _chart(os.path.join(out, "img", f"{stem}-convergence.png"), rows, cfg, a_path, b_path)
    if chart:
        lines.append(f"![FLIP and full-frame time against samples per pixel](img/{stem}-convergence.png)\n")
    atomic_write_bytes(os.path.join(out, f"{stem}.md"), "\n".join(lines).encode())
    print(verdict)
    print(f"wrote {os.path.join(out, stem + '.md')}" + (f" and img/{stem}-convergence.png" if chart else ""))
    return 0


def _chart(path, rows, cfg, a, b) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception:  # the chart extra is optional
        return False
    from ..state import atomic_write_bytes

    spp = [r["spp"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    ax.loglog(spp, [r["flip"] for r in rows], "o-", label="FLIP mean against its own converged image")
    if not all(math.isnan(r["dn_flip"]) for r in rows):
        ax.loglog(spp, [r["dn_flip"] for r in rows], "^-", color="C2", label="the same, denoised")
    ax.axhline(cfg["target"], color="grey", lw=0.8, ls="--", label=f"FLIP {cfg['target']:g}")
    ax.set_xlabel("samples per pixel")
    ax.set_ylabel("FLIP")
    ax2 = ax.twinx()
    ax2.loglog(spp, [a + b * s for s in spp], "s:", color="C1", label=f"full {cfg['width']}x{cfg['height']} frame, s")
    ax2.axhline(TARGET_S, color="C1", lw=0.8, ls="--")
    ax2.set_ylabel("seconds a full frame")
    lines = ax.get_legend_handles_labels()
    l2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + l2[0], lines[1] + l2[1], fontsize=8, loc="lower left")
    ax.set_title(f"path mode{' with the radiance cache' if cfg.get('cache') else ''}, {cfg['preset']}", fontsize=10)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return True


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(run(sys.argv[1:]))
