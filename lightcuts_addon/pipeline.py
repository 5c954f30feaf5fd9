"""From exported arrays to per-pixel passes: eye rays, shading points, the core's
wavefront loop with Embree visibility. Knows nothing of bpy.

Data flows one way: export (numpy) -> here -> lightcuts_core (Rust) with shadow-ray
batches traced by `tracer.Tracer` -> pass arrays handed back to the engine.
"""
import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import contact, indirect, reconstruction, surface, transparency
from . import passes as passes_mod
from .errors import RenderError
from .export import lights as lights_mod
from .sampling import stratified_offsets
from .settings import Settings
from .stats import Counters
from .tracer import Tracer, thread_pool
from .wavefront import Driver

#: Depth Blender writes where a ray hits nothing.
BACKGROUND_DEPTH = 1e10


def _core():
    from .errors import core_module
    return core_module()


@dataclass
class TilePasses:
    """Per-pixel results of one region, rows bottom to top (Blender's order). Passes
    that were not asked for stay None."""
    combined: np.ndarray  # (n, 4) RGBA
    depth: np.ndarray = None  # (n,)
    normal: np.ndarray = None  # (n, 3)
    diffuse_color: np.ndarray = None  # (n, 3)
    direct: np.ndarray = None  # (n, 3) Blender lights and emissive meshes (and emission seen directly)
    environment: np.ndarray = None  # (n, 3) world, sky and sun (and the background seen directly)
    indirect: np.ndarray = None  # (n, 3) VPLs (instant radiosity), all bounces
    shadow_rays: np.ndarray = None  # (n,) per pixel (all samples)
    lights: np.ndarray = None  # (n,) point lights evaluated per pixel (all samples)
    cut_size: np.ndarray = None  # (n,) mean nodes in the cut per sample
    reconstruction: np.ndarray = None  # (n, 4) fractions of nodes interpolated, discarded, recursed, shadow-rayed
    mist: np.ndarray = None  # (n,) Cycles' Mist pass
    object_index: np.ndarray = None  # (n,) IndexOB: the object pass index of the pixel's first sample
    material_index: np.ndarray = None  # (n,) IndexMA


@dataclass
class SceneArrays:
    """The exported scene, as the pipeline consumes it."""
    mesh: object  # export.mesh.MeshExport
    lights: object  # export.lights.LightExport
    world: object = None  # export.world.WorldExport (None: black)
    film_transparent: bool = False
    warnings: list = field(default_factory=list)
    transparent_max_bounces: int = 8  # Cycles' Light Paths > Transparent (see-through surfaces passed)
    mist: tuple = (5.0, 25.0, 2.0)  # Mist pass (start, depth, falloff exponent), passes.mist_settings


