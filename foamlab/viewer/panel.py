"""The control panel: every control declared once, its callback right beside it.

Callbacks only hand the user's intent to the :class:`~foamlab.viewer.lab.FoamLab` (``lab.set_param``,
``lab.load_preset``, ``lab.request_render`` ...), which validates it and refuses bad input with a
message. Callbacks ignore changes the lab's UI thread makes itself (when a preset load moves the
sliders), so nothing is applied twice.
"""

from __future__ import annotations

import math

import numpy as np

ACCURACY_LEVELS = ("draft", "balanced", "accurate")
COLOR_MODES = ("size", "speed")
RENDER_LIMITS = {"width": (16, 4096), "height": (16, 4096), "samples": (1, 1024)}
RECORD_LIMITS = {"seconds": (0.04, 60.0), "fps": (1.0, 120.0), "width": (16, 1920), "height": (16, 1080),
                 "samples": (1, 64)}


# ------------------------------------------------------------------------------ slider ranges

def _nice_ceil(x: float) -> float:
    """The smallest 1, 2 or 5 x 10^k that is >= x."""
    if x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1, 2, 5, 10):
        if m * 10**e >= x * (1 - 1e-12):
            return float(m * 10**e)
    return float(10 ** (e + 1))


def _range(value: float, fallback: float, positive: bool) -> tuple[float, float, float]:
    """(min, max, step) for a slider whose preset value is ``value``: 0 (or a small positive floor)
    to about four times the value, 200 steps; ``fallback`` sets the scale where the value is 0."""
    hi = _nice_ceil(4 * (value if value > 0 else fallback))
    step = hi / 1000
    lo = min(step, value) if positive else 0.0
    return lo, hi, step


def gravity_direction(g) -> np.ndarray:
    g = np.asarray(g, float)
    n = float(np.linalg.norm(g))
    return g / n if n > 0 else np.array([0.0, 0.0, -1.0])


def source_rate(scene) -> float:
    return float(sum(s.rate for s in scene.foam.sources))


def param_ranges(scene) -> dict[str, tuple[float, float, float, float]]:
    """``{key: (min, max, step, value)}`` for the foam sliders, scaled to suit ``scene``."""
    f = scene.foam
    g = float(np.linalg.norm(f.gravity))
    ranges = {
        "k_r": (*_range(f.k_r, 1.0, True), f.k_r),
        "k_a": (*_range(f.k_a, f.k_r / 4, False), f.k_a),
        "k_v": (*_range(f.k_v, f.k_r, False), f.k_v),
        "k_air": (*_range(f.k_air, 0.1 * f.k_r, True), f.k_air),
        "gravity": (*_range(g, 0.25 * f.k_r, False), g),
        "rupture_rate": (*_range(f.rupture_rate, 0.05, False), f.rupture_rate),
    }
    if f.sources:
        r = source_rate(scene)
        ranges["source_rate"] = (*_range(r, 10.0, False), r)
    return ranges


SLIDER_LABELS = {
    "k_r": "k_r repulsion",
    "k_a": "k_a attraction",
    "k_v": "k_v viscosity",
    "k_air": "k_air air drag",
    "gravity": "gravity |g|",
    "rupture_rate": "rupture /s",
    "source_rate": "source /s",
}
SLIDER_HINTS = {
    "k_r": "Repulsion between touching bubbles (§4.1)",
    "k_a": "Attraction between touching bubbles (§4.1)",
    "k_v": "Viscous coupling of neighbours' velocities (§4.4)",
    "k_air": "Air resistance, must stay positive (§4.3)",
    "gravity": "Strength of gravity along the preset's direction (§4.3)",
    "rupture_rate": "Probability per second that a bubble bursts (§4.5)",
    "source_rate": "New bubbles per second, over all sources (§4.5)",
}


RENDER_MODES = ("paper", "path", "path + cache")  # the last: path mode with its radiance cache
ENVIRONMENTS = ("preset", "studio", "sky", "grey")


