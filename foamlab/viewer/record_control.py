"""Record a clip from the lab (its Record folder): checks the values, starts the recorder beside the
live view, shows progress, plays the finished MP4 in the panel and offers it as a download."""

from __future__ import annotations

import datetime
import os
from pathlib import Path

from .panel import RECORD_LIMITS
from .presets import sanitize_preset_name
from .recorder import Recorder


class RecordControl:
    """The lab's recording: ``lab`` gives the panel, the camera, notifications and the UI thread."""

    def __init__(self, lab):
        self.lab = lab
        self.result = None  # the last finished clip (foamlab.animation.clip.Clip)
        self.recorder = Recorder(on_progress=self._progress, on_done=self._done, on_error=self._error,
                                 on_cancelled=self._cancelled)

    def stop(self) -> None:
        self.recorder.stop()

    def request(self, client=None, **values) -> bool:
        """Record a clip (the panel's Record folder, or ``values``: seconds, fps, width, height,
        samples) from the running simulation's scene and state and ``client``'s camera, beside the
        live view (foamlab/viewer/recorder.py). Each value is checked; a refusal is a notification."""
        sim = self.lab.simulator
        if sim is None:
            self.lab._refuse("Record refused", "the simulation has not started yet", client)
            return False
        got = {}
        for key, (lo, hi) in RECORD_LIMITS.items():
            v = values.get(key, self.lab.panel.record_fields[key].value)
            whole = key in ("width", "height", "samples")
            try:
                x = float(v)
                ok = lo <= x <= hi and (not whole or x == int(x))
            except (TypeError, ValueError, OverflowError):
                ok = False
            if not ok:
                self.lab._refuse("Record refused", f"record {key}: must be {'a whole number' if whole else 'a number'} "
                             f"from {lo:g} to {hi:g}, got {v!r}", client)
                return False
            got[key] = int(x) if whole else x
        scene, state = sim.scene, sim.state  # the pending changes too; state is a copy
        camera = self.lab._camera_for(client, got["width"], got["height"])
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        name = sanitize_preset_name(scene.name) or "foam"
        self.lab.snapshots_dir.mkdir(parents=True, exist_ok=True)
        video = self.lab.snapshots_dir / f"{name}-{stamp}.mp4"
        k = 2
        while video.exists():
            video = self.lab.snapshots_dir / f"{name}-{stamp}-{k}.mp4"
            k += 1
        folder = video.with_name(video.stem + "_frames")
        if not self.recorder.start(scene, state, seed=self.lab.seed, seconds=got["seconds"], fps=got["fps"],
                                    width=got["width"], height=got["height"], samples=got["samples"],
                                    camera=camera, folder=str(folder), video=str(video)):
            self.lab._refuse("Record refused", "a clip is already being recorded; Cancel it first", client)
            return False
        from ..animation.frames import frame_count

        n = frame_count(got["seconds"], got["fps"])

        def show():
            p = self.lab.panel
            p.record_button.disabled = True
            p.record_cancel.disabled = False
            p.record_progress.value = 0.0
            p.record_progress.visible = True
            p.record_info.content = (f"Recording {n} frames ({got['seconds']:g} s at {got['fps']:g} fps, "
                                     f"{got['width']}x{got['height']}, {got['samples']} spp) from t = "
                                     f"{state.time:.2f} s ...")

        self.lab._post(show)
        return True

    def cancel(self) -> None:
        self.recorder.cancel()

    @property
    def busy(self) -> bool:
        return self.recorder.busy

    def download(self, client=None) -> bool:
        """Send the last clip to ``client``'s browser as a download."""
        clip = self.result
        if clip is None or client is None:
            self.lab._refuse("Nothing to download", "record a clip first", client)
            return False
        try:
            data = Path(clip.video).read_bytes()
        except OSError as e:
            self.lab._refuse("Download failed", f"{clip.video}: {e}", client)
            return False
        client.send_file_download(Path(clip.video).name, data)
        return True

    def _progress(self, simulated: int, rendered: int, total: int) -> None:  # record thread
        def show():
            self.lab.panel.record_progress.value = 100.0 * rendered / max(total, 1)
            self.lab.panel.record_info.content = (f"Recording: {simulated}/{total} frames simulated, "
                                              f"{rendered} rendered on {self.recorder.farm_kind} ...")

        self.lab._post(show)

    def _finished(self, text: str) -> None:
        def show():
            p = self.lab.panel
            p.record_button.disabled = False
            p.record_cancel.disabled = True
            p.record_progress.visible = False
            p.record_info.content = text

        self.lab._post(show)

    def _done(self, clip) -> None:  # record thread
        import base64

        self.result = clip
        self.lab._log(f"recorded {clip.video}: {clip.frames} frames in {clip.seconds:.1f} s")
        size = os.path.getsize(clip.video)
        player = ""
        if size <= 8 * 2**20:  # small enough to play from the page itself
            data = base64.b64encode(Path(clip.video).read_bytes()).decode("ascii")
            player = (f'<video controls loop autoplay muted playsinline style="width:100%" '
                      f'src="data:video/mp4;base64,{data}"></video>')
        self._finished(f"Recorded {clip.frames} frames in {clip.seconds:.1f} s: "
                              f"`{clip.video}` ({size / 2**20:.1f} MiB)")

        def show():
            p = self.lab.panel
            p.record_player.content = player
            p.record_player.visible = bool(player)
            p.record_download.disabled = False

        self.lab._post(show)
        self.lab._tell("Clip recorded", clip.video)

    def _error(self, exc) -> None:  # record thread
        self._finished("Recording failed.")
        if not self.lab._stopping.is_set():
            self.lab._refuse("Recording failed", f"{type(exc).__name__}: {exc}")

    def _cancelled(self, rendered: int, total: int) -> None:  # record thread
        self._finished(f"Recording cancelled ({rendered} of {total} frames were rendered; they are "
                              "kept in snapshots/).")
