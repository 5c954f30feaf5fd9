"""The scene's emitters as they are, for the stochastic lightcut and emitter-reference
integrators (issue 13): one emitter per Blender point light (a sphere when it has a radius),
spot, area light (rectangle or ellipse), sun (a cone of directions), emissive triangle (per
emitting side) and region of the world map, as arrays for `lightcuts_core.Emitters`.
Nothing is turned into points here: the core samples each emitter per shading point.

Units as Cycles (and export/lights.py): a point light of power P has intensity P / (4 pi)
W/sr; a sphere light of radius r the radiance I / (pi r^2); an area light of area A the
radiance P / (pi A) (P / pi without Normalize); a sun its strength as irradiance at normal
incidence; colour, temperature and 2^exposure multiply.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from .. import compat
from .emission import oriented_geometric_normals
from .lights import MAX_INTENSITY, _light_problem, light_color, spot_parameters

POINT, SPHERE, RECT, ELLIPSE, TRIANGLE, SUN, VPL, SOFT_SPHERE = 0, 1, 2, 3, 4, 5, 7, 8
NO_SPOT_COS, NO_SPOT_SMOOTH = -2.0, 1.0

#: Pixels per side of a world-map region (a light-tree leaf); regions are sampled by pixel.
ENV_TILE = 16


@dataclass
class EmitterExport:
    """Emitters in the layout of `lightcuts_core.Emitters` (one row per emitter)."""
    shape: np.ndarray  # (n,) uint8
    position: np.ndarray  # (n, 3) float32: point, centre, or unit direction towards a sun
    normal: np.ndarray  # (n, 3) float32: emission normal or spot axis
    radiance: np.ndarray  # (n, 3) float32: radiance (intensity for points and VPLs, irradiance for suns)
    p: np.ndarray  # (n, 3, 3) float32: rectangle corner and edges, ellipse semi-axes, triangle vertices
    scalar: np.ndarray  # (n,) float32: sphere radius, cosine of a sun's angular radius
    spot_cos_half: np.ndarray  # (n,) float32
    spot_smooth_inv: np.ndarray  # (n,) float32
    cast_shadow: np.ndarray  # (n,) bool
    group: np.ndarray  # (n,) uint8: 0 direct, 1 indirect (VPLs)
    contact: np.ndarray  # (n,) bool: a Blender light, which may lie on geometry not its own (contact.py)
    uv: np.ndarray  # (n, 3, 2) float32 (triangles)
    texture: np.ndarray  # (n,) int32 into `textures`, -1 none
    source: np.ndarray  # (n,) int32 into source_names
    source_names: list = field(default_factory=list)
    textures: list = field(default_factory=list)  # textures.Texture of emissive triangles
    counts: dict = field(default_factory=dict)  # Blender light type -> (sources, emitters)
    warnings: list = field(default_factory=list)
    env: np.ndarray = None  # (h, w, 3) float32 equirectangular radiance, row 0 = top, or None
    env_azimuth: float = 0.0  # radians the map is turned about +Z (world.WorldExport.azimuth)

    def __len__(self):
        return len(self.shape)

    def source_name(self, i):
        return self.source_names[int(self.source[i])] if 0 <= i < len(self.source) else f"emitter {i}"

    def core(self, core, touching=None):
        """The `lightcuts_core.Emitters` of these (env regions are appended by the core)."""
        # sRGB-encoded texels go as they are, decoded after interpolation as Cycles does (textures.py).
        tex = [(np.ascontiguousarray(t.pixels if t.encoded is None else t.encoded, np.float32), t.interpolation,
                t.extension, t.encoded is not None) for t in self.textures]
        env = None if self.env is None else np.ascontiguousarray(self.env, np.float32)
        kw = {} if touching is None else {"touching": np.ascontiguousarray(touching, bool)}
        return core.Emitters(self.shape, self.position, self.normal, self.radiance, self.p, self.scalar,
                             self.spot_cos_half, self.spot_smooth_inv, self.cast_shadow, group=self.group,
                             uv=self.uv, texture=self.texture, textures=tex, env=env, env_tile=ENV_TILE,
                             env_azimuth=float(self.env_azimuth), **kw)


class _Rows:
    """Row-wise builder of an EmitterExport."""

    def __init__(self):
        self.rows = []
        self.names = []
        self.counts = {}
        self.warnings = []

    def add(self, shape, position, normal, radiance, p=None, scalar=0.0, spot=(NO_SPOT_COS, NO_SPOT_SMOOTH),
            shadow=True, contact=True, name="light", group=0):
        self.names.append(name)
        self.rows.append((shape, position, normal, radiance, p, scalar, spot, shadow, contact, group,
                          len(self.names) - 1))

    def count(self, kind, k=1):
        s, n = self.counts.get(kind, (0, 0))
        self.counts[kind] = (s + 1, n + k)

    def finish(self):
        n = len(self.rows)
        out = empty()
        out.counts, out.warnings, out.source_names = self.counts, self.warnings, self.names
        if not n:
            return out
        col = lambda k, dt: np.array([r[k] for r in self.rows], dt)  # noqa: E731
        p = np.zeros((n, 3, 3), np.float32)
        for i, r in enumerate(self.rows):
            if r[4] is not None:
                p[i] = r[4]
        rad = np.asarray([r[3] for r in self.rows], np.float64)
        if not (rad <= MAX_INTENSITY).all():
            self.warnings.append(f"{int((rad > MAX_INTENSITY).any(1).sum())} emitter(s) brighter than "
                                 f"{MAX_INTENSITY:.0e} saturated at it (float32 range)")
            rad = np.minimum(rad, MAX_INTENSITY)
        out.shape, out.position, out.normal = col(0, np.uint8), col(1, np.float32), col(2, np.float32)
        out.radiance, out.p, out.scalar = rad.astype(np.float32), p, col(5, np.float32)
        out.spot_cos_half = np.array([r[6][0] for r in self.rows], np.float32)
        out.spot_smooth_inv = np.array([r[6][1] for r in self.rows], np.float32)
        out.cast_shadow, out.contact, out.group = col(7, bool), col(8, bool), col(9, np.uint8)
        out.source = col(10, np.int32)
        out.uv, out.texture = np.zeros((n, 3, 2), np.float32), np.full(n, -1, np.int32)
        return out


def empty():
    z3 = np.zeros((0, 3), np.float32)
    return EmitterExport(np.zeros(0, np.uint8), z3, z3.copy(), z3.copy(), np.zeros((0, 3, 3), np.float32),
                         np.zeros(0, np.float32), np.zeros(0, np.float32), np.zeros(0, np.float32), np.zeros(0, bool),
                         np.zeros(0, np.uint8), np.zeros(0, bool), np.zeros((0, 3, 2), np.float32),
                         np.zeros(0, np.int32), np.zeros(0, np.int32))


def concatenate(parts):
    """One EmitterExport from several (Blender lights, emissive meshes, world, VPLs)."""
    parts = [p for p in parts if p is not None]
    if not parts:
        return empty()
    cat = lambda name: np.ascontiguousarray(np.concatenate([getattr(p, name) for p in parts]))  # noqa: E731
    out = EmitterExport(*(cat(k) for k in ("shape", "position", "normal", "radiance", "p", "scalar", "spot_cos_half",
                                          "spot_smooth_inv", "cast_shadow", "group", "contact", "uv", "texture",
                                          "source")))
    names, textures, src, tex = [], [], [], []
    for p in parts:
        src.append(p.source + len(names))
        tex.append(np.where(p.texture >= 0, p.texture + len(textures), -1))
        names += p.source_names
        textures += p.textures
        for k, (s, n) in p.counts.items():
            s0, n0 = out.counts.get(k, (0, 0))
            out.counts[k] = (s0 + s, n0 + n)
        out.warnings += p.warnings
    out.source = np.concatenate(src).astype(np.int32)
    out.texture = np.concatenate(tex).astype(np.int32)
    out.source_names, out.textures = names, textures
    envs = [p for p in parts if p.env is not None]
    if envs:
        out.env, out.env_azimuth = envs[0].env, envs[0].env_azimuth
    return out


def blender_lights(depsgraph):
    """Every Blender light of the evaluated depsgraph as one emitter."""
    b = _Rows()
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != 'LIGHT' or not obj.visible_diffuse:  # Cycles: hidden from diffuse rays, no light
            continue
        light = obj.data
        if light.type in {'POINT', 'SPOT'} and light.shadow_soft_size <= 0 and _add_point(b, obj, light, inst):
            continue
        m = np.array(inst.matrix_world, np.float64)
        reason = _light_problem(obj, light, m)
        if reason:
            b.warnings.append(f"light '{obj.name}': {reason}; skipped")
            continue
        name = f"light '{obj.name}'"
        pos = m[:3, 3]
        col = light_color(light)
        shadow = bool(light.use_shadow) and bool(obj.visible_shadow)
        if light.type in {'POINT', 'SPOT'}:
            intensity = light.energy * col / (4.0 * math.pi)
            spot = spot_parameters(light) if light.type == 'SPOT' else (NO_SPOT_COS, NO_SPOT_SMOOTH)
            axis = -m[:3, 2] / np.linalg.norm(m[:3, 2]) if light.type == 'SPOT' else np.array([0.0, 0.0, -1.0])
            r = float(light.shadow_soft_size)
            if r > 0:
                # Soft Falloff (Blender 4.0+, on by default): Cycles renders a disk facing the point.
                shape = SOFT_SPHERE if getattr(light, "use_soft_falloff", True) else SPHERE
                b.add(shape, pos, axis, intensity / (math.pi * r * r), scalar=r, spot=spot, shadow=shadow, name=name)
            else:
                b.add(POINT, pos, axis, intensity, spot=spot, shadow=shadow, name=name)
        elif light.type == 'AREA':
            sx = light.size
            sy = light.size_y if light.shape in {'RECTANGLE', 'ELLIPSE'} else light.size
            ex, ey = m[:3, 0] * sx, m[:3, 1] * sy
            normal = -m[:3, 2] / np.linalg.norm(m[:3, 2])
            disk = light.shape in {'DISK', 'ELLIPSE'}
            area = (math.pi / 4.0 if disk else 1.0) * float(np.linalg.norm(np.cross(ex, ey)))
            if area <= 0.0 or light.energy == 0.0:
                continue
            radiance = light.energy * col / (math.pi * (area if compat.area_light_normalize(light) else 1.0))
            if disk:
                b.add(ELLIPSE, pos, normal, radiance, p=[pos, ex / 2, ey / 2], shadow=shadow, name=name)
            else:
                b.add(RECT, pos, normal, radiance, p=[pos - ex / 2 - ey / 2, ex, ey], shadow=shadow, name=name)
            if getattr(light, "spread", math.pi) < math.pi - 1e-4:
                b.warnings.append(f"light '{obj.name}': area spread below 180 degrees is rendered as 180")
        elif light.type == 'SUN':
            toward = m[:3, 2] / np.linalg.norm(m[:3, 2])
            b.add(SUN, toward, (0.0, 0.0, 0.0), light.energy * col, scalar=math.cos(light.angle / 2.0),
                  shadow=shadow, contact=False, name=name)
        else:
            b.warnings.append(f"light '{obj.name}': type {light.type} is not supported")
            continue
        b.count(light.type)
    return b.finish()


def _add_point(b, obj, light, inst):
    """A point or spot light without a radius added as `blender_lights` adds it, with the values
    computed in the same order (so bit for bit the same) but from attribute reads only: scenes
    have thousands of these, and the full path's matrix copy and checks cost 40 us each (0.35 s
    of the viewport's first sync of 10,000 lights). False when a value is not finite or a spot
    has no direction: the full path then says why."""
    mw = inst.matrix_world
    energy, c = light.energy, light.color
    t = mw.translation
    # The determinant is not finite when any entry is not (each appears in one of its products).
    if not (math.isfinite(mw.determinant() + t[0] + t[1] + t[2] + energy + c[0] + c[1] + c[2]) and energy >= 0.0):
        return False
    if light.type == 'SPOT':
        z = np.array(mw.col[2][:3], np.float64)
        length = np.linalg.norm(z)
        if length <= 1e-30:
            return False
        axis, spot = -z / length, spot_parameters(light)
    else:
        axis, spot = _DOWN, (NO_SPOT_COS, NO_SPOT_SMOOTH)
    # light_color(light) and energy * colour / (4 pi), element by element.
    scale = 2.0 ** compat.light_exposure(light)
    if getattr(light, "use_temperature", False):
        tc = light.temperature_color
        col = (c[0] * tc[0] * scale, c[1] * tc[1] * scale, c[2] * tc[2] * scale)
    else:
        col = (c[0] * scale, c[1] * scale, c[2] * scale)
    four_pi = 4.0 * math.pi
    intensity = (energy * col[0] / four_pi, energy * col[1] / four_pi, energy * col[2] / four_pi)
    b.add(POINT, (t[0], t[1], t[2]), axis, intensity, spot=spot,
          shadow=bool(light.use_shadow) and bool(obj.visible_shadow), name=f"light '{obj.name}'")
    b.count(light.type)
    return True


_DOWN = np.array([0.0, 0.0, -1.0])


def mesh_emitters(mesh):
    """Every emitting triangle (of objects that light diffuse surfaces), one emitter per side
    it emits from; textured emission keeps its texture and UVs (the core samples it)."""
    if len(mesh.emission) == 0 or len(mesh.triangles) == 0:
        return empty()
    emits = mesh.emission.max(1) > 0
    cand = np.flatnonzero(emits[mesh.material] & mesh.lights_diffuse)
    if not len(cand):
        return empty()
    ng, area, (v0, v1, v2) = oriented_geometric_normals(mesh, cand)
    keep = area > 0
    cand, ng, v0, v1, v2 = cand[keep], ng[keep], v0[keep], v1[keep], v2[keep]
    mats = mesh.material[cand]
    # Both sides emit (Cycles' emission sampling only chooses what it samples): one emitter
    # per side.
    idx = np.concatenate([np.arange(len(cand)), np.arange(len(cand))])
    sign = np.concatenate([np.ones(len(cand)), -np.ones(len(cand))])
    n = len(idx)
    out = empty()
    if not n:
        return out
    verts = np.stack([v0, v1, v2], 1)[idx]
    # A back-facing emitter has the opposite normal and the reverse winding (one-sided shapes
    # emit on their normal's side).
    verts[sign < 0] = verts[sign < 0][:, [0, 2, 1]]
    uvs = mesh.uvs[cand][idx]
    uvs[sign < 0] = uvs[sign < 0][:, [0, 2, 1]]
    tex_of_mat = {}
    textures = []
    for m, info in enumerate(mesh.materials):
        if info.emission_texture is not None:
            tex_of_mat[m] = len(textures)
            textures.append(info.emission_texture)
    out.shape = np.full(n, TRIANGLE, np.uint8)
    out.position = np.ascontiguousarray(verts.mean(1), np.float32)
    out.normal = np.ascontiguousarray(ng[idx] * sign[:, None], np.float32)
    out.radiance = np.ascontiguousarray(np.minimum(mesh.emission[mats[idx]], MAX_INTENSITY), np.float32)
    out.p = np.ascontiguousarray(verts, np.float32)
    out.scalar = np.zeros(n, np.float32)
    out.spot_cos_half = np.full(n, NO_SPOT_COS, np.float32)
    out.spot_smooth_inv = np.full(n, NO_SPOT_SMOOTH, np.float32)
    out.cast_shadow = np.ones(n, bool)
    out.group = np.zeros(n, np.uint8)
    out.contact = np.zeros(n, bool)  # they lie on their own triangles
    out.uv = np.ascontiguousarray(uvs, np.float32)
    out.texture = np.array([tex_of_mat.get(int(m), -1) for m in mats[idx]], np.int32)
    out.source = mats[idx].astype(np.int32)
    out.source_names = [f"emissive material '{name}'" for name in mesh.material_names]
    out.textures = textures
    out.counts = {'EMISSIVE_MESH': (int(len(np.unique(mats))), n)}
    return out


#: Resolution of the map standing for a constant world (every region the same radiance).
_CONSTANT_MAP = (32, 64)


def world_emitters(world):
    """The world (export.world.WorldExport) as environment regions (the core splits the map
    into them) and, for a baked hot spot (a sun disc), its zoomed render's pixels as
    directions: the disc is far smaller than a map pixel."""
    out = empty()
    if world is None or world.kind == 'BLACK':
        return out
    name = f"world '{world.name}'" if getattr(world, "name", "") else "the world"
    if world.kind == 'CONSTANT':
        out.env = np.broadcast_to(np.asarray(world.constant, np.float32), _CONSTANT_MAP + (3,)).copy()
        out.counts = {'WORLD': (1, 0)}
        out.source_names = [name]
        return out
    # A baked map holds tiny negative values (-9e-6 measured on hdri_objects: the bake's
    # pixel filter); median_cut clamps them too, negative light is no light.
    env = np.maximum(np.nan_to_num(np.asarray(world.env_map, np.float32), nan=0.0, posinf=0.0), 0.0)
    b = _Rows()
    patch = getattr(world, "patch", None)
    if patch is not None:
        from .world import pixel_directions
        dirs, _ = pixel_directions(*env.shape[:2], world.azimuth)
        env = np.where(patch.covers(dirs)[..., None], 0.0, env).astype(np.float32)
        pdirs, pomega = patch.directions_and_solid_angles()
        irr = patch.radiance * pomega[..., None]
        lit = irr.sum(-1) > 0
        # Each pixel of the zoomed disc is a sun of the pixel's own solid angle, not a delta
        # direction: a glossy reflection's BSDF samples must be able to find the disc (issue 14).
        # Below f32's resolution of cos near 1 the cone falls back to the smallest one above 0.
        one_below = float(np.nextafter(np.float32(1.0), np.float32(0.0)))
        for d, e, om in zip(pdirs[lit], irr[lit], pomega[lit]):
            cos_half = min(float(np.float32(1.0 - float(om) / (2.0 * math.pi))), one_below)
            b.add(SUN, d, (0.0, 0.0, 0.0), e, scalar=cos_half, contact=False, name=name)
    out = b.finish()
    out.env = np.ascontiguousarray(env)
    out.env_azimuth = float(world.azimuth)
    out.counts = {'WORLD': (1, len(out))}
    out.source_names = out.source_names or [name]
    return out


def contact_probes(ex):
    """(points (k, 3), owner (k,)): where to test whether an emitter lies on geometry that is
    not its own (contact.py): a point light's position, a rectangle's or ellipse's centre and
    corners (or axis ends). Spheres are sampled off their centre, so geometry through them
    occludes their samples as it should; suns and regions are at infinity."""
    pts, own = [], []
    for i in np.flatnonzero(ex.contact):
        k = ex.shape[i]
        if k == POINT:
            q = [ex.position[i]]
        elif k == RECT:
            c, a, b = ex.p[i]
            q = [c + 0.5 * a + 0.5 * b, c, c + a, c + b, c + a + b]
        elif k == ELLIPSE:
            c, a, b = ex.position[i], ex.p[i][1], ex.p[i][2]
            q = [c, c + a, c - a, c + b, c - b]
        else:
            continue
        pts += q
        own += [i] * len(q)
    return np.asarray(pts, np.float64).reshape(-1, 3), np.asarray(own, np.int64)


def vpl_emitters(vpls):
    """The VPLs of indirect.generate_vpls (oriented point lights of the indirect group)."""
    lx = vpls.lights
    n = len(lx)
    out = empty()
    if not n:
        return out
    out.shape = np.full(n, VPL, np.uint8)
    out.position, out.normal, out.radiance = lx.position, lx.normal, lx.intensity
    out.p = np.zeros((n, 3, 3), np.float32)
    out.scalar = np.zeros(n, np.float32)
    out.spot_cos_half = np.full(n, NO_SPOT_COS, np.float32)
    out.spot_smooth_inv = np.full(n, NO_SPOT_SMOOTH, np.float32)
    out.cast_shadow = np.ones(n, bool)
    out.group = np.ones(n, np.uint8)
    out.contact = np.zeros(n, bool)
    out.uv = np.zeros((n, 3, 2), np.float32)
    out.texture = np.full(n, -1, np.int32)
    out.source = np.zeros(n, np.int32)
    out.source_names = ["indirect light (VPLs)"]
    out.counts = {'VPL': (vpls.paths, n)}
    return out
