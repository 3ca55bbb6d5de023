"""FoamLab: wires a scene -> simulator -> foam state -> viser (and -> renderer) together.

Three threads, each with one job:

- the **simulation thread** (:mod:`.sim_thread`) steps the foam and leaves each frame in a slot;
- the **UI thread** (here) is the only writer of viser handles after start-up: it streams the newest
  frame (throttled to ``max_fps``), the statistics, render progress and results, and runs the GUI
  changes other threads post to it with :meth:`FoamLab._post`;
- the **render worker** (:mod:`.render_worker`) ray-traces a copy of a frame;
- an **error estimate** thread (:mod:`.estimate`, one at a time, on request) runs two short side
  simulations from a copy of the state.

Renders and error estimates are *foreground* jobs: while one runs, the simulation thread steps with
one numba thread (see :class:`~.sim_thread.CpuShare`), so parallel kernels never fight for the cores.

GUI callbacks (viser's thread pool) validate input and talk to the simulator; whatever they need to
show goes through ``_post``. No physics here.

Where the rest lives: the GUI declared with its callbacks (:mod:`.panel`), the 3D view
(:mod:`.scene_view`), cameras (:mod:`.cameras`), pictures and snapshots (:mod:`.pictures`), preset
names and files (:mod:`.presets`), recording clips (:mod:`.record_control`), the error estimate
(:mod:`.estimate_control`), the Origin/Host/token
guard (:mod:`.guard`), console lines
(:mod:`.console`) and the command-line server (:mod:`.serve`).
"""

from __future__ import annotations

import collections
import sys
import threading
import time
from pathlib import Path

import numpy as np
import viser
from msgspec.structs import replace

from ..errors import PresetError
from ..scene import Scene
from .cameras import DEFAULT_RENDER, camera_entry, client_camera, render_camera, scene_up
from .console import say
from .guard import Guard, guarding
from .panel import ENVIRONMENTS, RENDER_LIMITS, RENDER_MODES, Panel, gravity_direction, render_look
from .pictures import exposure_of, picture8, write_snapshot
from .presets import sanitize_preset_name, write_new
from .estimate_control import EstimateControl, md
from .record_control import RecordControl
from .render_worker import RenderCancelled, RenderJob, RenderWorker
from .scene_view import SceneView
from .sim_thread import CpuShare, SimThread



def default_simulator(scene, state, seed=0):
    from ..sim.simulator import Simulator

    return Simulator(scene, seed=seed, state=state)


def default_render(*args, **kwargs):
    """``foamlab.render.render`` at exposure 0: the lab keeps the linear image before exposure (a
    snapshot can save it as .exr) and applies the preset's exposure itself (:func:`_exposure`)."""
    from .. import render

    kwargs["params"] = {**(kwargs.get("params") or {}), "exposure": 0.0}
    return render.render(*args, **kwargs)


