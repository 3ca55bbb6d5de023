"""foamlab: simulation (§4) and rendering (§5) of liquid foams after Kück, Vogelgsang, Greiner (2002).

Data flow: ``Scene`` (a preset) -> ``Simulator`` -> ``FoamState`` -> ``foamlab.render`` -> image.
"""

from .errors import PresetError, SimulationError
from .kernel_cache import invalidate_stale

invalidate_stale()  # numba's cache misses edits in other files than a kernel's own (kernel_cache.py)

from .scene import Scene
from .state import FoamState

__version__ = "0.1.0"


def __getattr__(name):  # the simulator pulls in numba: import it only when asked for
    if name == "Simulator":
        from .sim.simulator import Simulator

        return Simulator
    raise AttributeError(name)


__all__ = ["Scene", "FoamState", "Simulator", "PresetError", "SimulationError"]
