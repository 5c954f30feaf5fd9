"""Emissive meshes -> oriented point lights (Walter et al. 2005: area lights become
oriented point lights), sampled in proportion to emitted power per triangle.

Sampling is stratified over the power CDF of the triangles (systematic sampling: one
random offset, then evenly spaced) and uniform inside each triangle, deterministic from
the seed. Each sample is an unbiased estimate of the emitter's contribution: a light of
intensity `L(x) / (N pdf_area(x))` along the surface normal (one per side: Cycles' surfaces
emit on both sides)."""
import math

import numpy as np

from ..surface import emission_textured
from .lights import NO_SPOT_COS, NO_SPOT_SMOOTH, ORIENTED, LightExport


def oriented_geometric_normals(mesh, tri_index):
    """Unit geometric normals of triangles, oriented like Blender's (by the corner normals,
    which stay outward under mirroring transforms)."""
    t = mesh.triangles[tri_index]
    v0, v1, v2 = (mesh.vertices[t[:, k]].astype(np.float64) for k in range(3))
    ng = np.cross(v1 - v0, v2 - v0)
    area2 = np.linalg.norm(ng, axis=1)
    ng /= np.maximum(area2, 1e-300)[:, None]
    flip = np.sum(ng * mesh.corner_normals[tri_index].sum(1), axis=1) < 0
    ng[flip] *= -1.0
    return ng, 0.5 * area2, (v0, v1, v2)


def triangle_emission(mesh, tri_index, uv=None):
    """Emitted radiance per triangle (at `uv` (n,2) when given, else at the centroid UV)."""
    where = uv if uv is not None else mesh.uvs[tri_index].mean(1)
    return emission_textured(mesh, mesh.material[tri_index], where)


def emissive_lights(mesh, n_points, seed=0):
    """All emitting triangles (whose objects light diffuse surfaces) as oriented lights."""
    if len(mesh.emission) == 0 or len(mesh.triangles) == 0:
        return LightExport.empty()
    emits_mat = mesh.emission.max(1) > 0
    cand = np.flatnonzero(emits_mat[mesh.material] & mesh.lights_diffuse)
    if len(cand) == 0:
        return LightExport.empty()
    ng, area, (v0, v1, v2) = oriented_geometric_normals(mesh, cand)
    em = triangle_emission(mesh, cand)
    power = 2.0 * math.pi * area * em.sum(1)  # both sides
    keep = power > 0
    if not keep.any():
        return LightExport.empty()
    cand, ng, area, em, power = cand[keep], ng[keep], area[keep], em[keep], power[keep]
    v0, v1, v2 = v0[keep], v1[keep], v2[keep]
    n = max(1, int(n_points))
    rng = np.random.default_rng([seed, 0xE1])
    cdf = np.cumsum(power)
    total = cdf[-1]
    u = (np.arange(n) + rng.random()) / n * total
    t = np.minimum(np.searchsorted(cdf, u, side='right'), len(cdf) - 1)
    # Uniform point in the triangle (sqrt warp of two uniforms).
    r1, r2 = rng.random(n), rng.random(n)
    s1 = np.sqrt(r1)
    b0, b1, b2 = 1.0 - s1, s1 * (1.0 - r2), s1 * r2
    pos = b0[:, None] * v0[t] + b1[:, None] * v1[t] + b2[:, None] * v2[t]
    uvs = mesh.uvs[cand[t]]
    uv = b0[:, None] * uvs[:, 0] + b1[:, None] * uvs[:, 1] + b2[:, None] * uvs[:, 2]
    radiance = triangle_emission(mesh, cand[t], uv)
    pdf_area = (power[t] / total) / area[t]
    intensity = radiance / (n * pdf_area)[:, None]
    normal = ng[t]
    # One light per side of the sample.
    pos_all = np.concatenate([pos, pos])
    nrm_all = np.concatenate([normal, -normal])
    int_all = np.concatenate([intensity, intensity])
    m = len(pos_all)
    return LightExport(
        kind=np.full(m, ORIENTED, np.uint8),
        position=np.ascontiguousarray(pos_all, np.float32),
        normal=np.ascontiguousarray(nrm_all, np.float32),
        intensity=np.ascontiguousarray(int_all, np.float32),
        spot_cos_half=np.full(m, NO_SPOT_COS, np.float32),
        spot_smooth_inv=np.full(m, NO_SPOT_SMOOTH, np.float32),
        cast_shadow=np.ones(m, bool),
        counts={'EMISSIVE_MESH': (int(len(np.unique(mesh.material[cand]))), m)},
        warnings=[],
        source=np.tile(mesh.material[cand[t]], 2).astype(np.int32),
        source_names=[f"emissive material '{name}'" for name in mesh.material_names],
    )
