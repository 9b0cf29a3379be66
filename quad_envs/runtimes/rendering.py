"""Off-screen pictures of the drone over its reference path, and the interactive viewer."""

from __future__ import annotations

import os

import mujoco
import numpy as np

PATH_RGBA = np.array([0.1, 0.6, 0.2, 0.9], dtype=np.float32)
TARGET_RGBA = np.array([0.95, 0.55, 0.05, 1.0], dtype=np.float32)


def _add_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return geom


def draw_path(scene: mujoco.MjvScene, points: np.ndarray, target_idx: int, n_targets: int = 3,
              target: np.ndarray | None = None) -> None:
    """Append the reference polyline and the current targets to a scene; ``target`` (a
    position, e.g. the timed reference's scheduled point) is drawn as the first one."""
    for a, b in zip(points[:-1], points[1:]):
        geom = _add_geom(scene)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), PATH_RGBA)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.008, a, b)
    spots = [points[min(target_idx + k, len(points) - 1)] for k in range(n_targets)]
    if target is not None:
        spots = [np.asarray(target, dtype=np.float64)] + spots[:n_targets - 1]
    for k, pos in enumerate(spots):
        geom = _add_geom(scene)
        if geom is None:
            return
        size = np.array([0.03 if k == 0 else 0.02, 0, 0])
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, size, pos, np.eye(3).ravel(), TARGET_RGBA)


def framing_camera(points: np.ndarray) -> mujoco.MjvCamera:
    """A free camera that sees the whole path from above and to the side."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    lo, hi = points.min(0), points.max(0)
    cam.lookat[:] = (lo + hi) / 2
    cam.distance = max(1.2, 1.3 * float(np.linalg.norm(hi - lo)))
    cam.azimuth = 135.0
    cam.elevation = -30.0
    return cam


class PathRenderer:
    """Renders RGB frames off-screen (set ``MUJOCO_GL=egl`` or ``osmesa`` on a headless machine)."""

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480):
        self.renderer = mujoco.Renderer(model, height=height, width=width, max_geom=2000)

    def render(self, data: mujoco.MjData, points: np.ndarray, target_idx: int, follow: float | None = None,
               target: np.ndarray | None = None) -> np.ndarray:
        """A frame of the whole path, or, with ``follow`` = a distance (m), one chasing the drone;
        ``target``: see :func:`draw_path`."""
        cam = framing_camera(points)
        if follow is not None:
            cam.lookat[:] = data.qpos[0:3]
            cam.distance = follow
        self.renderer.update_scene(data, camera=cam)
        draw_path(self.renderer.scene, points, target_idx, target=target)
        return self.renderer.render()

    def close(self):
        self.renderer.close()


def open_viewer(model: mujoco.MjModel, data: mujoco.MjData):
    if os.name != "nt" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise RuntimeError('render_mode="human" needs a display; use render_mode="rgb_array" off-screen')
    import mujoco.viewer

    return mujoco.viewer.launch_passive(model, data)
