"""Depth of field: Cycles' thin lens, from the camera's DOF settings.

Aperture radius `lens / (2 f-stop)` (the focal length in metres; `1 / (2 f-stop)` for an
orthographic camera), a disk or, with 3 or more blades, a regular polygon turned by the blade
rotation, squeezed across by the anamorphic ratio; focus on the plane at the focus distance (or
the focus object's distance along the view axis, a bone of it when set). A ray starts at its lens
point and passes the point of the focal plane its pinhole ray passes; it begins at the near clip
distance of its pinhole ray, as in Cycles (`camera_sample_perspective`)."""
import math
from dataclasses import dataclass

import numpy as np

from ..sampling import concentric_disk, jittered_grid


@dataclass
class ThinLens:
    radius: float  # aperture radius, scene units
    focus: float  # distance of the focal plane along the view axis
    blades: int  # 0: round
    rotation: float
    ratio: float  # anamorphic aperture ratio

    def aperture(self, ab):
        """Lens points (k, 2) in camera x, y (scene units) from uniforms ab (k, 2)."""
        if self.blades >= 3:
            n = float(self.blades)
            corner = np.floor(ab[:, 0] * n)
            u = np.sqrt(ab[:, 0] * n - corner)
            v = ab[:, 1] * u
            u = 1.0 - u
            half = math.pi / n
            p = np.column_stack([(u + v) * math.cos(half), (u - v) * math.sin(half)])
            rot = self.rotation + corner * 2.0 * half
            c, s = np.cos(rot), np.sin(rot)
            xy = np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])
        else:
            xy = concentric_disk(ab)
        xy[:, 0] /= max(self.ratio, 1e-6)
        return xy * self.radius

    def rays(self, ab, origins, directions, rot, eye, near, cam_type):
        """(origins, directions, view cosines, distance origin-to-lens along each ray) of thin-lens
        rays for pinhole rays (`origins`, unit `directions`, float64)."""
        forward = -rot[:, 2]
        lens_xy = self.aperture(ab)
        offset = lens_xy[:, :1] * rot[:, 0][None, :] + lens_xy[:, 1:] * rot[:, 1][None, :]
        if cam_type == 'ORTHO':
            base = origins - forward * near  # on the camera plane
            p = base + offset
            d = base + forward * self.focus - p
        else:
            zcos = directions @ forward
            focus_point = eye + directions * (self.focus / zcos)[:, None]
            p = eye + offset
            d = focus_point - p
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        z_pin = np.ones(len(d)) if cam_type == 'ORTHO' else directions @ forward
        t_off = near / z_pin
        return p + d * t_off[:, None], d, d @ forward, t_off


def _focus_distance(dof, m):
    ob = dof.focus_object
    if ob is None:
        return float(dof.focus_distance)
    target = np.array(ob.matrix_world, dtype=np.float64)
    sub = getattr(dof, "focus_subtarget", "")
    if sub and ob.pose is not None and sub in ob.pose.bones:
        target = target @ np.array(ob.pose.bones[sub].matrix, dtype=np.float64)
    view = m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-300)
    return abs(float(np.dot(view, m[:3, 3] - target[:3, 3])))


def thin_lens(cam, m):
    """The camera's ThinLens (camera matrix `m` of the view), or None without depth of field."""
    dof = getattr(cam, "dof", None)
    if dof is None or not dof.use_dof or cam.type not in {'PERSP', 'ORTHO'}:
        return None
    fstop = max(float(dof.aperture_fstop), 1e-5)
    radius = 1.0 / (2.0 * fstop) if cam.type == 'ORTHO' else cam.lens * 1e-3 / (2.0 * fstop)
    blades = int(dof.aperture_blades)
    return ThinLens(radius=radius, focus=max(_focus_distance(dof, m), 1e-6), blades=blades if blades >= 3 else 0,
                    rotation=float(dof.aperture_rotation), ratio=float(dof.aperture_ratio))


_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _mix(x):
    """splitmix64's finaliser (uint64 arrays)."""
    with np.errstate(over='ignore'):
        x = (x ^ (x >> np.uint64(30))) * _M1
        x = (x ^ (x >> np.uint64(27))) * _M2
        return x ^ (x >> np.uint64(31))


def lens_samples(px, py, spp, seed):
    """(npix * spp, 2) uniforms for the lens: a stratified pattern of `spp` points (its order
    shuffled against the pixel strata's) shifted per absolute pixel (px, py) by a hash
    (Cranley-Patterson rotation), so that a pixel's lens samples do not depend on the tiling."""
    rng = np.random.default_rng([int(seed), 0x1E45])
    pattern = jittered_grid(spp, rng, max(1, int(math.ceil(math.sqrt(spp)))))[rng.permutation(spp)]
    with np.errstate(over='ignore'):
        key = (px.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) \
            ^ (py.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)) ^ np.uint64(int(seed) & 0xFFFFFFFF)
    h1 = _mix(key)
    h2 = _mix(h1 ^ np.uint64(0xD6E8FEB86659FD93))
    shift = np.column_stack([(h1 >> np.uint64(11)).astype(np.float64), (h2 >> np.uint64(11)).astype(np.float64)])
    shift *= 1.0 / float(1 << 53)
    return np.mod(pattern[None, :, :] + shift[:, None, :], 1.0).reshape(-1, 2)


def progressive_lens_samples(pixel_id, sample, seed):
    """(n, 2) uniforms for the lens of samples `sample` (n,) of absolute pixels `pixel_id` (n,):
    a hash of (seed, pixel, sample index), for adaptive sampling, whose passes add samples of a
    pixel at any count. Independent of the pixel offsets' R2 sequence: the same low-discrepancy
    sequence on the lens, shifted, would tie each lens position to its pixel position."""
    with np.errstate(over='ignore'):
        key = (np.asarray(pixel_id, np.uint64) * np.uint64(0x9E3779B97F4A7C15)) \
            ^ (np.asarray(sample, np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)) \
            ^ np.uint64((int(seed) * 0x2545F4914F6CDD1D) % (1 << 64))
    h1 = _mix(key ^ np.uint64(0x1E45))
    h2 = _mix(h1 ^ np.uint64(0xD6E8FEB86659FD93))
    return np.column_stack([(h1 >> np.uint64(11)).astype(np.float64),
                            (h2 >> np.uint64(11)).astype(np.float64)]) * (1.0 / float(1 << 53))
