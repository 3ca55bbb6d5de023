"""The lab's error estimate (the Accuracy folder's button): a short side run at the current
accuracy and at a finer one from a copy of the state, in a thread of its own (see :mod:`.estimate`)."""

from __future__ import annotations

import threading

from . import estimate


def md(text: str) -> str:
    """``text`` with markdown's emphasis characters escaped."""
    return text.replace("*", "\\*").replace("_", "\\_")


class EstimateControl:
    """One estimate at a time; ``result`` the last ErrorEstimate, ``shown`` how many reached the panel."""

    def __init__(self, lab):
        self.lab = lab
        self.result = None
        self.shown = 0
        self._running = threading.Lock()  # held while an estimate runs

    @property
    def busy(self) -> bool:
        return self._running.locked()

    def request(self, client=None, *, duration: float = 0.25, wall_budget: float = 20.0) -> bool:
        """Estimate the current accuracy's error from a short side run (see :mod:`.estimate`) in
        a worker thread; the result goes to ``result`` and the Accuracy folder. The
        running simulation is not disturbed: new simulators start from ``sim.scene`` and a copy
        of ``sim.state``."""
        sim = self.lab.simulator
        if sim is None:
            self.lab._refuse("Estimate refused", "the simulation has not started yet", client)
            return False
        if not self._running.acquire(blocking=False):
            self.lab._refuse("Estimate refused", "an error estimate is already running", client)
            return False
        try:
            scene, state = sim.scene, sim.state  # the pending changes too; state is a copy
            ref = estimate.accuracy_label(estimate.reference_accuracy(scene.accuracy))
        except Exception as e:  # noqa: BLE001
            self._running.release()
            self.lab._refuse("Estimate refused", f"{type(e).__name__}: {e}", client)
            return False
        level = estimate.accuracy_label(scene.accuracy)

        def show():
            self.lab.panel.estimate.disabled = True
            self.lab.panel.estimate_info.content = (f"Estimating: {state.count} bubbles, "
                                                f"{duration:g} s at {md(level)} and at "
                                                f"{md(ref)} ...")

        self.lab._post(show)
        threading.Thread(target=self._run, args=(scene, state, duration, wall_budget,
                                                          client), name="foamlab-estimate",
                         daemon=True).start()
        return True

    def _run(self, scene, state, duration, wall_budget, client) -> None:
        try:
            with self.lab.cpu.foreground():
                result = estimate.estimate_error(scene, state, seed=self.lab.seed, duration=duration,
                                                 wall_budget=wall_budget, cancel=self.lab._stopping)
        except Exception as e:  # noqa: BLE001 -- shown, the lab lives on
            if not self.lab._stopping.is_set():
                self.lab._refuse("Estimate failed", f"{type(e).__name__}: {e}", client)
            text = "Estimate failed."
            result = None
        else:
            self.result = result
            text = result.text()
            self.lab._log(f"error estimate: {result.level}: {result.error:.3g} mean radii vs "
                      f"{result.reference}, {result.wall_level:.2f} s / "
                      f"{result.wall_reference:.2f} s")
        finally:
            self._running.release()

        def show():
            self.lab.panel.estimate_info.content = text
            self.lab.panel.estimate.disabled = False
            if result is not None:
                self.shown += 1

        self.lab._post(show)
