"""``python -m foamlab``: simulate, render and benchmark from the command line.

Bad input gives a one-line message and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys

from .cliutil import Parser, UsageError, check_writable_file
from .errors import PresetError, SimulationError


def _positive(name):
    def parse(text):
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x) or x < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text}")
        return x
    return parse


def simulate(argv: list[str]) -> int:
    """``simulate PRESET --seconds S [--accuracy LEVEL] [--out FILE.npz] [--seed K]``."""
    p = Parser(prog="foamlab simulate", description="Advance a preset and store its frames.")
    p.add_argument("preset")
    p.add_argument("--seconds", type=_positive("--seconds"), required=True)
    p.add_argument("--accuracy", choices=["draft", "balanced", "accurate"])
    p.add_argument("--out", help="frames file (.npz) written at the preset's frame rate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.seed < 0:
        raise UsageError("foamlab simulate: --seed must be >= 0")
    if a.out and not a.out.endswith(".npz"):
        raise UsageError(f"foamlab simulate: --out must name a .npz file, got {a.out!r}")
    if a.out:
        check_writable_file(a.out, "--out", "foamlab simulate")

    from tqdm import tqdm

    from .scene import Scene
    from .sim.simulator import Simulator
    from .state import save_frames

    scene = Scene.load(a.preset)
    if a.accuracy:
        scene = scene.replace(accuracy=a.accuracy)
    if not a.quiet:
        print("compiling the simulation kernels (cached after the first run)...", file=sys.stderr)
    sim = Simulator(scene, seed=a.seed)
    frame = 1.0 / scene.frame_rate
    n = int(math.floor(a.seconds / frame + 1e-9))
    rest = a.seconds - n * frame
    frames = [sim.state]
    for _ in tqdm(range(n), desc="simulating", unit="frame", disable=a.quiet, file=sys.stderr):
        frames.append(sim.advance(frame))
    if rest > 1e-12:
        frames.append(sim.advance(rest))
    s = sim.stats
    print(f"{scene.name}: {len(frames) - 1} frames, t = {sim.time:.4g} s, {s['count']} bubbles, "
          f"{s['steps']} steps ({s['rejected_steps']} rejected), "
          f"{s['neighbour_rebuilds']} neighbour rebuilds, effects: {', '.join(s['effects'])}")
    if a.out:
        save_frames(a.out, frames, scene.to_json())
        print(f"wrote {a.out}")
    return 0


def bench(argv: list[str]) -> int:
    p = Parser(prog="foamlab bench", description="Benchmarks that print tables.", add_help=False)
    p.add_argument("what", choices=["sim", "versus", "render", "app", "accuracy", "soak", "look", "geometry",
                                    "path", "animate", "rheology", "dry"])
    a, rest = p.parse_known_args(argv)
    if a.what == "sim":
        from .bench import sim as mod
    elif a.what == "versus":
        from .bench import versus as mod
    elif a.what == "render":
        from .render import bench as mod
    elif a.what == "app":
        from .viewer import bench as mod
    elif a.what == "soak":
        from .bench import soak as mod
    elif a.what == "look":
        from .bench import look as mod
    elif a.what == "geometry":
        from .bench import geometry as mod
    elif a.what == "path":
        from .bench import path as mod
    elif a.what == "animate":
        from .bench import animate as mod
    elif a.what == "rheology":
        from .bench import rheology as mod
    elif a.what == "dry":
        from .bench import dry as mod
    else:
        from .bench import accuracy as mod
    return mod.run(rest)


def render(argv: list[str]) -> int:
    from .render import command

    return command.run(argv)


def animate(argv: list[str]) -> int:
    from .animation import command

    return command.run(argv)


COMMANDS = {"simulate": simulate, "render": render, "animate": animate, "bench": bench}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m foamlab {simulate,render,animate,bench} ...\n"
              "  simulate PRESET --seconds S [--accuracy LEVEL] [--out FILE.npz]\n"
              "  render PRESET [--state FILE.npz --frame K | --seconds S] --out IMAGE.png [--reference]\n"
              "  animate PRESET --seconds S --out FILE.mp4 [--fps F] [--workers N | --scheduler ADDR] [--gif]\n"
              "  bench {sim,versus,render,app,accuracy,soak,look,geometry,path,animate,rheology,dry} [--quick]")
        return 0 if argv else 2
    cmd = COMMANDS.get(argv[0])
    try:
        if cmd is None:
            raise UsageError(f"foamlab: unknown command {argv[0]!r}; choose from "
                             f"{', '.join(COMMANDS)}")
        return cmd(argv[1:])
    except (UsageError, PresetError, SimulationError) as e:
        print(e.line() if isinstance(e, UsageError) else f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