class FoamLab:
    """The foam lab in the browser. ``FoamLab(preset, port=0)`` serves at once; ``.stop()`` ends it.

    GUI handles are ``lab.panel.<name>`` (``k_r``, ``render_button``, ``preset`` ...). Every user
    action is also a method (``set_param``, ``load_preset``, ``request_render``, ``export_preset``,
    ``save_snapshot``) returning whether it was accepted; refusals go to ``lab.messages`` and to the
    browser that asked. ``render_fn`` (default :func:`default_render`) returns the linear image
    before exposure; the lab applies the scene's ``render.exposure`` (or the automatic one) to show
    and save it. ``shader_process``: where numba's cache lacks foamlab's shader, compile it in a
    process of its own beside the simulation's compile (foamlab/render/warm.py); False compiles it
    in this process once the foam runs (the tests' labs, which start and stop by the dozen).
    """

    def __init__(self, preset=None, *, host: str = "127.0.0.1", port: int = 8080,
                 presets_dir=None, snapshots_dir=None, seed: int = 0, playing: bool = True,
                 realtime: bool = True, sphere_detail: int = 1, max_fps: float = 30.0,
                 simulator_factory=None, render_fn=None, verbose: bool = False, log=None,
                 restart_for_first_client: bool = False, allow_origins=(), shader_process: bool = True):
        self._t_start = time.perf_counter()
        # serve(): the simulation starts (and compiles) at once, and starts over from t = 0 when the
        # first browser connects, so that the first thing a user sees is the scene's beginning
        self._restart_for_first_client = restart_for_first_client
        self.ready_seconds = None  # start to the first simulated frame (kernels compiled)
        root = Path(__file__).resolve().parents[2]
        self.presets_dir = Path(presets_dir) if presets_dir else root / "presets"
        self.snapshots_dir = Path(snapshots_dir) if snapshots_dir else Path.cwd() / "snapshots"
        self._log = log or (lambda text: say(f"foamlab: {text}"))
        preset = Path(preset) if preset else self.presets_dir / "slide.json"
        scene = Scene.load(preset)  # PresetError: the caller says what is wrong
        self.preset_path = preset.resolve()
        self._base_scene = scene  # the scene with the current live parameters
        self.seed = seed
        self.max_fps = max_fps
        self._make_sim = simulator_factory or (lambda sc, st: default_simulator(sc, st, seed))
        self.messages: list[tuple[str, str]] = []  # (title, body) of every notice, for tests too
        self.render_result = None
        self.estimates = EstimateControl(self)
        self.rendered = 0  # pictures shown in the panel
        self.previews = 0  # a progressive render's pictures before the last
        self._shown = None  # (picture, caption) of the last finished render, UI thread
        self.frames_sent = 0
        self.loops = 0  # clips started over at the scene's duration
        self._loop_generation = 0  # frames of older generations than this do not loop again
        self._posted: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._frame = None  # newest Frame from the simulation thread
        self._frame_event = threading.Condition()
        self._progress = None
        self._lock = threading.RLock()  # user actions that change the scene, one at a time
        self._ui_thread = None

        # only the lab's own page may drive it (Origin, Host and, off loopback, a token: guard.py)
        self.guard = Guard.for_host(host, allow_origins)
        with guarding(self.guard):
            self.server = viser.ViserServer(host=host, port=port, label="foamlab", verbose=verbose)
        self.host, self.port = host, self.server.get_port()
        self.panel = Panel(self, scene, self._preset_options(), self._preset_label(),
                           self._render_defaults(scene))
        self._look_good = dict(render_look(scene))  # the look controls' last good values
        self.view = SceneView(self.server, sphere_detail)
        self.view.show_objects(scene)
        self.view.set_camera(scene, clients=False)
        self.server.on_client_connect(self._client_connected)

        @self.server.scene.on_click(modifier="cmd/ctrl")  # Ctrl+click: focus there (plain drags orbit)
        def _focus_click(event) -> None:
            self.focus_at(event.ray_origin, event.ray_direction, event.client)

        self._ui_thread = threading.Thread(target=self._ui_loop, name="foamlab-ui", daemon=True)
        self._ui_thread.start()
        self.cpu = CpuShare()  # renders and error estimates first, the simulation steps aside
        self._render = RenderWorker(render_fn or self._own_render, on_progress=self._render_progress,
                                    on_done=self._render_done, on_error=self._render_error,
                                    on_cancelled=self._render_cancelled, cpu=self.cpu,
                                    on_preview=self._render_preview)
        self.records = RecordControl(self)
        # the shader is loaded from numba's cache in the background once the simulation runs, so
        # that the first Render answers at once; only for foamlab's own renderer (a render_fn of the
        # caller's is theirs)
        self.shader_ready_seconds = None
        self._shader_thread = self._shader_child = None
        if render_fn is None:
            self._shader_thread = threading.Thread(target=self._warm_shader, args=(scene,),
                                                   name="foamlab-shader", daemon=True)
            # a fresh install compiles it first, in a process of its own beside the simulation's
            # compile here (numba compiles one function at a time in a process): warm.py
            if shader_process:
                from ..render import warm

                self._shader_child = warm.start(scene)
        self.sim = SimThread(self._make_sim, scene, on_frame=self._new_frame,
                             on_fault=self._sim_fault, on_status=self._sim_status, playing=playing,
                             realtime=realtime, cpu=self.cpu)

    # ------------------------------------------------------------------------------ basics
    @property
    def url(self) -> str:
        """The address to open: with the token off loopback (guard.py)."""
        base = f"http://{self.host}:{self.port}"
        return base + (f"/?token={self.guard.token}" if self.guard.token else "")

    @property
    def scene(self) -> Scene:
        """The running scene with its current parameters."""
        return self._base_scene

    @property
    def simulator(self):
        return self.sim.sim

    def is_ui_thread(self) -> bool:
        return threading.current_thread() is self._ui_thread

    def stop(self) -> None:
        """Stop the simulation, the render worker, the UI thread and the server."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self._wake.set()
        self.sim.stop()
        self._render.stop()
        self.records.stop()
        if self._shader_child is not None:
            from ..render import warm

            warm.stop(self._shader_child)
        if self._shader_thread is not None and self._shader_thread.is_alive():
            self._shader_thread.join(60)  # a compile in progress cannot be interrupted
        if self._ui_thread is not None:
            self._ui_thread.join(5)
        self.server.stop()

    def wait_for_frame(self, after_seq: int = 0, timeout: float = 60.0):
        """Block until a frame newer than ``after_seq`` exists; return it (None on timeout)."""
        deadline = time.monotonic() + timeout
        with self._frame_event:
            while self._frame is None or self._frame.seq <= after_seq:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._frame_event.wait(left)
            return self._frame

    def sync(self, timeout: float = 10.0) -> bool:
        """Wait until the UI thread has run everything posted before this call."""
        done = threading.Event()
        self._post(done.set)
        return done.wait(timeout)

    # ------------------------------------------------------------------------ user actions
    def play(self) -> None:
        self.sim.play()

    def pause(self) -> None:
        self.sim.pause()

    def step(self) -> None:
        self.sim.step()

    def reset(self, client=None) -> bool:
        """Restart the scene's initial bubbles with the current parameters."""
        with self._lock:
            return self._restart(self._base_scene, client, what="reset")

    def set_param(self, key: str, value, client=None) -> bool:
        """Apply a slider or the accuracy to the running simulation; refuse bad values."""
        field = {"accuracy": "accuracy", "source_rate": "foam.sources[].rate"}.get(key, "foam." + key)
        with self._lock:
            try:
                if key == "gravity":
                    value = float(value)
                    if not np.isfinite(value) or value < 0:
                        raise PresetError(field, f"the strength must be a finite number >= 0, "
                                          f"got {value}")
                    # along the preset's direction (-z when the preset has none)
                    g = value * gravity_direction(self._base_scene.foam.gravity)
                    value = tuple(float(x) for x in g)
                elif key != "accuracy":
                    value = float(value)
                self.sim.set_params(**{key: value})
                self._base_scene = _with_param(self._base_scene, key, value)
            except (PresetError, ValueError, TypeError, RuntimeError) as e:
                self._refuse(f"{key} refused", str(e) if isinstance(e, PresetError)
                             else f"{field}: {e}", client)
                self._post(lambda: self.panel.show_scene(self._base_scene))
                return False
        return True

    def set_color_mode(self, mode: str) -> None:
        self.view.set_color_mode(mode)
        self._wake.set()

    def load_preset(self, name: str, client=None) -> bool:
        """Load ``presets/<name>.json`` and restart with it; a bad preset is refused, the running
        scene stays."""
        with self._lock:
            path = self._preset_path_for(name)
            try:
                if path is None:
                    raise PresetError("preset", f"no preset named {name!r} in {self.presets_dir}")
                scene = Scene.load(path)
            except PresetError as e:
                self._refuse("Preset refused", f"{name}: {e}", client)
                self._post(lambda: setattr(self.panel.preset, "value", self._preset_label()))
                return False
            if not self._restart(scene, client, what=f"preset {name}"):
                self._post(lambda: setattr(self.panel.preset, "value", self._preset_label()))
                return False
            self.preset_path = path.resolve()
            self._post(lambda: self._show_loaded(scene))
            self._log(f"loaded {path}")
            return True

    def check_render_field(self, key: str, value, client=None) -> bool:
        """Width, height and samples must be whole numbers in range; a bad value is refused and
        the field goes back to its last good value."""
        lo, hi = RENDER_LIMITS[key]
        try:
            ok = float(value) == int(value) and lo <= int(value) <= hi
        except (TypeError, ValueError, OverflowError):
            ok = False
        if ok:
            self._render_good[key] = int(value)
            return True
        self._refuse(f"Render {key} refused",
                     f"render {key}: must be a whole number from {lo} to {hi}, got {value!r}", client)
        good = self._render_good[key]
        self._post(lambda: setattr(self.panel.render_fields[key], "value", good))
        return False

    DEFAULT_FILMS = {"top_nm": 150.0, "bottom_nm": 700.0, "jitter": 0.3}  # interference on, no preset's

    def render_overrides(self, look: dict | None = None) -> dict:
        """The render keys the Render folder's look controls set (mode, environment, exposure,
        interference), validated with the preset's rules: PresetError naming ``render.<key>``."""
        from ..render_schema import validate_render

        p = self.panel
        look = look or {k: h.value for k, h in p.render_look.items()}
        base = self._base_scene.render if isinstance(self._base_scene.render, dict) else {}
        mode = look["mode"]
        if mode not in RENDER_MODES:
            raise PresetError("render.mode", f"must be one of {', '.join(RENDER_MODES)}, got {mode!r}")
        out = {"mode": "path" if mode == "path + cache" else mode,  # + cache: foamlab/render/cache.py
               "radiance_cache": (base.get("radiance_cache") or True) if mode == "path + cache" else None}
        env = look["environment"]
        if env != "preset":
            if env not in ENVIRONMENTS:
                raise PresetError("render.environment", f"must be one of {', '.join(ENVIRONMENTS)}, got {env!r}")
            up = (base.get("environment") or {}).get("up") or scene_up(self._base_scene)
            # (without a lights key the schema's default follows the kind: none under the studio)
            out["environment"] = ({"kind": "constant", "color": [0.5, 0.5, 0.5]} if env == "grey"
                                  else {"kind": env, "up": list(up)})
        text = str(look["exposure"]).strip()
        try:
            out["exposure"] = "auto" if text.lower() == "auto" else float(text)
        except ValueError:
            raise PresetError("render.exposure", f"in stops: a number from -20 to 20, or auto; got {text!r}") from None
        out["film_thickness"] = ((base.get("film_thickness") or self.DEFAULT_FILMS) if look["interference"]
                                 else None)
        merged = {**base, **out}
        validate_render(merged)  # PresetError: the field and what is allowed
        return merged

    def render_lens(self, look: dict | None = None) -> dict:
        """The camera's lens from the Render folder's Aperture and Focus (foamlab/render/camera.py):
        ``{}`` for a pinhole, else ``aperture_radius`` and, unless Focus is auto, ``focus_distance``;
        validated with the preset's rules (PresetError naming ``render.camera.<key>``)."""
        from ..render_schema import _camera

        look = look or {k: h.value for k, h in self.panel.render_look.items()}
        out = {}
        for key, field, auto in (("aperture", "aperture_radius", "0"), ("focus", "focus_distance", "auto")):
            text = str(look[key]).strip()
            if text.lower() == auto:
                continue
            try:
                out[field] = float(text)
            except ValueError:
                out[field] = text  # the schema names the field and what it allows
        out = _camera(out, "render.camera")
        out.pop("fov", None)
        return out if out.get("aperture_radius", 0.0) > 0 else {}

    def _with_lens(self, cam: dict) -> dict:
        """``cam`` with the Render folder's lens (a pinhole: without lens keys)."""
        out = {k: v for k, v in cam.items() if k not in ("aperture_radius", "focus_distance")}
        out.update(self.render_lens())
        return out

    def focus_at(self, origin, direction, client=None) -> float | None:
        """Ctrl+click in the scene: Focus becomes the distance along ``client``'s view to the first
        surface the click's ray meets in the newest frame (a film, a Plateau border or an object,
        as the renderer's walk finds them: foamlab/render/renderer.py ``shading_points``), looking
        through glass panes (a container's wall: its pane if nothing is behind it). Returns it, or
        None (a notification says why) when the ray meets nothing in front of the camera."""
        from ..render import shading_points

        frame = self._frame
        if frame is None:
            self._refuse("Focus not set", "the simulation has not produced a frame yet", client)
            return None
        try:
            points = shading_points(self._base_scene, frame.state, origin, direction, max_points=8)
        except PresetError as e:
            self._refuse("Focus not set", str(e), client)
            return None
        seen = [p for p in points if p.kind != "background" and p.t > 0]
        hit = next((p for p in seen if p.rule != 6), seen[0] if seen else None)  # 6: a glass pane
        cam = client_camera(client, self._base_scene)
        view = np.subtract(cam["look_at"], cam["position"])
        view = view / np.linalg.norm(view)
        f = float(np.dot(np.subtract(hit.position, cam["position"]), view)) if hit is not None else 0.0
        if not f > 0:
            self._refuse("Focus not set", "the click met no bubble or object in front of the camera",
                         client)
            return None
        text = f"{f:.4g}"
        self._look_good["focus"] = text

        def show():
            self.panel.render_focus.value = text

        self._post(show)
        self._tell("Focus", f"{text} along the view, at the {hit.kind.replace('_', ' ')} the click met "
                   "(Aperture sets how much the rest blurs)", client)
        return f

    def check_render_look(self, key: str, value, client=None) -> bool:
        """A look control changed: refuse a bad value (a notification) and put the control back."""
        look = {k: h.value for k, h in self.panel.render_look.items()}
        look[key] = value
        try:
            self.render_overrides(look)
            self.render_lens(look)
        except PresetError as e:
            self._refuse(f"Render {key} refused", str(e), client)
            good = self._look_good[key]
            self._post(lambda: setattr(self.panel.render_look[key], "value", good))
            return False
        self._look_good[key] = value
        return True

    def request_render(self, client=None) -> bool:
        """Render a copy of the newest frame from ``client``'s camera in the worker thread."""
        frame = self._frame
        if frame is None:
            self._refuse("Render refused", "the simulation has not produced a frame yet", client)
            return False
        size = {}
        for key in ("width", "height", "samples"):
            h = self.panel.render_fields[key]
            if not self.check_render_field(key, h.value, client):
                return False
            size[key] = int(h.value)
        try:
            render = self.render_overrides()
            camera = self._with_lens(self._camera_for(client, size["width"], size["height"]))
        except PresetError as e:
            self._refuse("Render refused", str(e), client)
            return False
        job = RenderJob(self._base_scene.replace(render=render), frame.state, camera, size["width"],
                        size["height"], size["samples"], client_id=getattr(client, "client_id", None))
        if not self._render.submit(job):
            self._refuse("Render refused", "a render is already running; Cancel it first", client)
            return False

        def show():
            p = self.panel
            p.render_button.disabled = True
            p.cancel_button.disabled = False
            p.progress.value = 0.0
            p.progress.visible = True
            first = ("" if self.rendered or self.shader_ready_seconds is not None else
                     " (the shader is still being prepared: up to a minute on a fresh install, "
                     "cached after that)")
            p.render_info.content = (f"Rendering {size['width']}x{size['height']}, "
                                     f"{size['samples']} samples ...{first}")

        self._post(show)
        return True

    def cancel_render(self) -> None:
        self._render.cancel()

    # ------------------------------------------------------------------------------ record
    # ---------------------------------------------------------------- recording (record_control.py)
    def request_record(self, client=None, **values) -> bool:
        """Record a clip from the running foam and ``client``'s camera (RecordControl.request)."""
        return self.records.request(client, **values)

    def cancel_record(self) -> None:
        self.records.cancel()

    @property
    def recording(self) -> bool:
        return self.records.busy

    @property
    def record_result(self):
        """The last finished clip (foamlab.animation.clip.Clip), or None."""
        return self.records.result

    def download_record(self, client=None) -> bool:
        return self.records.download(client)

    @property
    def rendering(self) -> bool:
        return self._render.busy

    # ------------------------------------------------------------ error estimate (estimate_control.py)
    @property
    def estimating(self) -> bool:
        return self.estimates.busy

    def estimate_error(self, client=None, *, duration: float = 0.25, wall_budget: float = 20.0) -> bool:
        """Estimate the current accuracy's error from a short side run (EstimateControl.request);
        the result goes to ``lab.error_estimate`` and the Accuracy folder."""
        return self.estimates.request(client, duration=duration, wall_budget=wall_budget)

    @property
    def error_estimate(self):
        """The last ErrorEstimate, or None."""
        return self.estimates.result

    @property
    def estimates_shown(self) -> int:
        return self.estimates.shown

    def save_snapshot(self, client=None, exr: bool | None = None) -> Path | None:
        """Write the last render as a PNG with its parameters to ``snapshots/``; with ``exr`` (None:
        the panel's "Keep HDR (.exr)" box) also its linear image, before exposure and tone map, as
        OpenEXR beside it (same name, ``.exr``). The metadata's ``exposure`` is the stops used."""
        if exr is None:
            exr = bool(self.panel.keep_exr.value)
        result = self.render_result
        if result is None:
            self._refuse("Nothing to save", "press Render first; Save snapshot writes the last "
                         "rendered picture", client)
            return None
        try:
            path = write_snapshot(result, self.snapshots_dir, exr)
        except Exception as e:  # noqa: BLE001 -- a full disk must not end the lab
            self._refuse("Snapshot failed", str(e), client)
            return None
        self._tell("Snapshot saved", str(path) + (f" and {path.with_suffix('.exr').name}" if exr else ""),
                   client)
        return path

    def export_preset(self, name: str, client=None) -> Path | None:
        """Write the current parameters, objects and camera as ``presets/<name>.json`` (sanitised
        name, never outside ``presets/``, never over an existing file, atomic)."""
        stem = sanitize_preset_name(name)
        if not stem:
            self._refuse("Export refused", f"export name: use letters, digits, '-' or '_'; "
                         f"got {name!r}", client)
            return None
        path = (self.presets_dir / f"{stem}.json").resolve()
        if path.parent != self.presets_dir.resolve():
            self._refuse("Export refused", f"export name: {name!r} leaves {self.presets_dir}", client)
            return None
        with self._lock:
            scene = self.export_scene(stem, client)
        try:
            scene = Scene.from_dict(scene.to_dict())  # what we write must load back
            write_new(path, (scene.to_json() + "\n").encode())
        except FileExistsError:
            self._refuse("Export refused", f"export name: {path.name} already exists in "
                         f"{self.presets_dir}; choose another name", client)
            return None
        except (PresetError, OSError) as e:
            self._refuse("Export failed", f"{path}: {e}", client)
            return None
        self._tell("Preset exported", str(path), client)
        self._post(self._refresh_presets)
        return path

    def export_scene(self, name: str, client=None) -> Scene:
        """The scene an export writes: current parameters and objects, this client's camera."""
        base = self._base_scene
        render = dict(base.render)
        cam = self._camera_for(client, None, None, for_preset=True)
        if cam is not None:
            try:
                render["camera"] = self._with_lens(cam)
            except PresetError:  # a refused lens field went back to its last good value
                render["camera"] = cam
        for key in ("width", "height", "samples"):
            render[key] = int(self._render_good[key])
        return base.replace(name=name, render=render)

    # ------------------------------------------------------------------- feedback helpers
    def _tell(self, title: str, body: str, client=None, color=None) -> None:
        self.messages.append((title, body))
        self._log(f"{title}: {body}")

        def show():
            self.panel.message.content = f"**{title}:** {md(body)}"
            targets = [client] if client is not None else list(self.server.get_clients().values())
            for c in targets:
                try:
                    c.add_notification(title, body, auto_close_seconds=None if color == "red"
                                       else 8.0, color=color)
                except Exception:  # noqa: BLE001 -- the tab may have closed meanwhile
                    pass

        self._post(show)

    def _refuse(self, title: str, body: str, client=None) -> None:
        self._tell(title, body, client, color="red")

    def _post(self, fn) -> None:
        self._posted.append(fn)
        self._wake.set()

    # --------------------------------------------------------------- simulation callbacks
    def _new_frame(self, frame) -> None:  # simulation thread: store, wake, return at once
        with self._frame_event:
            self._frame = frame
            self._frame_event.notify_all()
        self._wake.set()
        self._maybe_loop(frame)

    def _maybe_loop(self, frame) -> None:
        """The clip has reached the scene's ``duration``: start it over (in a thread of its own:
        a restart waits for this simulation thread), once a clip, when Loop is on."""
        duration = self._base_scene.duration
        if (duration is None or not self.panel.loop.value or frame.state.time < duration - 1e-9
                or frame.generation < self._loop_generation or self._stopping.is_set()):
            return
        self._loop_generation = frame.generation + 1  # no second restart for this clip

        def restart():
            with self._lock:
                if self._restart(self._base_scene, None, what="loop"):
                    self.loops += 1

        threading.Thread(target=restart, name="foamlab-loop", daemon=True).start()

    def _sim_status(self, text: str) -> None:
        self._status = text
        if text.startswith("building") and self.ready_seconds is None:  # not for every reset or loop
            self._log(text)
        elif self.ready_seconds is None and text in ("running", "paused"):
            self.ready_seconds = time.perf_counter() - self._t_start
            self._log(f"simulation {text}, ready {self.ready_seconds:.1f} s after start")
            if self._shader_thread is not None and not self._stopping.is_set():
                self._shader_thread.start()
        self._wake.set()

    def _sim_fault(self, exc, text) -> None:
        sys.stderr.write(text)
        self._refuse("Simulation error, paused", f"{type(exc).__name__}: {exc}. Press Play to "
                     "go on from the last good state, or Reset.")

    def _restart(self, scene, client, what: str) -> bool:
        """Build a simulator for ``scene`` (in the simulation thread) and switch to it."""
        try:
            self.sim.reset(scene).result(timeout=600)
        except Exception as e:  # noqa: BLE001 -- refused, the old simulation runs on
            self._refuse(f"{what} refused", str(e) if isinstance(e, PresetError)
                         else f"{type(e).__name__}: {e}", client)
            return False
        self._base_scene = scene
        return True

    # ------------------------------------------------------------------- render callbacks
    def _own_render(self, *args, **kwargs):
        """:func:`default_render`, once the shader's child process (a fresh install's compile,
        foamlab/render/warm.py) is done: a Render pressed before then loads the kernels the child
        writes instead of compiling them a second time beside it."""
        from ..render import warm

        if not warm.wait(self._shader_child, kwargs.get("cancel")):  # the worker's CancelFlag
            raise RenderCancelled()
        return default_render(*args, **kwargs)

    def _warm_shader(self, scene) -> None:
        """Render thread's twin at start: a 16x12 picture of a few of the scene's bubbles in the
        scene's render mode loads the shader's kernels from numba's cache, once the child process
        started in ``__init__`` (if any) has compiled them there; or compiles them here
        (foamlab/render/warm.py)."""
        from ..render import warm

        self._post(lambda: setattr(self.panel.render_info, "content",
                                   "Preparing the shader in the background (the first start compiles it: "
                                   "up to a minute; later starts load it in a second or two) ..."))
        try:
            if not warm.wait(self._shader_child, self._stopping) or self._stopping.is_set():
                return
            warm.warm(scene)
        except Exception as e:  # noqa: BLE001 -- the first Render compiles then, and says why it fails
            self._log(f"shader warm-up failed ({type(e).__name__}: {e}); the first Render compiles it")
            return
        if self._stopping.is_set():
            return
        self.shader_ready_seconds = time.perf_counter() - self._t_start
        self._log(f"shader ready, {self.shader_ready_seconds:.1f} s after start")

        def show():
            if not self.rendering and self.render_result is None:
                self.panel.render_info.content = "Shader ready: Render shows a picture at once."

        self._post(show)

    def _render_progress(self, fraction: float) -> None:
        self._progress = fraction
        self._wake.set()

    def _render_preview(self, job, image, done: int) -> None:
        """A progressive render's picture so far (render thread): shown at once, with its samples."""
        image8, _stops = picture8(image, job.scene)
        self.previews += 1

        def show():
            text = (f"{job.width}x{job.height}, {done} of {job.samples} samples so far ..." if done else
                    f"{job.width}x{job.height}: a first look at half the size ...")
            self.panel.show_picture(image8, text)
            self.panel.render_info.content = text

        self._post(show)

    def _render_done(self, result) -> None:
        job = result.job
        exposure = exposure_of(job.scene)
        image8, stops = picture8(result.image, job.scene)
        self.render_result = result
        self._log(f"rendered {job.width}x{job.height} in {result.seconds:.1f} s")

        def show():
            p = self.panel
            caption = (f"{job.width}x{job.height}, {job.samples} samples, "
                       f"t = {job.state.time:.2f} s, {result.seconds:.1f} s, exposure "
                       f"{stops:+.2f}" + (" (auto)" if exposure == "auto" else ""))
            p.show_picture(image8, caption)
            self._shown = (image8, caption)  # what a cancelled render's previews give way to
            p.render_info.content = caption
            p.snapshot.disabled = False
            self._render_finished()
            self.rendered += 1

        self._post(show)

    def _render_error(self, job, exc, text) -> None:
        sys.stderr.write(text)
        self._refuse("Render failed", f"{type(exc).__name__}: {exc}")
        self._post(lambda: (self._render_finished(), setattr(self.panel.render_info, "content",
                                                               "Render failed.")))

    def _render_cancelled(self, job) -> None:
        def show():  # a preview is no finished picture: the last finished one (if any) comes back
            p = self.panel
            if self._shown is not None:
                p.show_picture(*self._shown)
            else:
                p.hide_picture()
            p.render_info.content = "Render cancelled."
            self._render_finished()

        self._post(show)

    def _render_finished(self) -> None:  # UI thread
        p = self.panel
        p.progress.visible = False
        p.render_button.disabled = False
        p.cancel_button.disabled = True
        self._progress = None

    # ------------------------------------------------------------------------- UI thread
    _status = "starting"
    _gravity_seq, _gravity_at = None, 0.0  # the frame and time the gravity number was last shown

    def _ui_loop(self) -> None:
        sent_seq, last_send, last_stats = -1, 0.0, 0.0
        status_shown = None
        while not self._stopping.is_set():
            self._wake.wait(0.25)
            self._wake.clear()
            while self._posted:
                fn = self._posted.popleft()
                try:
                    fn()
                except Exception as e:  # noqa: BLE001 -- keep serving
                    self._log(f"UI update failed: {type(e).__name__}: {e}")
            now = time.perf_counter()
            frame = self._frame
            if frame is not None and (frame.seq != sent_seq or self.view.force_colors):
                wait = 1.0 / self.max_fps - (now - last_send)
                if wait > 0:
                    self._stopping.wait(wait)  # throttle: the newest frame goes out next
                    frame = self._frame
                    now = time.perf_counter()
                try:
                    self.view.show_frame(frame)
                except Exception as e:  # noqa: BLE001
                    self._log(f"scene update failed: {type(e).__name__}: {e}")
                sent_seq, last_send = frame.seq, now
                self.frames_sent += 1
            if self._progress is not None:
                self.panel.progress.value = float(np.clip(self._progress * 100, 0, 100))
            if self._status != status_shown or (frame is not None and now - last_stats > 0.25):
                status_shown = self._status
                self._show_status(frame)
                last_stats = now

    def _show_status(self, frame) -> None:
        p = self.panel
        status = self._status
        if status.startswith("building"):
            p.status.content = f"**Compiling / starting:** {status} ..."
        elif status.startswith("paused after"):
            p.status.content = "**Paused after an error** (see the notification). Play or Reset."
        else:
            p.status.content = f"**{status.capitalize()}** — {self._base_scene.name}"
        if frame is None:
            return
        s = frame.stats
        effects = ", ".join(s.get("effects", []))
        p.stats.content = (
            f"bubbles **{frame.state.count}** · t = **{frame.state.time:.2f} s**  \n"
            f"speed **{frame.ratio:.2f}x** real time (could run {frame.capacity:.2f}x)  \n"
            f"effects: {effects or '-'}")
        p.cost.content = cost_text(frame, self._base_scene)
        now = time.perf_counter()
        if frame.seq != self._gravity_seq and now - self._gravity_at > 1.0:  # at most once a second
            self._gravity_seq, self._gravity_at = frame.seq, now
            p.gravity_hint.content = gravity_text(self._base_scene, frame.state)

    # ----------------------------------------------------------------- scene and camera
    def _show_loaded(self, scene) -> None:  # UI thread
        self.view.show_objects(scene)
        self.panel.show_scene(scene)
        self.panel.show_look(scene)
        self._look_good = dict(render_look(scene))
        self._refresh_presets()
        self.view.set_camera(scene, clients=True)
        self.view.forget_bubbles()

    def _camera_for(self, client, width, height, for_preset: bool = False):
        """The camera of ``client`` (or of any open tab, else the preset's), for the renderer
        (``for_preset=False``) or as a preset's ``render.camera`` entry."""
        if client is None:
            clients = list(self.server.get_clients().values())
            client = clients[0] if clients else None
        cam = client_camera(client, self._base_scene)
        return camera_entry(self._base_scene, cam) if for_preset else \
            render_camera(self._base_scene, cam, width, height)

    def _client_connected(self, client) -> None:
        self._post(self._refresh_presets)
        if self._restart_for_first_client:
            self._restart_for_first_client = False
            self.reset()

    # ------------------------------------------------------------------------- presets
    def _preset_options(self) -> list[str]:
        names = sorted(p.stem for p in self.presets_dir.glob("*.json")) if self.presets_dir.is_dir() else []
        label = self._preset_label()
        return names if label in names else [label, *names]

    def _preset_label(self) -> str:
        p = self.preset_path
        return p.stem if p.parent == self.presets_dir.resolve() else str(p)

    def _preset_path_for(self, name: str) -> Path | None:
        if name == str(self.preset_path) or name == self._preset_label():
            return self.preset_path
        if name != sanitize_preset_name(name):
            return None
        p = self.presets_dir / f"{name}.json"
        return p if p.is_file() else None

    def _refresh_presets(self) -> None:  # UI thread
        opts = tuple(self._preset_options())
        if tuple(self.panel.preset.options) != opts:
            self.panel.preset.options = opts
        if self.panel.preset.value != self._preset_label():
            self.panel.preset.value = self._preset_label()

    def _render_defaults(self, scene) -> dict:
        r = dict(DEFAULT_RENDER)
        for k in r:
            v = scene.render.get(k)
            lo, hi = RENDER_LIMITS[k]
            if isinstance(v, int) and lo <= v <= hi:
                r[k] = v
        self._render_good = dict(r)
        return r