def render_look(scene) -> dict:
    """The Render folder's look controls for ``scene``: its mode, "preset" for its environment,
    its exposure as text, whether it has interference colours, and its camera's lens as text (the
    aperture radius, "0" for a pinhole; the focus distance, "auto" for the look-at point's)."""
    r = scene.render if isinstance(scene.render, dict) else {}
    mode = r.get("mode", "paper")
    if mode == "path" and r.get("radiance_cache") not in (None, False):
        mode = "path + cache"
    ex = r.get("exposure", "auto")
    cam = r.get("camera") if isinstance(r.get("camera"), dict) else {}
    focus = cam.get("focus_distance")
    return {"mode": mode if mode in RENDER_MODES else "paper", "environment": "preset",
            "exposure": "auto" if ex == "auto" else f"{float(ex):g}",
            "interference": r.get("film_thickness") is not None,
            "aperture": f"{float(cam.get('aperture_radius', 0.0)):g}",
            "focus": "auto" if focus is None else f"{float(focus):g}"}


def _loop_label(scene) -> str:
    return f"Loop every {scene.duration:g} s" if scene.duration is not None else "Loop"


def _digits(step: float) -> int:
    return max(0, min(8, -math.floor(math.log10(step)) if step < 1 else 0))


# ------------------------------------------------------------------------------------ the panel

