"""Samplers and frames shared by export, indirect light and the camera (numpy, no bpy)."""
import numpy as np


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
