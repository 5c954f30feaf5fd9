"""Camera rays for the render region, from Blender's camera conventions.

`Camera.view_frame(scene=...)` already applies sensor fit, shift, resolution
aspect and pixel aspect, so pixel centres are interpolated on that frame.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import core_module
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
    pixel_id: np.ndarray = None  # (n,) uint64 index of the pixel in the whole image (random numbers)
    sample: np.ndarray = None  # (n,) uint32 index of the sample in its pixel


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


def camera_rays(scene, camera_obj, size_x, size_y, region, spp=1, seed=0, pixels=None, sample_offset=0,
                progressive=False, matrix=None, shift_x=None):
    """Eye rays for every sample of every pixel in `region` (pixels in Blender's order), or of
    the region's pixels `pixels` only (indices, row-major from the bottom row). Samples of a
    pixel are contiguous and numbered from `sample_offset`. `progressive`: sub-pixel positions
    of the R2 sequence over the sample index, rotated per pixel by a hash of (seed, pixel), so that
    any number of samples added pass after pass stays well spread (adaptive sampling; the core's
    `camera::progressive_offset`), else the same jittered strata for every pixel
    (`stratified_offsets`; one sample is the pixel centre).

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
    if pixels is None:
        pixels = np.arange(w * h)
    pixels = np.asarray(pixels, np.int64)
    if cam.type not in ('ORTHO', 'PERSP'):
        raise ValueError(f"camera type {cam.type!r} is not supported (use Perspective or Orthographic)")
    near, far = cam.clip_start, cam.clip_end
    # Per ray in the core (lightcuts_core.camera_rays): sub-pixel positions (the jittered strata
    # of `stratified_offsets`, or per pixel and sample the progressive R2 positions), then the
    # ray through the view frame from the near to the far clip plane (Cycles clips on planes).
    px, py = x0 + pixels % w, y0 + pixels // w
    origins, dirs, tfar, t_offset, zcos, pixel_id, sample = core_module().camera_rays(
        px, py, int(spp), int(sample_offset), int(size_x), int(size_y), int(seed),
        np.ascontiguousarray([bl, br, tl]), np.ascontiguousarray(rot), np.ascontiguousarray(eye), float(near),
        float(far), cam.type == 'ORTHO', strata=None if progressive else stratified_offsets(spp, seed))
    forward = -rot[:, 2]
    pixel = np.repeat(np.arange(len(pixels)), spp)
    thin = lens.thin_lens(cam, m)
    if thin is not None:
        if progressive:
            # Any number of samples added pass after pass: a hash per (pixel, sample index).
            ab = lens.progressive_lens_samples(pixel_id, sample, seed)
        else:
            # Lens samples per (absolute pixel, sample): the same whatever the tiling.
            ab = lens.lens_samples(px, py, spp, seed)
        origins, dirs, zcos, t_offset = thin.rays(ab, origins, dirs, rot, eye, near, cam.type)
    return CameraExport(
        origins=np.ascontiguousarray(origins, dtype=np.float32),
        directions=np.ascontiguousarray(dirs, dtype=np.float32),
        tfar=np.ascontiguousarray(tfar, dtype=np.float32),
        t_offset=t_offset.astype(np.float32),
        pixel=pixel,
        view_z=zcos.astype(np.float32),
        forward=forward,
        pixel_id=pixel_id,
        sample=sample,
    )


def view_rays(view_matrix, window_matrix, width, height, region, spp=1, seed=0, pixel_size=1):
    """Eye rays of a 3D viewport (Rendered shading) in the layout of `camera_rays`.

    `view_matrix` (world to view) and `window_matrix` (view to clip space) are the region's
    (`RegionView3D`), which covers every kind of view: perspective, orthographic and the camera
    view with its zoom and offset; the clip planes are in the window matrix. `width` x `height`
    is the region in screen pixels. A coarse image of the same view has pixels of `pixel_size`
    screen pixels; `region` (x0, y0, w, h) counts in those pixels (bottom row first).

    Each ray runs from the near plane to the far plane through the pixel's sample positions:
    the inverse projection of the sample at clip depth -1 and +1."""
    inv = np.linalg.inv(np.asarray(window_matrix, np.float64) @ np.asarray(view_matrix, np.float64))
    x0, y0, w, h = region
    offs = stratified_offsets(spp, seed)
    px, py = np.meshgrid(np.arange(x0, x0 + w, dtype=np.float64), np.arange(y0, y0 + h, dtype=np.float64))
    sx = ((px.ravel()[:, None] + offs[None, :, 0]) * pixel_size / width).ravel() * 2.0 - 1.0
    sy = ((py.ravel()[:, None] + offs[None, :, 1]) * pixel_size / height).ravel() * 2.0 - 1.0

    def unproject(z):
        p = np.column_stack([sx, sy, np.full(len(sx), z), np.ones(len(sx))]) @ inv.T
        return p[:, :3] / p[:, 3:4]

    near, far = unproject(-1.0), unproject(1.0)
    seg = far - near
    tfar = np.linalg.norm(seg, axis=1)
    dirs = seg / np.maximum(tfar, 1e-300)[:, None]
    view_inv = np.linalg.inv(np.asarray(view_matrix, np.float64))
    forward = -view_inv[:3, 2] / np.linalg.norm(view_inv[:3, 2])
    zcos = dirs @ forward
    # Distance from the eye (or the view plane) to the near plane along the ray, as camera_rays.
    t_offset = ((near - view_inv[:3, 3]) @ forward) / np.maximum(zcos, 1e-30)
    return CameraExport(
        origins=np.ascontiguousarray(near, dtype=np.float32),
        directions=np.ascontiguousarray(dirs, dtype=np.float32),
        tfar=np.ascontiguousarray(tfar, dtype=np.float32),
        t_offset=t_offset.astype(np.float32),
        pixel=np.repeat(np.arange(w * h), len(offs)),
        view_z=zcos.astype(np.float32),
        forward=forward,
        # Random numbers per pixel of the level's whole image, as camera_rays numbers a render's.
        pixel_id=np.repeat(py.ravel().astype(np.uint64) * np.uint64(-(-width // pixel_size))
                           + px.ravel().astype(np.uint64), len(offs)),
        sample=np.tile(np.arange(len(offs), dtype=np.uint32), w * h),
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
