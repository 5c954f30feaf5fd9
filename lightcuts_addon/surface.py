"""What a ray sees where it hits the scene: position, normals, the material's reflectance and
emission with their textures. One function for eye rays, corner rays and photons, so that
they all agree (no bpy: the per-ray geometry is the core's, the materials numpy's)."""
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


def hit_surface(mesh, prim, u, v, d, threads=0):
    """The surface at hits `prim` (triangle ids), barycentrics (u, v), of rays with unit
    directions d (k, 3) (the float32 rays Embree traced).

    Surfaces are two-sided as in Cycles: both normals face the ray's origin. A shading normal
    that ends up below the geometric side (strong smoothing of a coarse mesh, a flipped
    custom normal) would light the surface from inside: the geometric normal replaces it.
    The per-ray geometry runs in the core (`lightcuts_core.surface_hits`, on `threads`
    threads, 0 = all); normal and bump maps bend the shading normal further here
    (shading_normals.py)."""
    from .errors import core_module  # the core, or a RenderError saying why it cannot load
    c32 = lambda a, t=np.float32: np.ascontiguousarray(a, t)  # noqa: E731
    textured = bool(_textured(mesh)) and len(prim) > 0
    pos, ng, ns, front, flip, uv = core_module().surface_hits(
        c32(mesh.vertices), c32(mesh.triangles, np.int32), c32(mesh.corner_normals), c32(prim, np.int64),
        c32(u), c32(v), c32(d), uvs=c32(mesh.uvs) if textured else None, threads=int(threads))
    mat = mesh.material[prim]
    smooth = None
    if _bent(mesh) and len(prim):
        from . import shading_normals
        d = np.asarray(d, np.float64)
        uu, vv = np.asarray(u, np.float64)[:, None], np.asarray(v, np.float64)[:, None]
        smooth = ns
        # Bent on the side Blender's normal points to (flip-symmetric), then flipped with it.
        sign = np.where(flip, -1.0, 1.0)[:, None]
        ns = shading_normals.perturbed(mesh, prim, np.column_stack([1.0 - uu - vv, uu, vv]), uv, ns * sign) * sign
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