class Renderer:
    """Everything built once per render and shared by its tiles: the Embree scenes, the scene
    scale, the VPLs, the core's lights, light trees and shading parameters."""

    def __init__(self, scene: SceneArrays, settings: Settings):
        t0 = time.perf_counter()
        self.scene = scene
        self.settings = settings
        self.stats = Counters()
        #: Warnings found while building (the engine reports them with the export's).
        self.warnings = []
        mesh = scene.mesh
        threads = settings.threads or None
        self.pool = thread_pool(threads)
        # One thread that hands shadow-ray batches to the pool, so tracing overlaps the core.
        self._dispatch = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lightcuts-dispatch")
        self.camera_tracer = Tracer.subset(mesh.vertices, mesh.triangles, mesh.visible_camera, threads, self.pool)
        if mesh.casts_shadow.all():
            self.shadow_tracer = (self.camera_tracer if mesh.visible_camera.all()
                                  else Tracer(mesh.vertices, mesh.triangles, threads, self.pool))
        else:
            self.shadow_tracer = Tracer.subset(mesh.vertices, mesh.triangles, mesh.casts_shadow, threads, self.pool)
        self.driver = Driver(self.shadow_tracer, self._dispatch, self.stats, settings.rays_per_batch)
        lx = scene.lights
        core = _core()
        #: Threads the core and Embree use (Blender's Performance > Threads, `blender -t N`).
        self.threads = int(core.thread_count(settings.threads))
        # Scene scale sets the ray offsets and the 1/d^2 clamp (from the robust extent of the
        # geometry: one stray vertex far away must not make them 10^6 times too large), and the
        # length of rays to infinity (from everything). VPLs lie on the geometry.
        self.diagonal, self.far, self.extent = scene_scale(mesh.vertices, mesh.triangles, lx.position[lx.kind != 2])
        self.ray_epsilon = 1e-6 * self.diagonal
        self.min_distance = 1e-5 * self.diagonal
        self.params = settings.shading_params(core, self.min_distance, self.ray_epsilon, self.far)
        # See-through surfaces and holdouts (transparency.py): None for an opaque scene, which
        # then takes exactly the opaque path.
        self.transparency = self._transparency(mesh, threads, scene.transparent_max_bounces)
        # Indirect light: VPLs traced from every emitter with the shadow scene (it needs the
        # Embree scene and the scale, and must exist before the trees). Nothing at all
        # happens without a bounce to simulate.
        self.vpls = None
        all_lights, group = lx, None
        if settings.indirect_bounces > 0 and len(lx) and mesh.triangle_count:
            self.vpls = indirect.generate_vpls(self.shadow_tracer, mesh, lx, settings.vpl_count,
                                               settings.indirect_bounces, settings.seed, self.far, self.diagonal,
                                               extent=self.extent)
            st = self.stats
            st.vpls, st.vpl_paths = len(self.vpls.lights), self.vpls.paths
            st.vpl_rays, st.vpl_seconds = self.vpls.rays, self.vpls.seconds
            if len(self.vpls.lights):
                all_lights = lights_mod.concatenate([lx, self.vpls.lights])
                group = np.concatenate([np.zeros(len(lx), np.uint8), np.ones(len(self.vpls.lights), np.uint8)])
        self.light_count = len(all_lights)
        kw = {} if group is None else {"group": group}
        touching = self._touching(lx)
        if touching is not None:
            kw["touching"] = np.concatenate([touching, np.zeros(len(all_lights) - len(lx), bool)])
        try:
            self.lights = core.Lights(all_lights.kind, all_lights.position, all_lights.normal, all_lights.intensity,
                                      all_lights.spot_cos_half, all_lights.spot_smooth_inv, all_lights.cast_shadow,
                                      **kw)
        except ValueError as e:
            # The exporters check every input the core checks; should one slip through, name its source.
            m = re.match(r"light (\d+): (.*)", str(e))
            raise RenderError(f"{all_lights.source_name(int(m.group(1)))}: {m.group(2)}" if m else str(e)) from e
        # The light trees (one per kind and group) are built once per render and shared by every tile.
        self.tree = None
        if settings.uses_tree and self.light_count:
            self.tree = core.LightTree(self.lights, seed=settings.seed, threads=settings.threads)
            self.stats.tree_seconds = self.tree.build_seconds
            self.stats.tree_nodes = self.tree.node_count
            self.stats.tree_bytes_per_light = self.tree.bytes_per_light
        self.stats.build_seconds = time.perf_counter() - t0

    def _touching(self, lx):
        """Which Blender light points lie on geometry that is not their own (contact.py), with
        one warning per light naming what it touches; None when none does."""
        cand = np.flatnonzero(lx.contact) if lx.contact is not None else np.zeros(0, np.int64)
        if not len(cand) or not self.scene.mesh.triangle_count:
            return None
        hit, prim = contact.touching_geometry(self.shadow_tracer, lx.position[cand], self.min_distance)
        if not hit.any():
            return None
        mesh = self.scene.mesh
        named = {}
        for i, p in zip(cand[hit], prim[hit]):
            src = lx.source_name(int(i))
            if src not in named and mesh.object_index is not None:
                named[src] = mesh.object_names[int(mesh.object_index[p])]
            named.setdefault(src, "a mesh")
            named[src + "#count"] = named.get(src + "#count", 0) + 1
        for src, obj in named.items():
            if src.endswith("#count"):
                continue
            k = named[src + "#count"]
            self.warnings.append(f"{src} touches object '{obj}' ({k} of its point(s) lie on it): its shadow rays meet "
                                 f"the object at the light, so the object blocks it, as in Cycles; move the light off "
                                 f"the surface for it to shine")
        out = np.zeros(len(lx), bool)
        out[cand[hit]] = True
        return out

    def _transparency(self, mesh, threads, max_bounces):
        tr = transparency.Transparency(mesh, max_bounces, self.ray_epsilon)
        if not tr.any:
            return None
        see = mesh.casts_shadow & tr.tri_see_through
        if see.any():
            opaque = Tracer.subset(mesh.vertices, mesh.triangles, mesh.casts_shadow & ~see, threads, self.pool)
            clear = Tracer.subset(mesh.vertices, mesh.triangles, see, threads, self.pool)
            self.driver.visibility = transparency.ShadowVisibility(tr, opaque, clear)
        return tr

    def close(self):
        self._dispatch.shutdown(wait=True)
        self.pool.shutdown(wait=False)

    # -- shading points -------------------------------------------------------------------
    def shading_points(self, cam):
        """Trace `cam`'s rays: (hit (n,) bool, t (n,), (position, shading normal, geometric
        normal, albedo) float32 of the hits, emission seen (k, 3), the core's material arrays
        or None). Through see-through surfaces, the primary layer (transparency.Layered)."""
        return self._eye(cam)[0]

    def _surface_points(self, prim, u, v, d):
        mesh = self.scene.mesh
        surf = surface.hit_surface(mesh, prim, u, v, d)
        albedo, base = surface.reflectance(mesh, surf)
        material = surface.material_arrays(mesh, surf, d, base)
        f32 = lambda a: np.ascontiguousarray(a, np.float32)  # noqa: E731
        return (f32(surf.position), f32(surf.normal), f32(surf.geom_normal), f32(albedo)), \
            surface.emitted(mesh, surf), material

    def _eye(self, cam):
        """(`shading_points`' tuple, triangles of the hits, transparency.Layered or None for an
        opaque scene)."""
        t0 = time.perf_counter()
        prim, u, v, t = self.camera_tracer.intersect(cam.origins, cam.directions, cam.tfar)
        self.stats.eye_rays += len(prim)
        if self.transparency is None:
            self.stats.trace_seconds += time.perf_counter() - t0
            hit = prim >= 0
            return (hit, t) + self._surface_points(prim[hit], u[hit], v[hit], cam.directions[hit]), prim[hit], None
        paths = self.transparency.eye_paths(self.camera_tracer, cam.origins, cam.directions, cam.tfar,
                                            first=(prim, u, v, t))
        self.stats.trace_seconds += time.perf_counter() - t0
        lay = transparency.split(paths, len(prim))
        p = lay.primary
        hit = np.zeros(len(prim), bool)
        hit[p.sample] = True
        tt = np.full(len(prim), np.inf, np.float32)
        tt[p.sample] = p.t
        pts, emitted, material = self._surface_points(p.prim, p.u, p.v, cam.directions[p.sample])
        return (hit, tt, pts, (emitted * p.weight).astype(np.float32), material), p.prim, lay

    def points(self, pos, ns, ng, albedo, material=None):
        """The core's ShadingInput of shading points (materials: `shading_points`' arrays)."""
        return _core().ShadingInput(pos, ns, ng, albedo, **surface.core_material_kwargs(material))

    def integrator(self, points):
        """The core integrator of the settings for a ShadingInput (lightcuts or reference)."""
        core = _core()
        if self.settings.integrator == "REFERENCE":
            return core.Integrator.reference(self.lights, points, self.params, threads=self.settings.threads)
        return core.Integrator.lightcuts(self.tree, points, self.params, **self.settings.lightcut_args())

    #: Shading points per group below which a region runs as one group (no pipelining).
    PIPELINE_MIN_POINTS = 2048

    def _shade(self, pos, ns, ng, albedo, material, should_stop, on_progress):
        """Shade points with the settings' integrator: (radiance, shadow rays, lights, cut size,
        environment, indirect). The points are split in two groups whose waves alternate
        (wavefront.Driver), so that the core works on one while Embree traces the other."""
        n = len(pos)
        groups = 2 if n >= 2 * self.PIPELINE_MIN_POINTS else 1
        cuts = np.linspace(0, n, groups + 1).astype(np.int64)
        integs = [self.integrator(self.points(pos[a:b], ns[a:b], ng[a:b], albedo[a:b],
                                              None if material is None else
                                              tuple(np.ascontiguousarray(x[a:b]) for x in material)))
                  for a, b in zip(cuts[:-1], cuts[1:])]
        self.driver.run(integs, should_stop, on_progress)
        parts = [g.result() + (g.environment(), g.indirect()) for g in integs]
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(6))

    # -- one region -----------------------------------------------------------------------
    def render(self, cam, npixels, spp, should_stop=lambda: False, on_progress=lambda f: None, wanted=None,
               width=None):
        """Shade every eye ray of `cam` and reduce the samples to `npixels` pixels.

        `wanted`: pass names to compute (None = all); the others are not computed.
        Raises Cancelled when `should_stop()` turns true (checked after every batch)."""
        want = (lambda name: True) if wanted is None else (lambda name: name in wanted)
        (hit, t, (pos, ns, ng, albedo), emitted, material), tri, layered = self._eye(cam)
        n_samples = len(hit)
        radiance = np.zeros((n_samples, 3), np.float32)
        environment = np.zeros((n_samples, 3), np.float32)
        indirect_s = np.zeros((n_samples, 3), np.float32)
        rays = np.zeros(n_samples, np.float64)
        lights = np.zeros(n_samples, np.float64)
        cut = np.zeros(n_samples, np.float64)
        recon = None
        if len(pos) and self.light_count and self.settings.integrator == "RECONSTRUCTION":
            rad, sr, ln, cs, env, ind, recon = self._reconstruction(cam, npixels, spp, width, hit, t,
                                                                    (pos, ns, ng, albedo), material,
                                                                    should_stop, on_progress)
        elif len(pos) and self.light_count:
            rad, sr, ln, cs, env, ind = self._shade(pos, ns, ng, albedo, material, should_stop, on_progress)
        if len(pos) and self.light_count:
            radiance[hit] = rad
            environment[hit] = env
            indirect_s[hit] = ind
            rays[hit], lights[hit], cut[hit] = sr, ln, cs
        if layered is not None:
            sec = self._secondary(layered, cam, should_stop, on_progress)
            for a in (radiance, environment, indirect_s):
                a[hit] *= layered.primary.weight.astype(np.float32)
            for a, b in zip((radiance, environment, indirect_s, rays, lights, cut), sec[1:]):
                np.add.at(a, sec[0], b)
        radiance[hit] += emitted
        world = self.scene.world
        seen = ~hit if layered is None else layered.escaped.max(1) > 0
        if world is not None and world.kind != 'BLACK' and not self.scene.film_transparent and seen.any():
            # The world seen where eye rays leave the scene (Cycles' background).
            bg = world.radiance(cam.directions[seen])
            if layered is not None:
                bg = (bg * layered.escaped[seen]).astype(np.float32)
            radiance[seen] += bg
            environment[seen] += bg
        for a in (radiance, environment, indirect_s):
            if not np.isfinite(a).all():
                # Never let a NaN/Inf reach a pixel; a bug upstream must not poison the compositor.
                # Inputs are saturated (lights.MAX_INTENSITY), so an overflow is an extremely bright
                # pixel: it stays the largest float32, not black.
                np.nan_to_num(a, copy=False, nan=0.0, posinf=np.finfo(np.float32).max, neginf=0.0)
        # Samples of a pixel are contiguous: reduce with a reshape (box filter).
        rs = lambda a: a.reshape((npixels, spp) + a.shape[1:])  # noqa: E731
        if layered is None:
            alpha = rs(hit.astype(np.float32)).mean(1) if self.scene.film_transparent else np.ones(npixels, np.float32)
        else:
            clear = layered.holdout + (layered.escaped.mean(1) if self.scene.film_transparent else 0.0)
            alpha = rs(np.clip(1.0 - clear, 0.0, 1.0).astype(np.float32)).mean(1)
        data = hit if layered is None else self._pass_valid(hit, layered)
        combined = np.empty((npixels, 4), np.float32)
        fw = filter_weights(self.settings.pixel_filter, self.settings.filter_width, spp, self.settings.seed)
        combined[:, :3] = rs(radiance).mean(1) if fw is None else np.einsum('s,psc->pc', fw, rs(radiance))
        combined[:, 3] = alpha
        out = TilePasses(combined=combined)
        if want("Depth"):
            # Planar depth of the nearest sample, as Blender's Depth pass.
            depth = rs(np.where(data, (t + cam.t_offset) * cam.view_z, np.inf)).min(1)
            out.depth = np.where(np.isfinite(depth), depth, BACKGROUND_DEPTH).astype(np.float32)
        if want("Normal"):
            normal_s = np.zeros((n_samples, 3), np.float32)
            normal_s[hit] = ns
            normal_s[~data] = 0.0
            out.normal = rs(normal_s).mean(1)
        if want("DiffCol"):
            dcol_s = np.zeros((n_samples, 3), np.float32)
            dcol_s[hit] = albedo
            if layered is not None:
                dcol_s[hit] *= layered.primary.weight.astype(np.float32)
                np.add.at(dcol_s, layered.secondary.sample, sec[7])
            out.diffuse_color = rs(dcol_s).mean(1)
        if want("LC Environment") or want("LC Direct") or want("LC Indirect"):
            env_px = rs(environment).mean(1)
            ind_px = rs(indirect_s).mean(1)
            out.environment = env_px
            out.indirect = ind_px
            out.direct = np.maximum(combined[:, :3] - env_px - ind_px, 0.0)
        if want("Mist"):
            out.mist = rs(self._mist(cam, hit, t, layered)).mean(1).astype(np.float32)
        for name, attr, per_tri in (("IndexOB", "object_index", lambda: self.scene.mesh.pass_index),
                                    ("IndexMA", "material_index", self._material_pass_index)):
            if want(name):
                # As Cycles: the pixel's first sample, 0 where it sees no surface opaque enough.
                idx_s = np.zeros(n_samples, np.float32)
                idx_s[hit] = per_tri()[tri]
                idx_s[~data] = 0.0
                setattr(out, attr, rs(idx_s)[:, 0].copy())
        out.shadow_rays = rs(rays).sum(1).astype(np.float32)
        out.lights = rs(lights).sum(1).astype(np.float32)
        out.cut_size = rs(cut).mean(1).astype(np.float32)
        if recon is not None:
            corner_rays, dec = recon
            out.shadow_rays += corner_rays.astype(np.float32)
            d = np.zeros((n_samples, 4))
            d[hit] = dec[:, :4]
            tot = rs(d).sum(1)
            out.reconstruction = (tot / np.maximum(tot.sum(1, keepdims=True), 1)).astype(np.float32)
        return out

    # -- data passes -----------------------------------------------------------------------
    def _mist(self, cam, hit, t, layered):
        """Per eye sample, Cycles' mist: 1 - sum over the surfaces met of (1 - mist(distance))
        weighted by throughput and alpha (1 where nothing is met)."""
        st = self.scene.mist
        if layered is None:
            m = np.ones(len(hit))
            m[hit] = passes_mod.mist(t[hit] + cam.t_offset[hit], st)
            return m
        s, dist, a = layered.coverage
        acc = np.zeros(len(hit))
        np.add.at(acc, s.astype(np.int64), (1.0 - passes_mod.mist(dist + cam.t_offset[s.astype(np.int64)], st)) * a)
        return np.clip(1.0 - acc, 0.0, 1.0)

    def _material_pass_index(self):
        mesh = self.scene.mesh
        per_mat = np.array([m.pass_index for m in mesh.materials], np.float32)
        return per_mat[mesh.material] if len(per_mat) else np.zeros(len(mesh.material), np.float32)

    # -- see-through surfaces (transparency.py) --------------------------------------------
    def _secondary(self, layered, cam, should_stop, on_progress):
        """The layers behind or in front of the primary one, shaded with their own cuts and
        weighted: (sample, radiance, environment, indirect, shadow rays, lights, cut size, diffuse
        colour)."""
        s = layered.secondary
        k = len(s.sample)
        z3 = np.zeros((k, 3), np.float32)
        if not k:
            z = np.zeros(0)
            return s.sample, z3, z3, z3, z, z, z, z3
        (pos, ns, ng, albedo), emitted, material = self._surface_points(s.prim, s.u, s.v, cam.directions[s.sample])
        w = s.weight.astype(np.float32)
        if self.light_count:
            rad, sr, ln, cs, env, ind = self._shade(pos, ns, ng, albedo, material, should_stop, on_progress)
        else:
            rad, env, ind, sr, ln, cs = z3, z3, z3, np.zeros(k), np.zeros(k), np.zeros(k)
        return s.sample, rad * w + emitted * w, env * w, ind * w, sr, ln, cs, albedo * w

    @staticmethod
    def _pass_valid(hit, layered):
        """Eye samples whose primary layer is opaque enough for the data passes (Cycles' alpha threshold)."""
        data = np.zeros(len(hit), bool)
        data[layered.primary.sample] = layered.pass_valid
        return data

    # -- reconstruction cuts (integrator 'RECONSTRUCTION') ---------------------------------
    def _reconstruction(self, cam, npixels, spp, width, hit, t, pts, material, should_stop, on_progress):
        """Reconstruction-cut shading of a tile (`reconstruction.shade`); counts its decisions."""
        if width is None:
            width = int(round(np.sqrt(npixels)))
            if width * width != npixels:
                raise ValueError("render(width=...) is needed for the RECONSTRUCTION integrator")
        (rad, sr, ln, cs, env, ind), corner_rays, dec, counts = reconstruction.shade(
            reconstruction.Tile(cam, width, spp, hit, t, pts, material), self.settings, self.tree, self.params,
            self.shading_points, self.driver, should_stop, on_progress)
        self.stats.reconstruction.add(counts)
        return rad, sr, ln, cs, env, ind, (corner_rays, dec)


