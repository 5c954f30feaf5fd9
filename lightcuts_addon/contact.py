"""Lights that lie on geometry that is not their own: a point light on the pole vertex of a
sphere mesh, a disk light in the plane of a ceiling (issue 12).

Cycles' shadow rays end exactly at the light, and geometry passing through the light's
position is then (up to rounding) hit: Cycles renders such a light as blocked (measured: a
point light on a sphere's pole leaves 0.4% of its light, a disk light lying in a ceiling's
plane 11%). The engine's shadow rays stop just short of the light, which kept the light on,
so scenes with such lights rendered up to 30 times too bright. Lights found here get shadow
rays that reach just past them (core `PointLight::touching`), so that what they touch blocks
them as in Cycles, and the user is told once per light, with the object it touches.

Detection: short segments through each light point, along the three axes and the four
diagonals, of half-length `delta`: a surface within `delta` of the point crosses at least one
of them whatever its orientation (a segment parallel to a plane misses it, the others
cross). Numpy and the tracer only, no bpy.
"""
import numpy as np

#: Segment directions: the axes and the cube's diagonals (both senses are covered by each segment).
_DIRECTIONS = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]],
                       np.float64)
_DIRECTIONS /= np.linalg.norm(_DIRECTIONS, axis=1, keepdims=True)


def touching_geometry(tracer, points, delta):
    """(touching (n,) bool, triangle (n,) int64 hit or -1) for light positions `points` (n, 3):
    whether a triangle of `tracer` lies within `delta` of each point."""
    p = np.asarray(points, np.float64)
    n, k = len(p), len(_DIRECTIONS)
    if n == 0:
        return np.zeros(0, bool), np.zeros(0, np.int64)
    # Enough float32 room at the point's magnitude for the segment not to collapse.
    d = np.maximum(delta, 64.0 * np.finfo(np.float32).eps * np.abs(p).max(1))
    o = (p[:, None, :] - d[:, None, None] * _DIRECTIONS[None]).reshape(-1, 3)
    dirs = np.broadcast_to(_DIRECTIONS[None], (n, k, 3)).reshape(-1, 3)
    tfar = np.repeat(2.0 * d, k)
    prim, _u, _v, _t = tracer.intersect(np.ascontiguousarray(o, np.float32), np.ascontiguousarray(dirs, np.float32),
                                        np.ascontiguousarray(tfar, np.float32))
    prim = prim.reshape(n, k)
    hit = prim >= 0
    first = np.where(hit.any(1), prim[np.arange(n), hit.argmax(1)], -1)
    return hit.any(1), first
