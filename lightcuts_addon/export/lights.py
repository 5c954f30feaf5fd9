"""Blender lights -> point lights (arrays for `lightcuts_core.Lights`).

Units follow Cycles (checked by tests/test_cycles_lights.py against Cycles renders):
point/spot intensity P/(4 pi) W/sr; area radiance P/(pi A) (P/pi when "normalize" is
off); sun irradiance = strength W/m^2; colour, temperature and 2^exposure multiply.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from .. import compat
from ..sampling import concentric_disk, cone_directions, fibonacci_sphere, stratified_square

OMNI, ORIENTED, DIRECTIONAL = 0, 1, 2
NO_SPOT_COS, NO_SPOT_SMOOTH = -2.0, 1.0

#: Largest intensity (W/sr), irradiance (W/m^2) or radiance a light may carry: beyond it the
#: products of the shading (1/d^2 at the clamp distance, glossy lobes, sums over lights) can
#: overflow float32. A 1e20 W point light is 8e18 W/sr; larger values are saturated, said so.
MAX_INTENSITY = 1e25


@dataclass
class LightExport:
    kind: np.ndarray  # (n,) uint8
    position: np.ndarray  # (n,3) float32; unit direction towards the light when directional
    normal: np.ndarray  # (n,3) float32; emission normal / spot axis
    intensity: np.ndarray  # (n,3) float32
    spot_cos_half: np.ndarray  # (n,) float32
    spot_smooth_inv: np.ndarray  # (n,) float32
    cast_shadow: np.ndarray  # (n,) bool
    counts: dict = field(default_factory=dict)  # Blender light type -> (sources, points)
    warnings: list = field(default_factory=list)
    source: np.ndarray = None  # (n,) int32 into source_names: which Blender datum each point comes from
    source_names: list = field(default_factory=list)  # "light 'Sun'", "material 'Glow'", "world 'World'", ...
    #: (n,) bool: the point is a Blender light's and may lie on geometry that is not its own
    #: (contact.py); None = none of them (emissive meshes lie on their own triangles).
    contact: np.ndarray = None

    def __len__(self):
        return len(self.kind)

    def source_name(self, i):
        """What the user calls the origin of point `i` (for messages)."""
        if self.source is None or not (0 <= i < len(self.source)):
            return f"light point {i}"
        return self.source_names[int(self.source[i])]

    @staticmethod
    def empty():
        return _Builder().finish()


def concatenate(parts):
    """One LightExport from several (Blender lights, emissive meshes, world...)."""
    parts = [p for p in parts if p is not None]
    if not parts:
        return LightExport.empty()
    counts, warnings = {}, []
    for p in parts:
        for k, (s, n) in p.counts.items():
            s0, n0 = counts.get(k, (0, 0))
            counts[k] = (s0 + s, n0 + n)
        warnings += p.warnings
    cat = lambda name: np.ascontiguousarray(np.concatenate([getattr(p, name) for p in parts]))  # noqa: E731
    intensity = cat("intensity")
    over = ~(intensity <= MAX_INTENSITY)  # also catches inf (NaN never gets here: sources are checked)
    if over.any():
        warnings.append(f"{int(over.any(1).sum())} light point(s) brighter than {MAX_INTENSITY:.0e} saturated at it "
                        f"(float32 range)")
        intensity = np.ascontiguousarray(np.minimum(np.nan_to_num(intensity, nan=0.0), MAX_INTENSITY), np.float32)
    names, src = [], []
    for p in parts:
        ps = p.source if p.source is not None else np.zeros(len(p), np.int32)
        pn = p.source_names or ["light"]
        src.append(ps.astype(np.int32) + len(names))
        names += pn
    contact = np.concatenate([p.contact if p.contact is not None else np.zeros(len(p), bool) for p in parts])
    return LightExport(cat("kind"), cat("position"), cat("normal"), intensity, cat("spot_cos_half"),
                       cat("spot_smooth_inv"), cat("cast_shadow"), counts, warnings,
                       np.concatenate(src) if src else np.zeros(0, np.int32), names, contact)


class _Builder:
    def __init__(self):
        self.cols = {k: [] for k in ("kind", "position", "normal", "intensity", "spot_cos", "spot_smooth", "shadow",
                                     "source")}
        self.counts = {}
        self.warnings = []
        self.names = []

    def add(self, kind, position, normal, intensity, spot_cos, spot_smooth, shadow, source="light", per_point=None):
        """`source`: the label of the Blender datum these points come from; or `per_point`
        (n,) indices into a list of labels `source` (many single lights in one call)."""
        n = len(position)
        c = self.cols
        if per_point is None:
            c["source"].append(np.full(n, len(self.names), np.int32))
            self.names.append(source)
        else:
            c["source"].append(np.asarray(per_point, np.int32) + len(self.names))
            self.names += list(source)
        c["kind"].append(np.full(n, kind, np.uint8))
        c["position"].append(np.asarray(position, np.float64).reshape(n, 3))
        c["normal"].append(np.broadcast_to(np.asarray(normal, np.float64), (n, 3)))
        c["intensity"].append(np.broadcast_to(np.asarray(intensity, np.float64), (n, 3)))
        c["spot_cos"].append(np.full(n, spot_cos))
        c["spot_smooth"].append(np.full(n, spot_smooth))
        c["shadow"].append(np.full(n, bool(shadow)))

    def count(self, ltype, points):
        s, p = self.counts.get(ltype, (0, 0))
        self.counts[ltype] = (s + 1, p + points)

    def finish(self):
        c = self.cols
        if not c["kind"]:
            z = np.zeros((0, 3), np.float32)
            return LightExport(np.zeros(0, np.uint8), z, z.copy(), z.copy(), np.zeros(0, np.float32),
                               np.zeros(0, np.float32), np.zeros(0, bool), self.counts, self.warnings)
        f32 = lambda k: np.ascontiguousarray(np.concatenate(c[k]), dtype=np.float32)  # noqa: E731
        return LightExport(
            kind=np.concatenate(c["kind"]),
            position=f32("position"),
            normal=f32("normal"),
            intensity=np.ascontiguousarray(np.minimum(np.concatenate(c["intensity"]), MAX_INTENSITY), np.float32),
            spot_cos_half=f32("spot_cos"),
            spot_smooth_inv=f32("spot_smooth"),
            cast_shadow=np.concatenate(c["shadow"]),
            counts=self.counts,
            warnings=self.warnings,
            source=np.concatenate(c["source"]),
            source_names=self.names,
            # Blender lights are not geometry: any of them may lie on a mesh (directional ones cannot).
            contact=np.concatenate(c["kind"]) != DIRECTIONAL,
        )


def light_color(light):
    """Colour x temperature x 2^exposure (linear RGB)."""
    rgb = np.array(light.color[:3], np.float64)
    if getattr(light, "use_temperature", False):
        rgb = rgb * np.array(light.temperature_color[:3], np.float64)
    return rgb * (2.0 ** compat.light_exposure(light))


def spot_parameters(light):
    """(cos_half, smooth_inv) of a spot light's cone, Cycles' smoothstep convention
    (lights.rs `Spot`): smooth_inv = 1 / ((1 - cos_half) blend), infinite for a hard edge."""
    cos_half = math.cos(light.spot_size / 2.0)
    blend = light.spot_blend
    return cos_half, (1.0 / ((1.0 - cos_half) * blend) if blend > 0 and cos_half < 1 else math.inf)


def _light_problem(obj, light, m):
    """Why a light gives no light or cannot be rendered: (skip reason or None). Raises
    RenderError for what Lightcuts cannot render at all; everything Cycles renders as no
    light is skipped with a warning instead of failing the render."""
    from ..errors import RenderError
    if not np.isfinite(m).all():
        return "its transform is not finite (NaN or infinite location, rotation or scale)"
    energy = float(light.energy)
    if not math.isfinite(energy) or not all(math.isfinite(c) for c in light.color):
        return f"its power or colour is not finite ({energy} W)"
    if energy < 0.0:
        raise RenderError(f"light '{obj.name}' has negative power ({energy:g} W): Lightcuts cannot render negative "
                          f"lights (its error bounds assume light adds up); make its power positive or hide it from "
                          f"renders")
    if light.type in {'SUN', 'SPOT'} and np.linalg.norm(m[:3, 2]) <= 1e-30:
        return "it is scaled to zero, so it has no direction (Cycles renders no light from it either)"
    return None


def export_lights(depsgraph, settings, seed=0):
    """All Blender lights of the evaluated depsgraph as point lights.

    settings: `area_light_samples` (points per area light) and `soft_light_samples`
    (points per point/spot light with a radius, directions per sun with an angle)."""
    b = _Builder()
    rng = np.random.default_rng(seed)
    # Point and spot lights without a radius are one point each and usually the many:
    # gather their values in lists (attribute reads only) and build arrays once.
    single = []
    single_names = []
    single_counts = {}
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != 'LIGHT':
            continue
        light = obj.data
        # Cycles: a light hidden from diffuse rays lights no diffuse surface.
        if not obj.visible_diffuse:
            continue
        mw = inst.matrix_world
        if light.type in {'POINT', 'SPOT'} and light.shadow_soft_size <= 0:
            t, z = mw.translation, mw.col[2]
            bad = not (math.isfinite(t[0] + t[1] + t[2] + light.energy) and light.energy >= 0.0) or (
                light.type == 'SPOT' and z.length <= 1e-30)
            if bad:  # rare: the full check, with its message
                reason = _light_problem(obj, light, np.array(mw, np.float64))
                if reason:
                    b.warnings.append(f"light '{obj.name}': {reason}; skipped")
                    continue
            e = light.energy / (4.0 * math.pi) * 2.0 ** compat.light_exposure(light)
            c = light.color
            if getattr(light, "use_temperature", False):
                tc = light.temperature_color
                c = (c[0] * tc[0], c[1] * tc[1], c[2] * tc[2])
            cos_half, smooth = spot_parameters(light) if light.type == 'SPOT' else (NO_SPOT_COS, NO_SPOT_SMOOTH)
            single.append((t[0], t[1], t[2], -z[0], -z[1], -z[2], e * c[0], e * c[1], e * c[2], cos_half, smooth,
                           bool(light.use_shadow) and bool(obj.visible_shadow)))
            single_names.append(f"light '{obj.name}'")
            single_counts[light.type] = single_counts.get(light.type, 0) + 1
            continue
        m = np.array(mw, np.float64)
        reason = _light_problem(obj, light, m)
        if reason:
            b.warnings.append(f"light '{obj.name}': {reason}; skipped")
            continue
        pos = m[:3, 3]
        col = light_color(light)
        shadow = bool(light.use_shadow) and bool(obj.visible_shadow)
        if light.type in {'POINT', 'SPOT'}:
            intensity = light.energy * col / (4.0 * math.pi)
            radius = light.shadow_soft_size
            n = max(1, settings.soft_light_samples) if radius > 0 else 1
            pts = pos + (fibonacci_sphere(n) * radius if n > 1 else np.zeros((1, 3)))
            if light.type == 'SPOT':
                axis = -m[:3, 2] / np.linalg.norm(m[:3, 2])
                cos_half, smooth = spot_parameters(light)
                b.add(OMNI, pts, axis, intensity / n, cos_half, smooth, shadow, f"light '{obj.name}'")
            else:
                b.add(OMNI, pts, (0.0, 0.0, -1.0), intensity / n, NO_SPOT_COS, NO_SPOT_SMOOTH, shadow,
                      f"light '{obj.name}'")
            b.count(light.type, n)
        elif light.type == 'AREA':
            sx = light.size
            sy = light.size_y if light.shape in {'RECTANGLE', 'ELLIPSE'} else light.size
            ax, ay = m[:3, 0], m[:3, 1]
            normal = -m[:3, 2]
            normal = normal / np.linalg.norm(normal)
            scale_area = np.linalg.norm(np.cross(ax, ay))
            disk = light.shape in {'DISK', 'ELLIPSE'}
            area = (math.pi / 4.0 if disk else 1.0) * sx * sy * scale_area
            if area <= 0.0 or light.energy == 0.0:
                continue
            radiance = light.energy * col / (math.pi * (area if compat.area_light_normalize(light) else 1.0))
            n = max(1, settings.area_light_samples)
            uv = stratified_square(n, rng)
            local = concentric_disk(uv) * 0.5 if disk else uv - 0.5
            pts = pos + np.outer(local[:, 0] * sx, ax) + np.outer(local[:, 1] * sy, ay)
            # An oriented point light of intensity L*A/n along the normal (cosine lobe).
            b.add(ORIENTED, pts, normal, radiance * area / n, NO_SPOT_COS, NO_SPOT_SMOOTH, shadow,
                  f"light '{obj.name}'")
            b.count('AREA', n)
            if getattr(light, "spread", math.pi) < math.pi - 1e-4:
                b.warnings.append(f"light '{obj.name}': area spread below 180 degrees is approximated as 180")
        elif light.type == 'SUN':
            toward = m[:3, 2] / np.linalg.norm(m[:3, 2])
            irradiance = light.energy * col
            n = max(1, settings.soft_light_samples) if light.angle > 0 else 1
            dirs = cone_directions(toward, light.angle / 2.0, n, rng) if n > 1 else toward[None, :]
            b.add(DIRECTIONAL, dirs, (0.0, 0.0, 0.0), irradiance / n, NO_SPOT_COS, NO_SPOT_SMOOTH, shadow,
                  f"light '{obj.name}'")
            b.count('SUN', n)
        else:
            b.warnings.append(f"light '{obj.name}': type {light.type} is not supported")
    if single:
        a = np.array(single, np.float64)
        axis = a[:, 3:6]
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
        b.add(OMNI, a[:, 0:3], axis, a[:, 6:9], 0.0, 0.0, False, source=single_names, per_point=np.arange(len(a)))
        b.cols["spot_cos"][-1] = a[:, 9]
        b.cols["spot_smooth"][-1] = a[:, 10]
        b.cols["shadow"][-1] = a[:, 11].astype(bool)
        for k, v in single_counts.items():
            s0, p0 = b.counts.get(k, (0, 0))
            b.counts[k] = (s0 + v, p0 + v)
    return b.finish()
