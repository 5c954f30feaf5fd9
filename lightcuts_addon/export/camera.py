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


#: Increments of the R2 sequence (Roberts 2018) for progressive sub-pixel positions.
_R2 = np.array([0.7548776662466927, 0.5698402909980532])


def progressive_offsets(pixel_id, sample, seed):
    """Sub-pixel positions (n, 2) in [0,1)^2 of samples `sample` of pixels `pixel_id`: the R2
    sequence over the sample index, rotated per pixel by a hash of (seed, pixel), so that any
    number of samples, added pass after pass (adaptive sampling), stays well spread."""
    h = (np.asarray(pixel_id, np.uint64) * np.uint64(0x9E3779B97F4A7C15)) ^ np.uint64(int(seed) * 0xD1B54A32D192ED03
                                                                                     % (1 << 64))
    with np.errstate(over='ignore'):
        h ^= h >> np.uint64(29)
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(32)
    shift = np.stack([(h & np.uint64(0xFFFFFFFF)).astype(np.float64), (h >> np.uint64(32)).astype(np.float64)],
                     -1) / 2.0 ** 32
    return np.mod(shift + (np.asarray(sample, np.float64)[:, None] + 1.0) * _R2, 1.0)


def camera_rays(scene, camera_obj, size_x, size_y, region, spp=1, seed=0, pixels=None, sample_offset=0,
                progressive=False, matrix=None, shift_x=None):
    """Eye rays for every sample of every pixel in `region` (pixels in Blender's order), or of
    the region's pixels `pixels` only (indices, row-major from the bottom row). Samples of a
    pixel are contiguous and numbered from `sample_offset`. `progressive`: sub-pixel positions
    from `progressive_offsets` (adaptive sampling), else the same jittered strata for every
    pixel (`stratified_offsets`; one sample is the pixel centre).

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
    px = (x0 + pixels % w).astype(np.float64)
    py = (y0 + pixels // w).astype(np.float64)
    pixel_id = np.repeat(py.astype(np.uint64) * np.uint64(size_x) + px.astype(np.uint64), spp)
    sample = np.tile(np.arange(sample_offset, sample_offset + spp, dtype=np.uint32), len(pixels))
    if progressive:
        offs = progressive_offsets(pixel_id, sample, seed).reshape(len(pixels), spp, 2)
    else:
        offs = np.broadcast_to(stratified_offsets(spp, seed)[None], (len(pixels), spp, 2))
    u = ((px[:, None] + offs[:, :, 0]) / size_x).ravel()
    v = ((py[:, None] + offs[:, :, 1]) / size_y).ravel()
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
    pixel = np.repeat(np.arange(len(pixels)), spp)
    thin = lens.thin_lens(cam, m)
    if thin is not None:
        if progressive:
            # Any number of samples added pass after pass: a hash per (pixel, sample index).
            ab = lens.progressive_lens_samples(pixel_id, sample, seed)
        else:
            # Lens samples per (absolute pixel, sample): the same whatever the tiling.
            ab = lens.lens_samples(px.astype(np.int64), py.astype(np.int64), spp, seed)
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
