"""``serve()``: run the lab from the command line (app.py) until Ctrl-C or SIGTERM."""

from __future__ import annotations

import sys
import threading

from ..errors import PresetError
from .console import say
from .lab import FoamLab

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def serve(preset=None, *, host: str = "127.0.0.1", port: int = 8080, **options) -> int:
    """Run the lab until Ctrl-C (or SIGTERM); the exit status: 0, or 2 for a bad preset."""
    import signal

    if host not in LOCAL_HOSTS:
        say(f"foamlab: WARNING: listening on {host}: the lab is reachable from the network; only "
            "a browser that opens the URL below (its token) may drive it. Use --host 127.0.0.1 to "
            "keep it on this computer.")
    say("foamlab: starting (the first start compiles the numba kernels, which takes a while; "
        "later starts use the cache)")
    try:
        lab = FoamLab(preset, host=host, port=port, **{"restart_for_first_client": True, **options})
    except PresetError as e:
        print(f"foamlab: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"foamlab: error: cannot serve on {host}:{port}: {e.strerror or e}", file=sys.stderr)
        return 2
    say(f"foamlab: open {lab.url} in a browser (Ctrl-C to stop)")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # Ctrl-C stops the lab even where the parent left SIGINT ignored (a shell's background job, or
    # a CI runner started with '&'): Python keeps an inherited SIG_IGN and would never see it
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    say("foamlab: stopping")
    lab.stop()
    return 0