# ------------------------------------------------------------------------------- helpers

def _with_param(scene: Scene, key: str, value) -> Scene:
    """``scene`` with one live parameter changed (the simulator has validated it already)."""
    foam = scene.foam
    if key == "accuracy":
        return scene.replace(accuracy=value)
    if key == "source_rate":
        return scene.replace(foam=replace(foam, sources=[replace(s, rate=float(value))
                                                         for s in foam.sources]))
    return scene.replace(foam=replace(foam, **{key: value}))


def gravity_text(scene, state) -> str:
    """The gravity number of the running foam and its verdict (markdown, beside the sliders)."""
    try:
        gn = scene.gravity_number(state)
    except Exception as e:  # noqa: BLE001 - a hint only; never stop the UI for it
        return f"gravity number: not available ({type(e).__name__})"
    if gn.number == 0.0:
        return f"gravity number **0**: {gn.hint}"
    num = "inf" if gn.number == float("inf") else f"{gn.number:.3g}"
    hold = f"; holds up to about **{gn.hold_height:.3g}** high" if 0 < gn.hold_height < float("inf") else ""
    return (f"gravity number **{num}** (stands below {gn.critical:.1f}): {gn.hint}{hold} "
            f"(foam {gn.height:.3g} high)")


def step_text(dt: float) -> str:
    """A step as it reads best: ``1/60`` for a whole fraction of a second, else ``0.0025``."""
    k = round(1.0 / dt) if dt > 0 else 0
    return f"1/{k}" if k > 1 and abs(1.0 / dt - k) < 1e-9 * k else f"{dt:g}"


