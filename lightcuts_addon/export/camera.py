"""Camera rays for the render region, from Blender's camera conventions.

`Camera.view_frame(scene=...)` already applies sensor fit, shift, resolution
aspect and pixel aspect, so pixel centres are interpolated on that frame.
"""
from dataclasses import dataclass

import numpy as np

from ..sampling import stratified_offsets
from . import lens


@dataclass
class CameraExport:
    origins: np.ndarray  # (n, 3) float32, already moved to the near clip plane
    directions: np.ndarray  # (n, 3) float32, unit
    tfar: np.ndarray  # (n,) float32, distance to the far clip plane along the ray
    t_offset: np.ndarray  # (n,) float32, distance from the eye (or image plane) to the ray origin
    pixel: np.ndarray  # (n,) int64 pixel index inside the region (row-major, bottom row first)
    view_z: np.ndarray  # (n,) float32, cos between ray and view axis (for planar depth)
    forward: np.ndarray  # (3,) camera view axis in world space


def render_region(scene, size_x, size_y):
    """Pixel rectangle (x0, y0, width, height) that Blender asks the engine for.

    Blender computes the border in float32 (`rctf` border times the integer resolution,
    truncated): so do we, or a border edge that falls on a rounding case is off by a row."""
    r = scene.render
    if r.use_border:
        f = lambda a, n: int(np.float32(a) * np.float32(n))  # noqa: E731
        x0, x1 = f(r.border_min_x, size_x), f(r.border_max_x, size_x)
        y0, y1 = f(r.border_min_y, size_y), f(r.border_max_y, size_y)
        if x1 > x0 and y1 > y0:
            return x0, y0, x1 - x0, y1 - y0
    return 0, 0, size_x, size_y


def camera_rays(scene, camera_obj, size_x, size_y, region, spp=1, seed=0, matrix=None, shift_x=None):
    """Eye rays for every sample of every pixel in `region` (pixels in Blender's order).

    `matrix` (4x4) and `shift_x`: the camera of one stereo view (`RenderEngine.camera_model_matrix`
    and `camera_shift_x`) instead of the camera's own. Depth of field (the camera's DOF settings)
    makes every ray start on the lens (thin lens, lens.py)."""
    cam = camera_obj.data
    m = np.array(camera_obj.matrix_world if matrix is None else matrix, dtype=np.float64)
    rot = m[:3, :3]
    # Strip scale from the camera transform: Blender ignores it for rays.
    rot = rot / np.linalg.norm(rot, axis=0, keepdims=True)
    eye = m[:3, 3]
    frame = np.array([tuple(v) for v in cam.view_frame(scene=scene)], dtype=np.float64)
    if shift_x is not None and shift_x != cam.shift_x:
        frame[:, 0] += (shift_x - cam.shift_x) * _shift_unit(cam, frame)
    tr, br, bl, tl = frame
    x0, y0, w, h = region
    offs = stratified_offsets(spp, seed)
    px, py = np.meshgrid(np.arange(x0, x0 + w), np.arange(y0, y0 + h))
    px = px.ravel().astype(np.float64)
    py = py.ravel().astype(np.float64)
    u = ((px[:, None] + offs[None, :, 0]) / size_x).ravel()
    v = ((py[:, None] + offs[None, :, 1]) / size_y).ravel()
    local = bl[None, :] + u[:, None] * (br - bl)[None, :] + v[:, None] * (tl - bl)[None, :]
    forward = -rot[:, 2]
    near, far = cam.clip_start, cam.clip_end
    if cam.type == 'ORTHO':
        org_local = np.column_stack([local[:, 0], local[:, 1], np.zeros(len(local))])
        origins = org_local @ rot.T + eye + forward * near
        dirs = np.broadcast_to(forward, origins.shape).copy()
        zcos = np.ones(len(origins))
        tfar = np.full(len(origins), far - near)
        t_offset = np.full(len(origins), near)
    elif cam.type == 'PERSP':
        d = local @ rot.T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        zcos = d @ forward
        # Cycles clips on planes: the near distance along the ray is near / cos.
        origins = eye + d * (near / zcos)[:, None]
        dirs = d
        tfar = (far - near) / zcos
        t_offset = near / zcos
    else:
        raise ValueError(f"camera type {cam.type!r} is not supported (use Perspective or Orthographic)")
    pixel = np.repeat(np.arange(w * h), len(offs))
    thin = lens.thin_lens(cam, m)
    if thin is not None:
        # Lens samples per (absolute pixel, sample): the same whatever the tiling.
        ab = lens.lens_samples(px.astype(np.int64), py.astype(np.int64), len(offs), seed)
        origins, dirs, zcos, t_offset = thin.rays(ab, origins, dirs, rot, eye, near, cam.type)
    return CameraExport(
        origins=np.ascontiguousarray(origins, dtype=np.float32),
        directions=np.ascontiguousarray(dirs, dtype=np.float32),
        tfar=np.ascontiguousarray(tfar, dtype=np.float32),
        t_offset=t_offset.astype(np.float32),
        pixel=pixel,
        view_z=zcos.astype(np.float32),
        forward=forward,
    )


def _shift_unit(cam, frame):
    """Blender's shift unit in view-frame coordinates: the frame's size along the sensor-fit axis
    (the larger one for Auto)."""
    width = float(frame[0, 0] - frame[3, 0])
    height = float(frame[0, 1] - frame[1, 1])
    fit = cam.sensor_fit
    if fit == 'HORIZONTAL' or (fit == 'AUTO' and width >= height):
        return width
    return height
