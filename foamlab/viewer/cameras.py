"""Cameras of the lab: the preset's view (or a framing of the scene), a browser's camera as a
preset's ``render.camera`` entry and as what the renderer takes."""

from __future__ import annotations

import numpy as np

from . import meshes

DEFAULT_RENDER = {"width": 800, "height": 630, "samples": 1}  # the renderer's defaults


def scene_up(scene) -> list[float]:
    """The viewer's up direction when a preset's camera gives none: the renderer's framing up
    (``foamlab.render.camera.scene_up``: against gravity when there is gravity, a tilted gravity
    making the floor look like a slope; else +z), as a list."""
    from ..render.camera import scene_up as framing_up

    return [float(x) for x in framing_up(scene)]


def _unit_up(up, scene) -> list[float]:
    try:
        u = np.asarray(up, float).reshape(3)
        n = float(np.linalg.norm(u))
        if n > 0 and np.isfinite(n):
            return [float(x) for x in u / n]
    except (TypeError, ValueError):
        pass
    return scene_up(scene)


def preset_camera(scene) -> dict:
    """``{position, look_at, up, fov (degrees)}`` from the preset's ``render.camera``, or a view of
    the whole scene. ``up`` is the camera's ``up`` (made unit length) when it gives one, else
    :func:`scene_up` (against gravity)."""
    cam = scene.render.get("camera") if isinstance(scene.render, dict) else None
    if isinstance(cam, dict) and "position" in cam:
        return {"position": [float(x) for x in cam["position"]],
                "look_at": [float(x) for x in cam.get("look_at", (0, 0, 0))],
                "up": _unit_up(cam["up"], scene) if cam.get("up") is not None else scene_up(scene),
                "fov": float(cam.get("fov", 40.0))}
    try:  # the renderer's own framing, so the view matches a render of the preset
        from ..render.camera import auto_frame

        up = cam.get("up") if isinstance(cam, dict) else None
        up = _unit_up(up, scene) if up is not None else scene_up(scene)
        cam = auto_frame(scene, scene.initial_state(), 40.0, DEFAULT_RENDER["width"]
                         / DEFAULT_RENDER["height"], up)
        return {"position": [float(x) for x in cam["position"]],
                "look_at": [float(x) for x in cam["look_at"]], "up": up, "fov": float(cam["fov"])}
    except Exception:  # noqa: BLE001 -- fall back to a view of the scene's extent
        pass
    center, size = meshes.scene_extent(scene, scene.initial_state())
    return {"position": [float(x) for x in center + size * np.array([0.9, -1.5, 0.8])],
            "look_at": [float(x) for x in center], "up": scene_up(scene), "fov": 40.0}


def camera_entry(scene, cam: dict) -> dict:
    """A preset's ``render.camera`` for a viewer camera (keeps the preset's other camera keys)."""
    old = scene.render.get("camera") if isinstance(scene.render, dict) else None
    out = dict(old) if isinstance(old, dict) else {}
    out.update(position=cam["position"], look_at=cam["look_at"], up=cam["up"], fov=cam["fov"])
    return out


def render_camera(scene, cam: dict, width, height):
    """What ``foamlab.render.render`` takes as ``camera``."""
    return camera_entry(scene, cam)


def client_camera(client, scene) -> dict:
    """``{position, look_at, up, fov (degrees)}`` of a browser's camera (``client`` None, or one
    that has not reported its camera yet: the preset's, :func:`preset_camera`)."""
    cam = preset_camera(scene)
    if client is not None:
        try:
            c = client.camera
            cam = {"position": [float(x) for x in c.position],
                   "look_at": [float(x) for x in c.look_at],
                   "up": [float(x) for x in c.up_direction],
                   "fov": float(np.degrees(c.fov))}
        except Exception:  # noqa: BLE001 -- no camera report yet: keep the preset's
            pass
    return cam
