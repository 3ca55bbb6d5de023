"""``python -m foamlab bench render [--quick] [--seconds S] [--repeat R] [--presets A,B]``.

Renders 800x630 frames of ``presets/slide.json`` (700 bubbles) and ``presets/slide-3000.json`` at 1
and 4 samples per pixel (``--spp``) in paper mode (``--modes paper,path`` adds path mode) and
prints a table: seconds a frame (best of ``--repeat``, after one
warm-up that loads or compiles the numba kernels), rays per second, the grid's size and the
process's peak resident memory. The foam is the preset's after ``--seconds`` of simulation
(default 2; ``--quick``: the initial foam, one repeat).
"""

from __future__ import annotations

import datetime
import os
import platform
import resource
import sys
import time

from ..cliutil import Parser, UsageError

PROG = "foamlab bench render"


def _presets_dir() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "presets"))


def _peak_rss_mib() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return r / 1024.0


def run(argv: list[str]) -> int:
    p = Parser(prog=PROG, description="Benchmark the §5 renderer.")
    p.add_argument("--quick", action="store_true", help="initial foam, one repeat")
    p.add_argument("--seconds", type=float, default=None, help="simulated seconds before rendering")
    p.add_argument("--repeat", type=int, default=None)
    p.add_argument("--presets", default="slide,slide-3000")
    p.add_argument("--width", type=int, default=800)
    p.add_argument("--height", type=int, default=630)
    p.add_argument("--spp", default="1,4", help="comma-separated samples per pixel")
    p.add_argument("--modes", default="paper", help="comma-separated render modes: paper, path")
    try:
        a = p.parse_args(argv)
        spps = [int(s) for s in a.spp.split(",")]
        modes = [m.strip() for m in a.modes.split(",")]
        if any(m not in ("paper", "path") for m in modes):
            raise UsageError(f"--modes: each must be paper or path, got {a.modes!r}")
        if any(s < 1 for s in spps) or a.width < 1 or a.height < 1:
            raise UsageError("--spp, --width and --height must be positive integers")
    except (UsageError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    seconds = a.seconds if a.seconds is not None else (0.0 if a.quick else 2.0)
    repeat = a.repeat if a.repeat is not None else (1 if a.quick else 3)

    import numba

    from ..errors import PresetError
    from ..scene import Scene
    from . import renderer
    from .params import resolve

    rows = []
    for name in a.presets.split(","):
        path = os.path.join(_presets_dir(), f"{name}.json")
        try:
            scene = Scene.load(path)
        except PresetError as e:
            print(f"{PROG}: error: {e}", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        if seconds > 0:
            import foamlab

            sim = foamlab.Simulator(scene)
            sim.advance(seconds)
            state = sim.state
        else:
            state = scene.initial_state()
        t_sim = time.perf_counter() - t0
        for mode, spp in [(m, s) for m in modes for s in spps]:
            params = resolve(scene, state, width=a.width, height=a.height, samples=spp,
                             overrides={"mode": mode})
            t0 = time.perf_counter()
            frame = renderer.prepare(scene, state, params)
            t_prep = time.perf_counter() - t0
            renderer.render_frame(frame)  # warm-up: numba cache load / compile
            best = float("inf")
            best_cpu = float("inf")
            for _ in range(repeat):
                c0 = time.process_time()
                t0 = time.perf_counter()
                renderer.render_frame(frame)
                best = min(best, time.perf_counter() - t0)
                best_cpu = min(best_cpu, time.process_time() - c0)
            rays = a.width * a.height * spp
            rows.append((f"{name} ({mode})" if modes != ["paper"] else name, state.count, spp, t_prep, best, best_cpu, rays / best,
                         frame.grid.nbytes / 2**20, _peak_rss_mib(), t_sim))

    when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    cpu = platform.processor() or platform.machine()
    print(f"# foamlab bench render, {when}, {os.cpu_count()} CPUs ({cpu}), numba "
          f"{numba.__version__} with {numba.get_num_threads()} threads, {a.width}x{a.height}, "
          f"foam after {seconds:g} s simulated, best of {repeat}")
    head = ("preset", "bubbles", "spp", "prepare s", "render s", "cpu s", "Mrays/s", "grid MiB",
            "peak RSS MiB")
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join(" --- " for _ in head) + "|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.3f} | {r[6] / 1e6:.2f} | "
              f"{r[7]:.2f} | {r[8]:.0f} |")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(run(sys.argv[1:]))
