"""The lab's 3D view: the bubbles as one instanced mesh streamed frame by frame, the scene's
objects as meshes, a periodic scene's box as a thin wireframe, and the camera new tabs get.
Written by the UI thread only."""

from __future__ import annotations

import numpy as np

from ..geometry.periodic import PeriodicBox
from ..scene import Plane
from . import meshes
from .cameras import preset_camera

BOX_LINE_COLOR = (90, 160, 230)  # the periodic box's outline
BOX_LINE_PX = 1.5  # its width on screen, pixels


def box_edges(lo, hi) -> np.ndarray:
    """The 12 edges of the box ``[lo, hi]`` as (12, 2, 3) float32 segments."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corner = lambda k: np.where([(k >> a) & 1 for a in range(3)], hi, lo)  # noqa: E731
    edges = [(k, k | (1 << a)) for k in range(8) for a in range(3) if not (k >> a) & 1]
    return np.array([[corner(a), corner(b)] for a, b in edges], np.float32)


def _identity(n: int) -> np.ndarray:
    q = np.zeros((n, 4), np.float32)
    q[:, 0] = 1.0
    return q


class SceneView:
    """``server``'s scene for one lab; ``sphere_detail`` the bubbles' icosphere subdivisions."""

    def __init__(self, server, sphere_detail: int = 1):
        self.server = server
        self.sphere_detail = sphere_detail
        self.bubbles = None  # the instanced mesh, made with the first frame
        self._sent_ids = np.zeros(0, np.int64)
        self._object_handles = []  # (handle, velocity) of moving objects
        self._static_handles = []
        self.color_mode = "size"
        self._speed_scale = None
        self.force_colors = False

    def set_color_mode(self, mode: str) -> None:
        self.color_mode = mode
        self._speed_scale = None
        self.force_colors = True

    def forget_bubbles(self) -> None:
        """A new scene: the next frame sends sizes and colours again."""
        self._sent_ids = np.zeros(0, np.int64)

    def show_frame(self, frame) -> None:
        """The frame's bubbles: positions every frame, sizes and colours when the bubbles (ids)
        change or the colouring does; moving objects follow the frame's time."""
        st = frame.state
        n = st.count
        if n == 0:
            if self.bubbles is not None:
                self.bubbles.visible = False
            return
        pos = st.positions.astype(np.float32)
        colors = None
        if self.color_mode == "speed":
            speed = np.linalg.norm(st.velocities, axis=1)
            top = float(np.percentile(speed, 95)) if n else 0.0
            s = self._speed_scale
            self._speed_scale = top if s is None else 0.9 * s + 0.1 * top
            colors = meshes.colormap(speed / max(self._speed_scale, 1e-12))
        new_ids = (self.bubbles is None or len(self._sent_ids) != n
                   or not np.array_equal(self._sent_ids, st.ids))
        if colors is None and (new_ids or self.force_colors):
            r = st.radii
            lo, hi = float(r.min()), float(r.max())
            colors = meshes.colormap((r - lo) / (hi - lo) if hi - lo > 1e-9 * hi else np.full(n, 0.5))
        self.force_colors = False
        if self.bubbles is None:
            v, f = meshes.sphere_template(self.sphere_detail)
            self.bubbles = self.server.scene.add_batched_meshes_simple(
                "/foam/bubbles", v, f, batched_wxyzs=_identity(n), batched_positions=pos,
                batched_scales=st.radii.astype(np.float32), batched_colors=colors,
                lod="off", cast_shadow=False, receive_shadow=False)
        elif len(self._sent_ids) != n:
            with self.server.atomic():
                self.bubbles.batched_wxyzs = _identity(n)
                self.bubbles.batched_positions = pos
                self.bubbles.batched_scales = st.radii.astype(np.float32)
                self.bubbles.batched_colors = colors
                self.bubbles.visible = True
        else:
            with self.server.atomic():
                self.bubbles.batched_positions = pos
                if new_ids:
                    self.bubbles.batched_scales = st.radii.astype(np.float32)
                if colors is not None:
                    self.bubbles.batched_colors = colors
        self._sent_ids = st.ids
        for h, w in self._object_handles:
            h.position = tuple(float(x) * st.time for x in w)

    def show_objects(self, scene) -> None:
        """The scene's visible objects as meshes (glass and liquids see-through), and a periodic
        scene's box as a wireframe of its 12 edges, replacing any."""
        for h, _ in self._object_handles:
            h.remove()
        self._object_handles = []
        for h in self._static_handles:
            h.remove()
        self._static_handles = []
        center, size = meshes.scene_extent(scene, scene.initial_state())
        for i, obj in enumerate(scene.objects):
            if obj.surface_appearance() == "hidden":
                continue
            mesh = meshes.object_mesh(obj, center, 6 * size if isinstance(obj, Plane) else size)
            if mesh is None:
                continue
            color = tuple(int(255 * c) for c in obj.surface_color())
            glass = obj.surface_appearance() in ("glass", "liquid")  # see-through
            h = self.server.scene.add_mesh_simple(
                f"/objects/{i}-{type(obj).__name__.lower()}", np.asarray(mesh.vertices, np.float32),
                np.asarray(mesh.faces, np.uint32), color=color, opacity=0.25 if glass else None,
                side="double" if glass or isinstance(obj, Plane) else "front",
                cast_shadow=False, receive_shadow=False)
            if any(obj.velocity):
                self._object_handles.append((h, obj.velocity))
            else:
                self._static_handles.append(h)
        box = PeriodicBox.of(scene)
        if box is not None:  # the bubbles come wrapped into it (docs/model.md "Periodic boxes")
            self._static_handles.append(self.server.scene.add_line_segments(
                "/periodic/box", box_edges(box.lo, box.hi), BOX_LINE_COLOR, thickness=BOX_LINE_PX,
                thickness_units="screen"))

    def set_camera(self, scene, clients: bool) -> None:
        """Point new tabs (and, after a preset load, open ones) at the preset's camera. The
        scene's up direction follows the camera's up (against gravity unless the preset says
        otherwise), so orbiting keeps a tilted-gravity floor looking like a slope and the
        browser's default lights come from "above"."""
        cam = preset_camera(scene)
        self.server.scene.set_up_direction(tuple(cam["up"]))
        ic = self.server.initial_camera
        ic.position, ic.look_at = cam["position"], cam["look_at"]
        ic.up, ic.fov = cam["up"], np.radians(cam["fov"])
        if clients:
            for c in self.server.get_clients().values():
                c.camera.position, c.camera.look_at = cam["position"], cam["look_at"]
                c.camera.up_direction, c.camera.fov = cam["up"], np.radians(cam["fov"])
