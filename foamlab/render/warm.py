"""Compiling the shader ahead of the first picture, in this process or in one of its own.

The first render of a fresh install compiles the shader's numba kernels (about 45 s on a 2-core
machine; later starts load them from numba's on-disk cache in a second or two). numba compiles one
function at a time in a process, under one lock, so in the lab that compile would queue behind
the simulation's (about 20 s) and then share a core with the running foam. :func:`start` runs the
warm-up in a child process instead (``python -m foamlab.render.warm``, the scene as JSON on its
standard input): it compiles on the other core while this process compiles the simulation, and
writes the same cache (the child inherits ``NUMBA_CACHE_DIR``), from which :func:`warm` in this
process then loads the kernels. Where the child fails (or numba cannot cache), :func:`warm`
compiles here as before; nothing is lost but the child's time.
"""

from __future__ import annotations

import os
import subprocess
import sys

WARM_BUBBLES = 40  # bubbles of the scene's packing in the warm-up picture
WARM_SIZE = (16, 12)


def warm(scene) -> None:
    """Render a 16x12 picture of a few of ``scene``'s bubbles in the scene's render mode: this
    compiles the shader's kernels, or loads them from numba's cache."""
    from ..state import FoamState
    from . import render

    st = scene.initial_state()
    k = min(len(st.radii), WARM_BUBBLES)
    small = FoamState(st.positions[:k].copy(), st.radii[:k].copy())
    mode = (scene.render or {}).get("mode", "paper")
    render(scene, small, width=WARM_SIZE[0], height=WARM_SIZE[1], samples=1,
           params={"mode": mode, "exposure": 0.0, "denoise": False})


def compiled(scene) -> bool:
    """Whether numba's cache already holds the top kernel of ``scene``'s render mode (then
    :func:`warm` here only loads it, and no child is needed)."""
    # importing the renderer drops a stale cache first (kernel_cache.invalidate_stale)
    from ..kernel_cache import cached
    from . import path, renderer

    if (scene.render or {}).get("mode", "paper") == "path":
        return cached(path.__file__, "render_rows_path")
    return cached(renderer.__file__, "render_rows")


def start(scene) -> subprocess.Popen | None:
    """:func:`warm` for ``scene`` in a child process, unless the kernels are :func:`compiled`
    already; returns the child (wait for it before the warm-up here), or None where none was
    needed or it could not be started."""
    if compiled(scene):
        return None
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ)  # NUMBA_CACHE_DIR and the thread settings carry over
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    try:
        child = subprocess.Popen([sys.executable, "-m", "foamlab.render.warm"], stdin=subprocess.PIPE,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    except OSError:
        return None
    try:
        child.stdin.write(scene.to_json().encode())
        child.stdin.close()
    except OSError:  # it died at once: the warm-up here compiles
        child.kill()
        child.wait()
        return None
    return child


def wait(child: subprocess.Popen | None, abandon=None) -> bool:
    """Wait for a child of :func:`start` to finish (at once where ``child`` is None); with
    ``abandon`` (a ``threading.Event``) stop waiting when it is set. Returns False where it was."""
    while child is not None and child.poll() is None:
        if abandon is None:
            child.wait()
        elif abandon.wait(0.1):
            return False
    return True


def stop(child: subprocess.Popen | None) -> None:
    """End a child of :func:`start` that is still compiling (nothing where there is none)."""
    if child is not None and child.poll() is None:
        child.kill()
        child.wait()


def main() -> int:
    from ..scene import Scene

    if hasattr(os, "nice"):  # the parent's foam first, where both want the cores
        try:
            os.nice(5)
        except OSError:
            pass
    warm(Scene.from_json(sys.stdin.read()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