class Panel:
    """All GUI handles, as attributes (``panel.k_r``, ``panel.render_button`` ...)."""

    def __init__(self, lab, scene, preset_options: list[str], preset_value: str, render_defaults):
        gui = lab.server.gui
        own = lab.is_ui_thread  # True for changes the lab makes itself: callbacks skip those

        self.status = gui.add_markdown("**Starting ...**")
        self.stats = gui.add_markdown("")
        self.message = gui.add_markdown("")

        # ---------------------------------------------------------------------- simulation
        with gui.add_folder("Simulation"):
            self.play = gui.add_button("Play", icon=None)
            self.pause = gui.add_button("Pause")
            self.step = gui.add_button("Step one frame")
            self.reset = gui.add_button("Reset")
            # the preset's clip (its ``duration``) starts over when it ends, so the foam stays in view
            self.loop = gui.add_checkbox(_loop_label(scene), initial_value=scene.duration is not None,
                                         visible=scene.duration is not None,
                                         hint="Start the scene over from its first frame when the clip ends")

            @self.play.on_click
            def _(event):
                lab.play()

            @self.pause.on_click
            def _(event):
                lab.pause()

            @self.step.on_click
            def _(event):
                lab.step()

            @self.reset.on_click
            def _(event):
                lab.reset(event.client)

            self.color_by = gui.add_dropdown("Colour by", COLOR_MODES, initial_value="size")

            @self.color_by.on_update
            def _(event):
                if not own():
                    lab.set_color_mode(event.target.value)

        # ------------------------------------------------------------------------ accuracy
        with gui.add_folder("Accuracy"):
            level = scene.accuracy if isinstance(scene.accuracy, str) else scene.accuracy.level
            self.accuracy = gui.add_dropdown("Accuracy", ACCURACY_LEVELS, initial_value=level,
                                             hint="draft is fastest; accurate takes smaller steps")

            @self.accuracy.on_update
            def _(event):
                if not own():
                    lab.set_param("accuracy", event.target.value, event.client)

            self.cost = gui.add_markdown("")  # live: ms, steps, rejected and capped per frame
            self.estimate = gui.add_button(
                "Estimate error", hint="Run a short side run from the current state at this "
                "level and at a tighter one, and compare (the simulation keeps running)")
            self.estimate_info = gui.add_markdown("")

            @self.estimate.on_click
            def _(event):
                lab.estimate_error(event.client)

        # ---------------------------------------------------------------------------- foam
        self.sliders = {}
        with gui.add_folder("Foam"):
            ranges = param_ranges(scene)
            for key in ("k_r", "k_a", "k_v", "k_air", "gravity", "rupture_rate", "source_rate"):
                lo, hi, step, value = ranges.get(key, (0.0, 1.0, 0.001, 0.0))
                h = gui.add_slider(SLIDER_LABELS[key], min=lo, max=hi, step=step,
                                   initial_value=float(value), hint=SLIDER_HINTS[key],
                                   visible=key in ranges)
                self.sliders[key] = h
                setattr(self, key, h)

                def changed(event, key=key):
                    if not own():
                        lab.set_param(key, event.target.value, event.client)

                h.on_update(changed)
            # the weight of the foam against its cohesion (foamlab/rheology.py), beside gravity
            self.gravity_hint = gui.add_markdown("")

        # --------------------------------------------------------------------------- preset
        with gui.add_folder("Preset"):
            self.preset = gui.add_dropdown("Preset", preset_options, initial_value=preset_value,
                                           hint="Scenes in presets/")
            self.description = gui.add_markdown(scene.description)  # what the preset shows

            @self.preset.on_update
            def _(event):
                if not own():
                    lab.load_preset(event.target.value, event.client)

            self.export_name = gui.add_text("Export name", initial_value="my-foam")
            self.export = gui.add_button("Export preset",
                                         hint="Write parameters, objects and your camera to presets/")

            @self.export.on_click
            def _(event):
                lab.export_preset(self.export_name.value, event.client)

        # --------------------------------------------------------------------------- render
        with gui.add_folder("Render"):
            self.render_fields = {}
            for key in ("width", "height", "samples"):
                lo, hi = RENDER_LIMITS[key]
                h = gui.add_number(key.capitalize(), initial_value=int(render_defaults[key]),
                                   min=lo, max=hi, step=1)
                self.render_fields[key] = h
                setattr(self, "render_" + key, h)

                def typed(event, key=key):
                    if not own():
                        lab.check_render_field(key, event.target.value, event.client)

                h.on_update(typed)

            # the look (issue 12's modes, environments, exposure, interference), for this render only
            look = render_look(scene)
            self.render_mode = gui.add_dropdown("Mode", RENDER_MODES, initial_value=look["mode"],
                                                hint="paper: the §5 shader; path: light transport "
                                                "along the same films and borders (slower, noisier, closer to "
                                                "a photograph); path + cache: path mode's radiance cache, "
                                                "clean in a few samples but biased")
            self.render_environment = gui.add_dropdown("Environment", ENVIRONMENTS,
                                                       initial_value=look["environment"],
                                                       hint="the preset's own, the procedural studio, "
                                                       "a sky, or a plain grey")
            self.render_exposure = gui.add_text("Exposure", initial_value=look["exposure"],
                                                hint="stops (-20 to 20), or auto: from the picture's "
                                                "luminance")
            self.render_interference = gui.add_checkbox("Interference colours",
                                                        initial_value=look["interference"],
                                                        hint="thin-film colours (the preset's film "
                                                        "thickness, or 150-700 nm top to bottom)")
            self.render_aperture = gui.add_text("Aperture", initial_value=look["aperture"],
                                                hint="depth of field: the lens radius in scene units "
                                                "(0: a pinhole, all sharp); what lies off the focus "
                                                "distance blurs")
            self.render_focus = gui.add_text("Focus", initial_value=look["focus"],
                                             hint="the distance in focus along the view, or auto: the "
                                             "point the view turns about; Ctrl+click a bubble in the "
                                             "scene to focus on it")
            self.render_look = {"mode": self.render_mode, "environment": self.render_environment,
                                "exposure": self.render_exposure, "interference": self.render_interference,
                                "aperture": self.render_aperture, "focus": self.render_focus}
            for key, h in self.render_look.items():
                def look_changed(event, key=key):
                    if not own():
                        lab.check_render_look(key, event.target.value, event.client)

                h.on_update(look_changed)

            self.render_button = gui.add_button("Render", hint="Ray-trace the current frame "
                                                "from your camera")
            self.cancel_button = gui.add_button("Cancel", disabled=True)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.render_info = gui.add_markdown("")
            self.image = gui.add_image(np.zeros((4, 4, 3), np.uint8), label="render",
                                       format="png", visible=False)
            self.picture_toggle = gui.add_button("Show the live view", visible=False,
                                                 hint="Switch between the rendered picture and the 3D view")
            self.snapshot = gui.add_button("Save snapshot", disabled=True)
            self.keep_exr = gui.add_checkbox("Keep HDR (.exr)", initial_value=False,
                                             hint="Save snapshot also writes the linear image, before "
                                             "exposure and tone map, beside the PNG as OpenEXR")

            @self.render_button.on_click
            def _(event):
                lab.request_render(event.client)

            @self.picture_toggle.on_click
            def _(event):
                self.set_picture_visible(not self.picture_window.visible)

            @self.cancel_button.on_click
            def _(event):
                lab.cancel_render()

            @self.snapshot.on_click
            def _(event):
                lab.save_snapshot(event.client)

        # --------------------------------------------------------------------------- record
        with gui.add_folder("Record a clip", expand_by_default=False):
            self.record_fields = {}
            record_defaults = {"seconds": 4.0, "fps": float(scene.frame_rate),
                               "width": min(int(render_defaults["width"]), 800),
                               "height": min(int(render_defaults["height"]), 630), "samples": 1}
            for key in ("seconds", "fps", "width", "height", "samples"):
                lo, hi = RECORD_LIMITS[key]
                step = 1 if key in ("width", "height", "samples") else 0.01
                h = gui.add_number({"fps": "FPS"}.get(key, key.capitalize()),
                                   initial_value=min(max(record_defaults[key], lo), hi), min=lo, max=hi,
                                   step=step)
                self.record_fields[key] = h
            self.record_button = gui.add_button("Record", hint="Simulate a clip from the current foam and "
                                                "render every frame from your camera; the live view keeps "
                                                "running")
            self.record_cancel = gui.add_button("Cancel recording", disabled=True)
            self.record_progress = gui.add_progress_bar(0.0, visible=False)
            self.record_info = gui.add_markdown("")
            self.record_player = gui.add_html("", visible=False)
            self.record_download = gui.add_button("Download video", disabled=True)

            @self.record_button.on_click
            def _(event):
                lab.request_record(event.client)

            @self.record_cancel.on_click
            def _(event):
                lab.cancel_record()

            @self.record_download.on_click
            def _(event):
                lab.download_record(event.client)

        # ------------------------------------------------------------- the picture, large
        # A floating window over the 3D view (viser's add_panel) shows the rendered picture at up to
        # its own size, its settings and time beneath; Close (or the Render folder's toggle) goes
        # back to the live view. The Render folder keeps a thumbnail.
        self.picture_window = gui.add_panel(visible=False)
        with self.picture_window.add_tab("Rendered picture"):
            self.picture = gui.add_image(np.zeros((4, 4, 3), np.uint8), format="png")
            self.picture_info = gui.add_markdown("")
            self.picture_close = gui.add_button("Close: back to the live view")

        @self.picture_close.on_click
        def _(event):
            self.set_picture_visible(False)

    # ---------------------------------------------------------------- writes (UI thread only)
    PICTURE_MAX_WIDTH = 1280  # the floating window's widest picture, CSS pixels

    def show_picture(self, image8, caption: str) -> None:
        """The rendered picture (H, W, 3 uint8) large over the 3D view, and as the thumbnail."""
        h, w = image8.shape[:2]
        first = not self.picture_toggle.visible or self.picture.image.shape[:2] != (h, w)
        self.image.image = image8
        self.image.visible = True
        self.picture.image = image8
        self.picture_info.content = caption
        if first:  # sized to the picture (the user may move or resize it afterwards)
            shown = min(w, self.PICTURE_MAX_WIDTH)
            self.picture_window.float(x=16, y=16, width=shown + 32, height=shown * h / w + 150)
        self.set_picture_visible(True)

    def set_picture_visible(self, visible: bool) -> None:
        self.picture_window.visible = bool(visible)
        self.picture_toggle.visible = True
        self.picture_toggle.label = "Show the live view" if visible else "Show the picture"

    def hide_picture(self) -> None:
        """No picture (a cancelled render with none finished before)."""
        self.image.visible = False
        self.picture_window.visible = False
        self.picture_toggle.visible = False

    def show_look(self, scene) -> None:
        """The Render folder's look controls to a newly loaded scene's."""
        for key, value in render_look(scene).items():
            self.render_look[key].value = value

    def show_scene(self, scene) -> None:
        """Move the foam sliders, the accuracy and the loop to a newly loaded scene."""
        if self.loop.visible != (scene.duration is not None) or self.loop.label != _loop_label(scene):
            self.loop.label = _loop_label(scene)
            self.loop.visible = scene.duration is not None
            self.loop.value = scene.duration is not None
        ranges = param_ranges(scene)
        for key, h in self.sliders.items():
            if key not in ranges:
                h.visible = False
                continue
            lo, hi, step, value = ranges[key]
            h.min, h.max, h.step = min(lo, h.min), max(hi, h.max), step  # widen first, then narrow
            h.value = float(value)
            h.min, h.max = lo, hi
            h.precision = _digits(step)
            h.visible = True
        level = scene.accuracy if isinstance(scene.accuracy, str) else scene.accuracy.level
        self.accuracy.value = level
        self.description.content = scene.description
