"""Errors foamlab raises on purpose, each with a message a user can act on."""


class PresetError(ValueError):
    """A preset (or any scene/parameter input) is invalid.

    ``path`` is the field path, e.g. ``foam.k_air`` or ``objects[2].radius``; the message always
    starts with it and says what is allowed.
    """

    def __init__(self, path: str, message: str):
        self.path = path
        self.reason = message
        super().__init__(f"{path}: {message}" if path else message)


class SimulationError(RuntimeError):
    """The integrator could not make progress (e.g. every retry produced non-finite values).

    The simulator keeps its last good state when it raises this.
    """
