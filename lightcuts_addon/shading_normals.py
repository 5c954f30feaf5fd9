"""Shading normals from normal maps and bump maps, per hit, as Cycles computes them (numpy, no
bpy; export/normals.py says what each material's Normal input is).

- Normal Map (tangent space, `svm_node_normal_map`): the texel's colour c gives
  `N = normalize(x T + y B + z N_s)`, (x, y, z) = 2c - 1, with the MikkTSpace tangent T and
  bitangent B interpolated over the triangle, then `normalize(N_s + strength (N - N_s))`.
- Bump (`svm_node_set_bump`): the height's surface gradient over the triangle, from the UV
  derivatives of the height texture (a central difference of 1/20 texel: the slope of its bilinear
  interpolant; Cycles differences the height over a tenth of a pixel, the same where a texel
  covers more than a tenth of a pixel) and the triangle's UV parametrisation:
  `N = normalize(|det| N_in - distance sign(det) grad)`, then blended with N_in by strength.
- Glossy materials: Cycles lifts a bent normal towards the geometric normal until the mirror
  direction of the view is just above the surface (`ensure_valid_specular_reflection`).
- The shadow terminator: a bent normal must not light the back of a surface. The core gets the
  smooth normal with every point and applies Cycles' `bump_shadowing_term` per light (shading.rs):
  no light from below the smooth surface, and for diffuse lobes the smooth falloff of a
  microsurface as rough as the bend.

Normals are computed on the side Blender's normal points to and flipped with the surface."""
import numpy as np

from .export.normals import BumpStep, NormalMapStep

#: Half the step of the height's central difference, in texels.
_DELTA_TEXELS = 0.05


def _unit(v, fallback):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-300), fallback)


def _normal_map(step, mesh, prim, bary, uv, n_in):
    tan, bit = mesh.corner_tangents, mesh.corner_bitangents
    if tan is None:
        return n_in
    t = np.einsum('kc,kcj->kj', bary, tan[prim].astype(np.float64))
    b = np.einsum('kc,kcj->kj', bary, bit[prim].astype(np.float64))
    nn = np.einsum('kc,kcj->kj', bary, mesh.corner_normals[prim].astype(np.float64))
    none = (np.abs(t).max(1) == 0)  # an object without tangents: the map is ignored (named at export)
    c = 2.0 * (step.texture.sample(uv).astype(np.float64) - 0.5)
    n = _unit(c[:, :1] * t + c[:, 1:2] * b + c[:, 2:3] * nn, n_in)
    if step.strength != 1.0:
        n = _unit(n_in + (n - n_in) * step.strength, n_in)
    n[none] = n_in[none]
    return n


def _height(texture, uv):
    return texture.sample(uv)[:, 0].astype(np.float64)


def _bump(step, mesh, prim, uv, n_in):
    h, w = step.texture.pixels.shape[:2]
    du, dv = _DELTA_TEXELS / w, _DELTA_TEXELS / h
    hu = (_height(step.texture, uv + [du, 0.0]) - _height(step.texture, uv - [du, 0.0])) / (2.0 * du)
    hv = (_height(step.texture, uv + [0.0, dv]) - _height(step.texture, uv - [0.0, dv])) / (2.0 * dv)
    tri = mesh.triangles[prim]
    p0, p1, p2 = (mesh.vertices[tri[:, j]].astype(np.float64) for j in range(3))
    tuv = mesh.uvs[prim].astype(np.float64)
    e1, e2 = p1 - p0, p2 - p0
    duv1, duv2 = tuv[:, 1] - tuv[:, 0], tuv[:, 2] - tuv[:, 0]
    # The height's change along each edge; the surface gradient from the two (Mikkelsen's bump
    # formulation, the one Cycles evaluates with the ray differentials as edges).
    hx = hu * duv1[:, 0] + hv * duv1[:, 1]
    hy = hu * duv2[:, 0] + hv * duv2[:, 1]
    rx = np.cross(e2, n_in)
    ry = np.cross(n_in, e1)
    det = np.sum(e1 * rx, axis=1)
    grad = hx[:, None] * rx + hy[:, None] * ry
    n = _unit(np.abs(det)[:, None] * n_in - step.distance * np.sign(det)[:, None] * grad, n_in)
    return _unit(step.strength * n + (1.0 - step.strength) * n_in, n_in)


def perturbed(mesh, prim, bary, uv, n_smooth):
    """Shading normals (k, 3) of hits on triangles `prim` (barycentrics `bary` (k, 3), UVs `uv`)
    with smooth normals `n_smooth` (unit, unflipped), each material's NormalChain applied."""
    out = n_smooth.copy()
    mats = mesh.material[prim]
    for m in np.unique(mats):
        chain = mesh.materials[m].normal
        if chain is None:
            continue
        sel = mats == m
        n = n_smooth[sel]
        for step in chain.steps:
            if isinstance(step, NormalMapStep):
                n = _normal_map(step, mesh, prim[sel], bary[sel], uv[sel], n)
            elif isinstance(step, BumpStep):
                n = _bump(step, mesh, prim[sel], uv[sel], n)
        out[sel] = n
    return out


def valid_specular(ng, wi, n):
    """Cycles' `ensure_valid_specular_reflection`: n lifted towards ng (both unit, facing the
    viewer) until the mirror direction of wi (towards the viewer) is just above the surface."""
    r = 2.0 * np.sum(n * wi, axis=1, keepdims=True) * n - wi
    iz = np.maximum(np.sum(wi * ng, axis=1), 0.0)
    thr = np.minimum(0.9 * iz, 0.01)
    bad = np.sum(ng * r, axis=1) < thr
    if not bad.any():
        return n
    ngb, wib, nb, izb, tb = ng[bad], wi[bad], n[bad], iz[bad], thr[bad]
    x = _unit(nb - np.sum(nb * ngb, axis=1, keepdims=True) * ngb, nb)
    ix = np.sum(wib * x, axis=1)
    a = ix * ix + izb * izb
    b = 2.0 * (a + izb * tb)
    c = (tb + izb) ** 2
    root = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
    a = np.maximum(a, 1e-30)
    nz2 = np.where(ix < 0, 0.25 * (b + root) / a, 0.25 * (b - root) / a)
    out = n.copy()
    out[bad] = np.sqrt(np.maximum(1.0 - nz2, 0.0))[:, None] * x + np.sqrt(np.maximum(nz2, 0.0))[:, None] * ngb
    return out
