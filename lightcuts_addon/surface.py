"""What a ray sees where it hits the scene: position, normals, the material's reflectance and
emission with their textures. One function for eye rays, corner rays and photons, so that
they all agree (numpy, no bpy)."""
from dataclasses import dataclass

import numpy as np

#: Material kinds of the core (export/materials.py): 0 diffuse, 1 principled, 2 glossy.
_DIFFUSE, _PRINCIPLED = 0, 1


@dataclass
class Surface:
    """Hit points of k rays (every array has k rows)."""
    position: np.ndarray  # (k, 3) float64, barycentric (more accurate than o + t d far away)
    geom_normal: np.ndarray  # (k, 3) float64 unit, facing where the ray came from
    normal: np.ndarray  # (k, 3) float64 unit shading normal, on the geometric normal's side
    material: np.ndarray  # (k,) int32 index into the mesh's materials
    uv: np.ndarray  # (k, 2) float64 UV on the active map, or None when no material is textured
    front: np.ndarray  # (k,) bool: the ray hit the side Blender's normal points to
    #: (k, 3) the shading normal before normal and bump maps, where `normal` is bent by one (the
    #: core's terminator test, shading_normals.py); None when no material has one.
    smooth_normal: np.ndarray = None


def _textured(mesh):
    return [m for m, info in enumerate(mesh.materials)
            if info.albedo_texture is not None or info.emission_texture is not None or _chain(info) is not None]


def _chain(info):
    """The material's NormalChain (export/normals.py), or None."""
    return getattr(info, "normal", None)


def _bent(mesh):
    return any(_chain(info) is not None for info in mesh.materials)


def hit_surface(mesh, prim, u, v, d):
    """The surface at hits `prim` (triangle ids), barycentrics (u, v), of rays with unit
    directions d (k, 3).

    Surfaces are two-sided as in Cycles: both normals face the ray's origin. A shading normal
    that ends up below the geometric side (strong smoothing of a coarse mesh, a flipped
    custom normal) would light the surface from inside: the geometric normal replaces it.
    Normal and bump maps bend it further (shading_normals.py)."""
    tri = mesh.triangles[prim]
    v0, v1, v2 = (mesh.vertices[tri[:, k]].astype(np.float64) for k in range(3))
    uu, vv = u[:, None].astype(np.float64), v[:, None].astype(np.float64)
    ww = 1.0 - uu - vv
    pos = ww * v0 + uu * v1 + vv * v2
    ng = np.cross(v1 - v0, v2 - v0)
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-300)
    cn = mesh.corner_normals[prim].astype(np.float64)
    ns = ww * cn[:, 0] + uu * cn[:, 1] + vv * cn[:, 2]
    nlen = np.linalg.norm(ns, axis=1, keepdims=True)
    ns = np.where(nlen > 1e-12, ns / np.maximum(nlen, 1e-300), ng)
    d = np.asarray(d, np.float64)
    front = np.sum(cn.sum(1) * d, axis=1) < 0
    flip = np.sum(ng * d, axis=1) > 0
    ng[flip] *= -1.0
    ns[flip] *= -1.0
    bad = np.sum(ns * ng, axis=1) <= 1e-6
    ns[bad] = ng[bad]
    mat = mesh.material[prim]
    uv = None
    if _textured(mesh) and len(prim):
        tuv = mesh.uvs[prim].astype(np.float64)
        uv = ww * tuv[:, 0] + uu * tuv[:, 1] + vv * tuv[:, 2]
    smooth = None
    if _bent(mesh) and len(prim):
        from . import shading_normals  # only for bent normals: this module stays loadable on its own (tests)
        smooth = ns
        # Bent on the side Blender's normal points to (flip-symmetric), then flipped with it.
        sign = np.where(flip, -1.0, 1.0)[:, None]
        ns = shading_normals.perturbed(mesh, prim, np.column_stack([ww, uu, vv]), uv, ns * sign) * sign
        glossy = np.array([_chain(info) is not None and info.kind != _DIFFUSE for info in mesh.materials])[mat]
        if glossy.any():
            ns[glossy] = shading_normals.valid_specular(ng[glossy], -d[glossy], ns[glossy])
    return Surface(pos, ng, ns, mat, uv, front, smooth)


def reflectance(mesh, s):
    """(albedo (k, 3) float64, base colour (k, 3) float64 or None): the diffuse reflectance
    (base colour x (1 - metallic), textured) and, for glossy materials, their textured base
    colour (the first three material parameters)."""
    k = len(s.material)
    albedo = mesh.albedo[s.material].astype(np.float64) if len(mesh.albedo) else np.zeros((k, 3))
    base = None
    for m in _textured(mesh):
        info = mesh.materials[m]
        if info.albedo_texture is None:
            continue
        sel = s.material == m
        if not sel.any():
            continue
        tex = np.clip(info.albedo_texture.sample(s.uv[sel]), 0.0, 1.0)
        if info.kind == _DIFFUSE:
            albedo[sel] = tex
            continue
        if base is None:
            base = np.full((k, 3), np.nan)
        base[sel] = tex
        metallic = info.params[3] if info.kind == _PRINCIPLED else 1.0
        albedo[sel] = tex * (1.0 - metallic)
    return np.clip(albedo, 0.0, 1.0), base


def material_arrays(mesh, s, d, base=None):
    """The core's per-point material arrays (view (k, 3), kind (k,), params (k, N)[, smooth
    normal (k, 3)]) or None when every material is diffuse and no normal is bent. `base`:
    textured base colours from `reflectance`."""
    bent = s.smooth_normal is not None
    if not (len(mesh.material_kind) and mesh.material_kind.max() > 0) and not bent:
        return None
    params = mesh.material_params[s.material].copy()
    if base is not None:
        sel = ~np.isnan(base[:, 0])
        params[sel, :3] = base[sel]
    out = (np.ascontiguousarray(-np.asarray(d), np.float32), mesh.material_kind[s.material].copy(), params)
    return out + (np.ascontiguousarray(s.smooth_normal, np.float32),) if bent else out


def core_material_kwargs(material):
    """ShadingInput keyword arguments of `material_arrays`' tuple (or {} for None)."""
    if material is None:
        return {}
    kw = dict(view=material[0], material_kind=material[1], material_params=material[2])
    if len(material) > 3:
        kw["smooth_normal"] = material[3]
    return kw


def emission_textured(mesh, mats, uv):
    """Emitted radiance (k, 3) of materials `mats` at UVs `uv` (None: untextured), before the
    emitting side is taken into account."""
    em = mesh.emission[mats].astype(np.float64)
    for m, info in enumerate(mesh.materials):
        if info.emission_texture is None:
            continue
        sel = mats == m
        if sel.any():
            em[sel] *= info.emission_texture.sample(uv[sel])
    return em


def emitted(mesh, s):
    """Radiance (k, 3) float32 emitted towards the ray by the surface (emission seen directly;
    both sides emit, as in Cycles)."""
    k = len(s.material)
    if not (len(mesh.emission) and mesh.emission.max() > 0):
        return np.zeros((k, 3), np.float32)
    return emission_textured(mesh, s.material, s.uv).astype(np.float32)