#: Fraction of the geometry's surface area allowed outside the robust extent on each side.
EXTENT_TAIL = 1e-3


def _weighted_quantiles(x, w, qs):
    order = np.argsort(x, kind='stable')
    cw = np.cumsum(w[order])
    return [x[order][min(int(np.searchsorted(cw, q * cw[-1])), len(x) - 1)] for q in qs]


def scene_scale(vertices, triangles, light_positions):
    """(diagonal, far, (lo, hi)) of a scene.

    `diagonal` and the box `(lo, hi)` are robust: per axis, the quantiles EXTENT_TAIL and
    1 - EXTENT_TAIL of the vertex positions weighted by the surface area around each vertex,
    so that a 1 cm triangle 10^7 m away (or a handful of stray vertices) does not set the ray
    offsets and the 1/d^2 clamp of a room. Without geometry the lights give the extent.
    `far` (the length of rays to infinity) covers everything: all vertices and lights."""
    v = np.asarray(vertices, np.float64)
    lp = np.asarray(light_positions, np.float64).reshape(-1, 3)
    everything = np.concatenate([v, lp]) if len(v) or len(lp) else np.zeros((1, 3))
    full = float(np.linalg.norm(everything.max(0) - everything.min(0)))
    magnitude = float(np.abs(everything).max())
    lo, hi = everything.min(0), everything.max(0)
    if len(triangles):
        t = np.asarray(triangles)
        area = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
        w = np.bincount(t.ravel(), np.repeat(area / 3.0, 3), minlength=len(v))
        if w.sum() > 0:
            sel = np.flatnonzero(w > 0)
            if len(sel) > 400_000:  # a deterministic subsample keeps the sorts cheap on huge meshes
                sel = sel[:: len(sel) // 200_000]
            q = [_weighted_quantiles(v[sel, a], w[sel], (EXTENT_TAIL, 1.0 - EXTENT_TAIL)) for a in range(3)]
            lo, hi = np.array([x[0] for x in q]), np.array([x[1] for x in q])
    elif len(lp):
        lo, hi = lp.min(0), lp.max(0)
    diagonal = float(max(np.linalg.norm(hi - lo), 1e-6))
    far = 4.0 * (max(full, diagonal) + magnitude)
    return diagonal, far, (lo, hi)


def filter_weights(kind, width, spp, seed):
    """Per-sample weights of a pixel's `spp` samples, or None for the box filter (plain mean).

    'BLACKMAN_HARRIS': Blender's window (radius width/2, separable in x and y) evaluated at
    each sample's offset from the pixel centre, over the pixel's own samples only (no splat
    into neighbours: a width of 1.5 pixels is then a smooth taper inside the pixel rather
    than Cycles' overlap, stated in the README)."""
    if kind != 'BLACKMAN_HARRIS' or spp <= 1:
        return None
    offs = stratified_offsets(spp, seed) - 0.5
    r = max(float(width), 1e-3) / 2.0

    def bh(x):
        u = np.clip(0.5 + 0.5 * x / r, 0.0, 1.0)  # 0..1 across the window
        a = 2.0 * np.pi * u
        return np.maximum(0.35875 - 0.48829 * np.cos(a) + 0.14128 * np.cos(2 * a) - 0.01168 * np.cos(3 * a), 0.0)

    w = bh(offs[:, 0]) * bh(offs[:, 1])
    if w.sum() <= 0:
        return None
    return (w / w.sum()).astype(np.float32)
