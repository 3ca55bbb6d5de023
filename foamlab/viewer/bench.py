"""``python -m foamlab bench app``: the browser application's figures (a benchmark, not a test).

- **updates**: bubble updates per second that reach a websocket client (the browser's side of the
  wire) at 3,000 and 30,000 bubbles. A stand-in simulator jitters the bubbles as fast as it can, so
  the figure is the viewer's and the network's limit, not the physics'; with ``--real`` the real
  simulator on ``slide-3000`` runs too.
- **render**: from pressing Render to the picture in the panel, 800x630, on ``slide-3000``.
- **contention**: the same while the simulation plays, with the core-sharing policy of
  :class:`~foamlab.viewer.sim_thread.CpuShare` on and off in turn (medians of interleaved runs), and
  how fast the simulation went meanwhile.
- **start**: ``python app.py`` until its first simulated frame, cold (an empty numba cache) and
  cached (the same cache again).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


class _Jitter:
    """A stand-in simulator: n bubbles on a lattice, moved randomly on every advance()."""

    def __init__(self, scene, state=None, n=3000):
        from ..state import FoamState

        rng = np.random.default_rng(0)
        side = int(np.ceil(n ** (1 / 3)))
        idx = np.stack(np.unravel_index(np.arange(n), (side, side, side)), 1).astype(float)
        self._rng = rng
        self._pos = idx
        self._st = FoamState(idx.copy(), np.full(n, 0.45), rng.normal(size=(n, 3)))
        self.scene = scene
        self.stats = {"steps": 0, "effects": ["stand-in"]}

    @property
    def state(self):
        return self._st.copy()

    def advance(self, seconds):
        self._st.positions = self._pos + 0.05 * self._rng.standard_normal(self._pos.shape)
        self._st.time += seconds
        self.stats["steps"] += 1

    def set_params(self, **changes):
        pass


def _count_updates(url: str, n: int, seconds: float) -> float:
    """Connect like a browser does and count the frames carrying n bubble positions per second."""
    import viser
    import websockets

    async def go():
        ws_url = url.replace("http://", "ws://")
        async with websockets.connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"],
                                      max_size=None, compression=None) as ws:
            count, t0 = 0, None
            end = time.perf_counter() + seconds + 3
            while time.perf_counter() < end:
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=1.0)
                except asyncio.TimeoutError:
                    continue
                if isinstance(msg, bytes) and len(msg) >= 12 * n:
                    if t0 is None:  # start the clock at the first full update
                        t0 = time.perf_counter()
                        end = t0 + seconds
                    else:
                        count += 1
            return count / (time.perf_counter() - t0) if t0 else 0.0

    return asyncio.run(go())


def bench_updates(n: int, seconds: float, real: bool = False, max_fps: float = 30.0) -> float:
    from .lab import FoamLab

    preset = ROOT / "presets" / ("slide-3000.json" if real else "slide.json")
    factory = None if real else (lambda scene, state: _Jitter(scene, state, n))
    lab = FoamLab(preset, port=0, simulator_factory=factory, realtime=real, max_fps=max_fps,
                  log=lambda t: None)
    try:
        lab.wait_for_frame(0, 600)
        return _count_updates(lab.url, n if not real else lab.wait_for_frame().state.count, seconds)
    finally:
        lab.stop()


def bench_render(width=800, height=630, repeats=2, playing=False) -> list[float]:
    """Seconds from pressing Render to the picture in the panel, ``repeats`` times; with
    ``playing`` the simulation runs meanwhile (in real time), as it does in the app."""
    from .lab import FoamLab

    lab = FoamLab(ROOT / "presets" / "slide-3000.json", port=0, playing=playing, log=lambda t: None)
    times = []
    try:
        lab.wait_for_frame(0, 600)
        if playing:  # past the first steps (kernels compiled), as a user would be
            lab.wait_for_frame(lab.wait_for_frame(0, 600).seq + 5, 600)
        lab.panel.render_width.value, lab.panel.render_height.value = width, height
        for _ in range(repeats):
            shown = lab.rendered
            t0 = time.perf_counter()
            lab.panel.render_button.value = True
            while lab.rendered == shown:
                if not lab.rendering and lab.rendered == shown and \
                        time.perf_counter() - t0 > 5 and lab.render_result is None:
                    raise RuntimeError(f"render failed: {lab.messages[-1:]}")
                time.sleep(0.01)
            times.append(time.perf_counter() - t0)
    finally:
        lab.stop()
    return times


def bench_contention(rounds=6, width=800, height=630) -> dict:
    """``{"on"|"off": (median render seconds, median simulated seconds per wall second)}`` with
    the simulation playing on ``slide-3000``; the two policies alternate render by render."""
    import statistics

    from .lab import FoamLab

    lab = FoamLab(ROOT / "presets" / "slide-3000.json", port=0, playing=True, log=lambda t: None)
    out = {"on": [], "off": []}
    try:
        lab.wait_for_frame(0, 600)
        lab.panel.render_width.value, lab.panel.render_height.value = width, height
        lab.wait_for_frame(lab.wait_for_frame().seq + 5, 600)
        for k in range(2 * rounds + 1):
            policy = ("on", "off")[k % 2]
            lab.cpu.enabled = policy == "on"
            time.sleep(0.3)
            shown, f0, t0 = lab.rendered, lab.wait_for_frame(), time.perf_counter()
            lab.panel.render_button.value = True
            while lab.rendered == shown:
                if time.perf_counter() - t0 > 300:
                    raise RuntimeError(f"render failed: {lab.messages[-1:]}")
                time.sleep(0.005)
            t = time.perf_counter() - t0
            if k:  # the first one warms up
                out[policy].append((t, (lab.wait_for_frame().state.time - f0.state.time) / t))
    finally:
        lab.stop()
    return {p: (statistics.median(x[0] for x in v), statistics.median(x[1] for x in v))
            for p, v in out.items()}


def bench_start(cache_dir: str, preset: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, str(ROOT / "app.py"), "--port", "0", "--preset", preset],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        for line in p.stdout:
            if "ready" in line and "after start" in line:
                return time.perf_counter() - t0
        raise RuntimeError(f"app.py ended without starting (exit status {p.wait()})")
    finally:
        p.terminate()
        p.wait(30)


def run(argv) -> int:
    ap = argparse.ArgumentParser(prog="python -m foamlab bench app", description=__doc__.split("\n")[0])
    ap.add_argument("--only", choices=("updates", "render", "contention", "start"),
                    action="append",
                    help="run only these parts (repeatable)")
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds per update count")
    ap.add_argument("--max-fps", type=float, default=30.0,
                    help="the lab's update throttle (default 30, as in the app)")
    ap.add_argument("--real", action="store_true", help="also count updates with the real simulator")
    args = ap.parse_args(argv)
    parts = args.only or ["updates", "render", "contention", "start"]
    print(f"foamlab bench app ({os.cpu_count()} cores)")
    if "updates" in parts:
        for n in (3000, 30000):
            print(f"  scene updates reaching a client, {n:>6} bubbles: "
                  f"{bench_updates(n, args.seconds, max_fps=args.max_fps):6.1f} /s (throttle {args.max_fps:g})", flush=True)
        if args.real:
            print(f"  with the real simulator, slide-3000: "
                  f"{bench_updates(3000, args.seconds, real=True):6.1f} /s", flush=True)
    if "render" in parts:
        t = bench_render()
        print(f"  Render to picture, 800x630, slide-3000: first {t[0]:.2f} s, then "
              f"{min(t[1:] or t):.2f} s", flush=True)
    if "contention" in parts:
        r = bench_contention()
        for policy, (t, speed) in r.items():
            print(f"  Render to picture while playing, slide-3000, core sharing {policy:>3}: "
                  f"{t:.2f} s (simulation meanwhile {speed:.2f}x real time)", flush=True)
    if "start" in parts:
        preset = str(ROOT / "presets" / "slide.json")
        with tempfile.TemporaryDirectory() as cache:
            cold = bench_start(cache, preset)
            cached = bench_start(cache, preset)
        print(f"  app start to first frame, slide: cold {cold:.1f} s, cached {cached:.1f} s",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
