"""Samplers and frames (numpy, no bpy), shared by the camera, the light export, the world and
indirect light. Every sampler is deterministic given its seed or generator.

- sub-pixel positions (`stratified_offsets`) and jittered grids (`jittered_grid`);
- points on shapes: `concentric_disk`; directions: `fibonacci_sphere`, `sphere_directions`,
  `cosine_directions`, `cone_directions`;
- low discrepancy: the R2 sequence (`r2`);
- frames: `orthonormal_frames` (vectorised).
"""
import math

import numpy as np

#: R2 sequence constants (Roberts 2018): powers of the reciprocal of the plastic number.
_G = 1.32471795724474602596
_R2 = np.array([1.0 / _G, 1.0 / (_G * _G)])


def orthonormal_frames(n):
    """Unit tangents (t, b) completing unit vectors n (k, 3) to right-handed frames
    (Duff et al. 2017, "Building an Orthonormal Basis, Revisited": no branch on n = +-Z)."""
    n = np.asarray(n, np.float64)
    s = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.column_stack([1.0 + s * n[:, 0] ** 2 * a, s * b, -s * n[:, 0]])
    bb = np.column_stack([b, s + n[:, 1] ** 2 * a, -n[:, 1]])
    return t, bb


def jittered_grid(n, rng, nx):
    """n jittered samples in [0,1)^2 on a grid of `nx` columns (rows as needed), filled row by
    row: one uniform point per cell."""
    ny = int(math.ceil(n / nx))
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    cells = np.column_stack([ix.ravel(), iy.ravel()])[:n]
    return (cells + rng.random((n, 2))) / np.array([nx, ny])


def stratified_square(n, rng):
    """n jittered samples in [0,1)^2 on a near-square grid (round(sqrt(n)) columns)."""
    return jittered_grid(n, rng, max(1, int(round(math.sqrt(n)))))


def stratified_offsets(spp, seed):
    """`spp` sub-pixel positions in [0,1)^2: jittered strata of a ceil(sqrt(spp)) grid,
    deterministic from the seed and the same for every pixel. spp == 1 is the pixel centre
    (point sampling, comparable with Cycles at filter_width ~ 0)."""
    if spp <= 1:
        return np.array([[0.5, 0.5]])
    return jittered_grid(spp, np.random.default_rng(seed), int(np.ceil(np.sqrt(spp))))


def concentric_disk(uv):
    """Shirley-Chiu concentric map of [0,1)^2 to the unit disk: keeps strata compact."""
    a = 2.0 * uv - 1.0
    x, y = a[:, 0], a[:, 1]
    r = np.where(np.abs(x) > np.abs(y), x, y)
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.where(np.abs(x) > np.abs(y), (math.pi / 4) * (y / x), math.pi / 2 - (math.pi / 4) * (x / y))
    theta = np.nan_to_num(theta)
    return np.column_stack([r * np.cos(theta), r * np.sin(theta)])


def fibonacci_sphere(n):
    """n well-spread unit vectors (deterministic)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def sphere_directions(u):
    """Directions uniform on the unit sphere from u (k, 2) in [0,1)^2."""
    z = 1.0 - 2.0 * u[:, 0]
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * math.pi * u[:, 1]
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def cosine_directions(n, u):
    """Cosine-weighted directions around unit normals n (k, 3) from u (k, 2)."""
    r = np.sqrt(u[:, 0])
    phi = 2.0 * math.pi * u[:, 1]
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(np.maximum(0.0, 1.0 - u[:, 0]))
    t, b = orthonormal_frames(n)
    return t * x[:, None] + b * y[:, None] + n * z[:, None]


def cone_directions(axis, half_angle, n, rng):
    """n stratified directions uniform in solid angle in a cone around unit `axis` (3,)."""
    uv = stratified_square(n, rng)
    cos_t = 1.0 - uv[:, 0] * (1.0 - math.cos(half_angle))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    phi = 2.0 * math.pi * uv[:, 1]
    t, b = (f[0] for f in orthonormal_frames(np.asarray(axis, np.float64)[None, :]))
    d = (np.outer(sin_t * np.cos(phi), t) + np.outer(sin_t * np.sin(phi), b) + np.outer(cos_t, axis))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def r2(n, offset):
    """n points of the R2 low-discrepancy sequence in [0,1)^2, shifted by `offset` (2,)."""
    i = np.arange(1, n + 1, dtype=np.float64)[:, None]
    return np.mod(offset[None, :] + i * _R2[None, :], 1.0)