def cost_text(frame, scene) -> str:
    """The live cost of the accuracy (markdown): the newest frame's ms, steps, rejected and capped
    steps, the velocity solve's iterations and residual, and the totals."""
    from ..sim.accuracy import resolve
    from ..sim.integrators import ADAPTIVE

    s = frame.stats
    try:
        acc = resolve(scene.accuracy)
    except Exception:  # noqa: BLE001
        acc = None
    head = (f"**{acc.level}**: {acc.integrator}, "
            + (f"dt {step_text(acc.dt)} s" if acc.integrator not in ADAPTIVE else f"tol {acc.tol:g} r")
            if acc else "")
    lines = [head,
             f"ms/frame **{frame.wall_ms:.1f}** · steps/frame **{frame.steps}** · "
             f"rejected **{frame.rejected}** · capped **{frame.capped}**"]
    if "viscosity" in s.get("effects", ()) and acc is not None:
        if acc.solver in ("cg", "chebyshev"):
            name = "CG" if acc.solver == "cg" else "Chebyshev"
            lines.append(f"{name} **{s.get('solver_iterations', 0)}** iterations, residual "
                         f"**{s.get('residual', 0.0):.2g}** (last solve, tol {acc.solver_tol:g})")
        else:
            lines.append(f"Jacobi {s.get('solver_iterations', 0)} sweeps, residual "
                         f"**{s.get('residual', 0.0):.2g}** (last solve)")
    else:
        lines.append("no velocity solve (k_v = 0)")
    lines.append(f"totals: {s.get('steps', 0)} steps, {s.get('rejected_steps', 0)} rejected, "
                 f"{s.get('capped_steps', 0)} capped, {s.get('neighbour_rebuilds', 0)} rebuilds"
                 + (f" · {frame.threads} numba thread{'s' if frame.threads != 1 else ''}"
                    if frame.threads else ""))
    return "  \n".join(x for x in lines if x)
