"""From exported arrays to per-pixel passes: eye rays, shading points, the core's
wavefront loop with Embree visibility. Knows nothing of bpy.

Data flows one way: export (numpy) -> here -> lightcuts_core (Rust) with shadow-ray
batches traced by `tracer.Tracer` -> pass arrays handed back to the engine.
"""
import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from . import contact, indirect, reconstruction, surface, transparency
from . import passes as passes_mod
from .errors import RenderError
from .export import emitters as emitters_mod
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
    error: np.ndarray = None  # (n,) estimated relative error of the pixel (`relative_error`)
    samples: np.ndarray = None  # (n,) eye samples the pixel got (adaptive sampling)


@dataclass
class Samples:
    """Per-eye-sample results of a tile (`Renderer.shade_samples`): what `Renderer.reduce`
    and the adaptive `Accumulator` turn into pixels."""
    hit: np.ndarray  # (n,) bool: the sample's primary (first opaque enough) layer is a surface
    t: np.ndarray  # (n,) hit distance of that layer
    radiance: np.ndarray  # (n, 3): light, emission seen and background
    environment: np.ndarray  # (n, 3)
    indirect: np.ndarray  # (n, 3)
    rays: np.ndarray  # (n,)
    lights: np.ndarray  # (n,)
    cut: np.ndarray  # (n,)
    alpha: np.ndarray = None  # (n,) coverage (film transparency, holdouts, see-through layers)
    data: np.ndarray = None  # (n,) bool: samples the data passes (Depth, Normal, indices) count
    normal: np.ndarray = None  # (n, 3), zero where not `data` (None: not wanted)
    albedo: np.ndarray = None  # (n, 3) diffuse colour, see-through layers weighted in (None: not wanted)
    mist: np.ndarray = None  # (n,) or None
    object_index: np.ndarray = None  # (n,) or None
    material_index: np.ndarray = None  # (n,) or None
    recon: tuple = None  # reconstruction cuts: (corner rays per pixel, decisions of the hits)


@dataclass
class SceneArrays:
    """The exported scene, as the pipeline consumes it."""
    mesh: object  # export.mesh.MeshExport
    lights: object  # export.lights.LightExport
    world: object = None  # export.world.WorldExport (None: black)
    emitters: object = None  # export.emitters.EmitterExport (the emitter integrators)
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
        #: Threads the core and Embree use (Blender's Performance > Threads, `blender -t N`).
        self.threads = int(_core().thread_count(settings.threads))
        self.rebuild_lights(scene.lights)
        self.stats.build_seconds = time.perf_counter() - t0

    def rebuild_lights(self, lights, emitters=None):
        """Everything that depends on the lights, from `lights` (export.lights.LightExport) and,
        for the emitter integrators, `emitters` (export.emitters.EmitterExport; None keeps the
        scene's): the scene scale, the VPLs, the core's lights or emitters and the light trees.
        The constructor calls it; the viewport calls it alone when only lights changed (the
        Embree scenes stay)."""
        self.scene = replace(self.scene, lights=lights,
                             emitters=self.scene.emitters if emitters is None else emitters)
        self.warnings = []
        mesh, settings, lx = self.scene.mesh, self.settings, lights
        core = _core()
        # Scene scale sets the ray offsets and the 1/d^2 clamp (from the robust extent of the
        # geometry: one stray vertex far away must not make them 10^6 times too large), and the
        # length of rays to infinity (from everything). VPLs lie on the geometry.
        self.diagonal, self.far, self.extent = scene_scale(mesh.vertices, mesh.triangles, lx.position[lx.kind != 2])
        self.ray_epsilon = 1e-6 * self.diagonal
        self.min_distance = 1e-5 * self.diagonal
        self.params = settings.shading_params(core, self.min_distance, self.ray_epsilon, self.far)
        # See-through surfaces and holdouts (transparency.py): None for an opaque scene, which
        # then takes exactly the opaque path. (Here, not in the constructor: its ray offset
        # follows the scene scale, which the lights take part in.)
        self.transparency = self._transparency(mesh, settings.threads or None, self.scene.transparent_max_bounces)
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
        self.tree = None
        self.lights = self.emitters = self.emitter_tree = self.emitter_export = None
        if settings.uses_emitters:
            self._build_emitters(core)
        else:
            self._build_lights(core, lx, all_lights, group)
        if self.tree is not None:
            self.stats.tree_seconds = self.tree.build_seconds
            self.stats.tree_nodes = self.tree.node_count
            self.stats.tree_bytes_per_light = self.tree.bytes_per_light

    def _build_lights(self, core, lx, all_lights, group):
        """The point lights of the 2005 integrators and their light trees (one per kind and
        group, built once per render and shared by every tile)."""
        self.light_count = len(all_lights)
        kw = {} if group is None else {"group": group}
        touching = self._touching(lx.position, lx.contact, lx.source_name)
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
        if self.settings.uses_tree and self.light_count:
            self.tree = core.LightTree(self.lights, seed=self.settings.seed, threads=self.settings.threads)

    def update_materials(self, mesh):
        """The same triangles with other materials (the viewport after a material edit): shading reads
        them from `self.scene`, the Embree scenes stay. Emitters and VPLs follow materials: call
        `rebuild_lights` after it when the scene has either."""
        self.scene = replace(self.scene, mesh=mesh)

    def _build_emitters(self, core):
        """The emitters (export.emitters) and the VPLs, and their light tree."""
        parts = [self.scene.emitters if self.scene.emitters is not None else emitters_mod.empty()]
        if self.vpls is not None and len(self.vpls.lights):
            parts.append(emitters_mod.vpl_emitters(self.vpls))
        ex = emitters_mod.concatenate(parts)
        probes, owner = emitters_mod.contact_probes(ex)
        touching = self._touching(probes, None, lambda i: ex.source_name(int(owner[i])), owner=owner, n=len(ex))
        try:
            self.emitters = ex.core(core, touching)
        except ValueError as e:
            m = re.match(r"emitter (\d+): (.*)", str(e))
            raise RenderError(f"{ex.source_name(int(m.group(1)))}: {m.group(2)}" if m else str(e)) from e
        self.emitter_export = ex
        self.light_count = len(self.emitters)
        if self.settings.integrator == "STOCHASTIC" and self.light_count:
            self.emitter_tree = core.EmitterTree(self.emitters, seed=self.settings.seed, threads=self.settings.threads)
            self.tree = self.emitter_tree

    def _touching(self, positions, candidates, source_name, owner=None, n=None):
        """Which light points (or, with `owner`, which of `n` emitters owning probe points)
        lie on geometry that is not their own (contact.py), with one warning per light naming
        what it touches; None when none does. `candidates`: (k,) bool, None = every position."""
        cand = (np.flatnonzero(candidates) if candidates is not None else np.arange(len(positions)))
        if not len(cand) or not self.scene.mesh.triangle_count:
            return None
        hit, prim = contact.touching_geometry(self.shadow_tracer, np.asarray(positions)[cand], self.min_distance)
        if not hit.any():
            return None
        mesh = self.scene.mesh
        named = {}
        for i, p in zip(cand[hit], prim[hit]):
            src = source_name(int(i))
            if src not in named and mesh.object_index is not None:
                named[src] = mesh.object_names[int(mesh.object_index[p])]
            named.setdefault(src, "a mesh")
            named[src + "#count"] = named.get(src + "#count", 0) + 1
        for src, obj in named.items():
            if src.endswith("#count"):
                continue
            k = named[src + "#count"]
            self.warnings.append(f"{src} touches object '{obj}' ({k} of its point(s) lie on it): its shadow rays meet "
                                 f"the object at the light, so the object blocks it (Cycles blocks most of it: a "
                                 f"point light fully, an area light in a surface all but 3-12%, by rounding); move "
                                 f"the light off the surface for it to shine")
        if owner is not None:
            out = np.zeros(n, bool)
            out[np.asarray(owner)[cand[hit]]] = True
            return out
        out = np.zeros(len(positions), bool)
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
        surf = surface.hit_surface(mesh, prim, u, v, d, self.settings.threads)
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

    def integrator(self, points, keys=None):
        """The core integrator of the settings for a ShadingInput; `keys`: (pixel ids (n,)
        uint64, sample indices (n,) uint32) of the points (the emitter integrators need them)."""
        core = _core()
        st = self.settings
        if st.uses_emitters:
            if keys is None:
                keys = (np.zeros(len(points), np.uint64), np.zeros(len(points), np.uint32))
            kw = dict(pixel=np.ascontiguousarray(keys[0], np.uint64), sample=np.ascontiguousarray(keys[1], np.uint32),
                      seed=int(st.seed), threads=st.threads, bsdf_sampling=bool(st.bsdf_sampling))
            if st.integrator == "REFERENCE":
                return core.Integrator.emitter_reference(self.emitters, points, self.params,
                                                         samples=int(st.reference_samples), **kw)
            return core.Integrator.stochastic(self.emitter_tree, points, self.params, error_ratio=st.sample_error_ratio,
                                              max_cut_size=int(st.max_cut_size), **kw)
        if st.integrator == "POINTS_REFERENCE":
            return core.Integrator.reference(self.lights, points, self.params, threads=st.threads)
        return core.Integrator.lightcuts(self.tree, points, self.params, **st.lightcut_args())

    #: Shading points per group below which a region runs as one group (no pipelining).
    PIPELINE_MIN_POINTS = 2048

    def _shade(self, pos, ns, ng, albedo, material, keys, should_stop, on_progress):
        """Shade points with the settings' integrator: (radiance, shadow rays, lights, cut size,
        environment, indirect). `keys`: (pixel ids, sample indices) of the points, for the
        stochastic integrators' random numbers. The points are split in two groups whose waves
        alternate (wavefront.Driver), so that the core works on one while Embree traces the other."""
        n = len(pos)
        groups = 2 if n >= 2 * self.PIPELINE_MIN_POINTS else 1
        cuts = np.linspace(0, n, groups + 1).astype(np.int64)
        integs = [self.integrator(self.points(pos[a:b], ns[a:b], ng[a:b], albedo[a:b],
                                              None if material is None else
                                              tuple(np.ascontiguousarray(x[a:b]) for x in material)),
                                  None if keys is None else tuple(np.ascontiguousarray(k[a:b]) for k in keys))
                  for a, b in zip(cuts[:-1], cuts[1:])]
        self.driver.run(integs, should_stop, on_progress)
        parts = [g.result() + (g.environment(), g.indirect()) for g in integs]
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(6))

    # -- one region -----------------------------------------------------------------------
    def shade_samples(self, cam, npixels, spp, should_stop=lambda: False, on_progress=lambda f: None, width=None,
                      wanted=None):
        """Shade every eye ray of `cam`: the per-sample results (`Samples`). `npixels`, `spp`
        and `width` describe the tile for the reconstruction cuts; `wanted`: the pass names
        whose per-sample values to compute (None = all).
        Raises Cancelled when `should_stop()` turns true (checked after every batch)."""
        want = (lambda name: True) if wanted is None else (lambda name: name in wanted)
        (hit, t, (pos, ns, ng, albedo), emitted, material), tri, layered = self._eye(cam)
        n = len(hit)
        out = Samples(hit=hit, t=t, radiance=np.zeros((n, 3), np.float32), environment=np.zeros((n, 3), np.float32),
                      indirect=np.zeros((n, 3), np.float32), rays=np.zeros(n, np.float64),
                      lights=np.zeros(n, np.float64), cut=np.zeros(n, np.float64))
        keys = None if cam.pixel_id is None else (cam.pixel_id[hit], cam.sample[hit])
        if len(pos) and self.light_count and self.settings.integrator == "RECONSTRUCTION":
            rad, sr, ln, cs, env, ind, out.recon = self._reconstruction(cam, npixels, spp, width, hit, t,
                                                                        (pos, ns, ng, albedo), material,
                                                                        should_stop, on_progress)
        elif len(pos) and self.light_count:
            rad, sr, ln, cs, env, ind = self._shade(pos, ns, ng, albedo, material, keys, should_stop, on_progress)
        if len(pos) and self.light_count:
            out.radiance[hit] = rad
            out.environment[hit] = env
            out.indirect[hit] = ind
            out.rays[hit], out.lights[hit], out.cut[hit] = sr, ln, cs
        sec = None
        if layered is not None:
            sec = self._secondary(layered, cam, should_stop, on_progress)
            for a in (out.radiance, out.environment, out.indirect):
                a[hit] *= layered.primary.weight.astype(np.float32)
            for a, b in zip((out.radiance, out.environment, out.indirect, out.rays, out.lights, out.cut), sec[1:]):
                np.add.at(a, sec[0], b)
        out.radiance[hit] += emitted
        world = self.scene.world
        seen = ~hit if layered is None else layered.escaped.max(1) > 0
        if world is not None and world.kind != 'BLACK' and not self.scene.film_transparent and seen.any():
            # The world seen where eye rays leave the scene (Cycles' background).
            bg = world.radiance(cam.directions[seen])
            if layered is not None:
                bg = (bg * layered.escaped[seen]).astype(np.float32)
            out.radiance[seen] += bg
            out.environment[seen] += bg
        for a in (out.radiance, out.environment, out.indirect):
            if not np.isfinite(a).all():
                # Never let a NaN/Inf reach a pixel; a bug upstream must not poison the compositor.
                # Inputs are saturated (lights.MAX_INTENSITY), so an overflow is an extremely bright
                # pixel: it stays the largest float32, not black.
                np.nan_to_num(a, copy=False, nan=0.0, posinf=np.finfo(np.float32).max, neginf=0.0)
        # Per-sample values of the passes (reduce and the Accumulator average them).
        data = hit if layered is None else self._pass_valid(hit, layered)
        out.data = data
        if layered is None:
            out.alpha = hit.astype(np.float32) if self.scene.film_transparent else np.ones(n, np.float32)
        else:
            clear = layered.holdout + (layered.escaped.mean(1) if self.scene.film_transparent else 0.0)
            out.alpha = np.clip(1.0 - clear, 0.0, 1.0).astype(np.float32)
        if want("Normal"):
            out.normal = np.zeros((n, 3), np.float32)
            out.normal[hit] = ns
            out.normal[~data] = 0.0
        if want("DiffCol"):
            out.albedo = np.zeros((n, 3), np.float32)
            out.albedo[hit] = albedo
            if layered is not None:
                out.albedo[hit] *= layered.primary.weight.astype(np.float32)
                np.add.at(out.albedo, layered.secondary.sample, sec[7])
        if want("Mist"):
            out.mist = self._mist(cam, hit, t, layered).astype(np.float32)
        for name, attr, per_tri in (("IndexOB", "object_index", lambda: self.scene.mesh.pass_index),
                                    ("IndexMA", "material_index", self._material_pass_index)):
            if want(name):
                # As Cycles: 0 where the sample sees no surface opaque enough.
                idx_s = np.zeros(n, np.float32)
                idx_s[hit] = per_tri()[tri]
                idx_s[~data] = 0.0
                setattr(out, attr, idx_s)
        return out

    def render(self, cam, npixels, spp, should_stop=lambda: False, on_progress=lambda f: None, wanted=None,
               width=None):
        """Shade every eye ray of `cam` (`spp` contiguous samples per pixel) and reduce them to
        `npixels` pixels. `wanted`: pass names to compute (None = all)."""
        s = self.shade_samples(cam, npixels, spp, should_stop, on_progress, width, wanted)
        return self.reduce(s, cam, npixels, spp, wanted)

    def reduce(self, s, cam, npixels, spp, wanted=None):
        """Pixels (`TilePasses`) of samples `s` of `cam`, `spp` contiguous samples per pixel."""
        want = (lambda name: True) if wanted is None else (lambda name: name in wanted)
        n_samples = len(s.hit)
        # Samples of a pixel are contiguous: reduce with a reshape (box filter).
        rs = lambda a: a.reshape((npixels, spp) + a.shape[1:])  # noqa: E731
        combined = np.empty((npixels, 4), np.float32)
        fw = filter_weights(self.settings.pixel_filter, self.settings.filter_width, spp, self.settings.seed)
        combined[:, :3] = rs(s.radiance).mean(1) if fw is None else np.einsum('s,psc->pc', fw, rs(s.radiance))
        combined[:, 3] = rs(s.alpha).mean(1)
        out = TilePasses(combined=combined)
        if want("Depth"):
            # Planar depth of the nearest sample, as Blender's Depth pass.
            depth = rs(np.where(s.data, (s.t + cam.t_offset) * cam.view_z, np.inf)).min(1)
            out.depth = np.where(np.isfinite(depth), depth, BACKGROUND_DEPTH).astype(np.float32)
        if want("Normal") and s.normal is not None:
            out.normal = rs(s.normal).mean(1)
        if want("DiffCol") and s.albedo is not None:
            out.diffuse_color = rs(s.albedo).mean(1)
        if want("LC Environment") or want("LC Direct") or want("LC Indirect"):
            env_px = rs(s.environment).mean(1)
            ind_px = rs(s.indirect).mean(1)
            out.environment = env_px
            out.indirect = ind_px
            out.direct = np.maximum(combined[:, :3] - env_px - ind_px, 0.0)
        if want("Mist") and s.mist is not None:
            out.mist = rs(s.mist).mean(1).astype(np.float32)
        for attr in ("object_index", "material_index"):
            if getattr(s, attr) is not None:
                setattr(out, attr, rs(getattr(s, attr))[:, 0].copy())  # the pixel's first sample, as Cycles
        out.shadow_rays = rs(s.rays).sum(1).astype(np.float32)
        out.lights = rs(s.lights).sum(1).astype(np.float32)
        out.cut_size = rs(s.cut).mean(1).astype(np.float32)
        if want("LC Error"):
            out.error = relative_error(rs(s.radiance).sum(-1).astype(np.float64), self.settings)
        if s.recon is not None:
            corner_rays, dec = s.recon
            out.shadow_rays += corner_rays.astype(np.float32)
            d = np.zeros((n_samples, 4))
            d[s.hit] = dec[:, :4]
            tot = rs(d).sum(1)
            out.reconstruction = (tot / np.maximum(tot.sum(1, keepdims=True), 1)).astype(np.float32)
        return out

    def render_adaptive(self, rays_for, npixels, should_stop=lambda: False, on_progress=lambda f: None,
                        wanted=None, width=None):
        """Adaptive sampling of a tile (settings.adaptive_threshold > 0): every pixel gets
        `adaptive_min_samples` samples, then the pixels whose estimated relative error
        (`relative_error`) is above the threshold get as many again, until they are below it
        or have `samples` samples. `rays_for(pixels, spp, offset)` makes the eye rays of tile
        pixels `pixels` (indices), `spp` samples each, numbered from `offset`; `width`: the
        tile's width in pixels (rows of `width`; None: one row).

        A pixel stops only when its whole 3x3 neighbourhood is below the threshold: a variance
        estimated from a few samples is often far too small (a penumbra pixel whose first
        samples all found their lights occluded estimates zero), and its neighbours' estimates
        catch most of those (measured on cornell_box at a 2% threshold: 7.8% relative RMSE
        against Cycles per pixel alone, see README)."""
        st = self.settings
        acc = Accumulator(npixels)
        todo = np.arange(npixels)
        spp = max(1, min(int(st.adaptive_min_samples), st.spp))
        done = 0
        while len(todo):
            cam = rays_for(todo, spp, done)
            s = self.shade_samples(cam, len(todo), spp, should_stop,
                                   lambda f: on_progress(min(1.0, (done + f * spp) / max(st.spp, 1))), wanted=wanted)
            acc.add(todo, cam, s, spp)
            done += spp
            if done >= st.spp:
                break
            err = neighbourhood_max(acc.error(), width or npixels)
            todo = todo[err[todo] > st.adaptive_threshold]
            spp = min(done, st.spp - done)  # doubling
        return acc.passes(wanted, self.settings)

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
        keys = None
        if cam.pixel_id is not None:
            # Other random numbers than the primary layer of the same eye sample: sample indices
            # from 2^31 on (no pixel gets that many samples).
            keys = (cam.pixel_id[s.sample], (cam.sample[s.sample].astype(np.uint64) + (1 << 31)).astype(np.uint32))
        if self.light_count:
            rad, sr, ln, cs, env, ind = self._shade(pos, ns, ng, albedo, material, keys, should_stop, on_progress)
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


#: Darkest pixel value (linear, summed over RGB) the relative error is measured against: a pixel
#: in deep shadow is judged by its absolute noise, not by noise relative to almost nothing.
ERROR_FLOOR = 3e-3


#: LC Error of a pixel whose error cannot be estimated (one sample of a stochastic
#: integrator): 100%, finite so that the pass composites.
UNKNOWN_ERROR = 1.0


def relative_error(lum, settings=None):
    """The estimated relative error of each pixel from its samples' luminances `lum` (npix,
    spp): twice the standard error of the mean (about a 95% bound for an unbiased estimate)
    over the mean (at least ERROR_FLOOR); UNKNOWN_ERROR with one sample; 0 for identical
    samples (a pixel of delta lights only). The deterministic 2005 integrators (whose one
    sample is exact for their point lights) add their error ratio, the bound of the cut."""
    lum = np.asarray(lum, np.float64)
    n = lum.shape[1]
    m = lum.mean(1)
    deterministic = settings is not None and not settings.uses_emitters
    if n >= 2:
        var = np.maximum(lum.var(1, ddof=1), 0.0)
        err = 2.0 * np.sqrt(var / n) / np.maximum(np.abs(m), ERROR_FLOOR)
    else:
        err = np.full(len(m), 0.0 if deterministic else UNKNOWN_ERROR)
    if deterministic and settings.uses_tree:
        err = err + float(settings.error_ratio)
    return err.astype(np.float32)


class Accumulator:
    """Per-pixel sums of samples over the passes of adaptive sampling."""

    def __init__(self, npixels):
        z = lambda *shape: np.zeros((npixels,) + shape)  # noqa: E731
        self.n = z()
        self.radiance, self.environment, self.indirect = z(3), z(3), z(3)
        self.s1, self.s2 = z(), z()
        self.rays, self.lights, self.cut = z(), z(), z()
        self.alpha = z()
        self.depth = np.full(npixels, np.inf)
        self.normal, self.albedo = z(3), z(3)
        self.mist = z()
        self.has = set()  # the optional per-sample values the samples carried (Samples: None when not wanted)
        self.object_index, self.material_index = z(), z()

    def add(self, pixels, cam, s, spp):
        """Samples `s` of tile pixels `pixels` (`spp` contiguous samples each)."""
        k = len(pixels)
        rs = lambda a: a.reshape((k, spp) + a.shape[1:])  # noqa: E731
        lum = rs(s.radiance.astype(np.float64)).sum(-1)
        new = self.n[pixels] == 0  # the pass that gives these pixels their first sample
        for attr in ("object_index", "material_index"):
            v = getattr(s, attr)
            if v is not None:
                getattr(self, attr)[pixels[new]] = rs(v)[new, 0]  # the pixel's first sample, as Cycles
        self.n[pixels] += spp
        self.radiance[pixels] += rs(s.radiance.astype(np.float64)).sum(1)
        self.environment[pixels] += rs(s.environment.astype(np.float64)).sum(1)
        self.indirect[pixels] += rs(s.indirect.astype(np.float64)).sum(1)
        self.s1[pixels] += lum.sum(1)
        self.s2[pixels] += (lum * lum).sum(1)
        self.rays[pixels] += rs(s.rays).sum(1)
        self.lights[pixels] += rs(s.lights).sum(1)
        self.cut[pixels] += rs(s.cut).sum(1)
        self.alpha[pixels] += rs(s.alpha.astype(np.float64)).sum(1)
        d = rs(np.where(s.data, (s.t + cam.t_offset) * cam.view_z, np.inf)).min(1)
        self.depth[pixels] = np.minimum(self.depth[pixels], d)
        for attr in ("normal", "albedo", "mist", "object_index", "material_index"):
            v = getattr(s, attr)
            if v is None:
                continue
            self.has.add(attr)
            if attr in ("normal", "albedo", "mist"):  # averaged (the indices are the first sample's)
                getattr(self, attr)[pixels] += rs(v.astype(np.float64)).sum(1)

    def error(self, pixels=None):
        sel = slice(None) if pixels is None else pixels
        n, s1, s2 = self.n[sel], self.s1[sel], self.s2[sel]
        m = s1 / np.maximum(n, 1)
        var = np.maximum(s2 - s1 * m, 0.0) / np.maximum(n - 1, 1)
        err = 2.0 * np.sqrt(var / np.maximum(n, 1)) / np.maximum(np.abs(m), ERROR_FLOOR)
        return np.where(n >= 2, err, np.inf)

    def passes(self, wanted, settings):
        want = (lambda name: True) if wanted is None else (lambda name: name in wanted)
        n = np.maximum(self.n, 1)[:, None]
        f32 = lambda a: np.ascontiguousarray(a, np.float32)  # noqa: E731
        combined = np.empty((len(self.n), 4), np.float32)
        combined[:, :3] = self.radiance / n
        combined[:, 3] = self.alpha / n[:, 0]
        out = TilePasses(combined=combined)
        if want("Depth"):
            out.depth = f32(np.where(np.isfinite(self.depth), self.depth, BACKGROUND_DEPTH))
        if want("Normal") and "normal" in self.has:
            out.normal = f32(self.normal / n)
        if want("DiffCol") and "albedo" in self.has:
            out.diffuse_color = f32(self.albedo / n)
        if want("Mist") and "mist" in self.has:
            out.mist = f32(self.mist / n[:, 0])
        for attr in ("object_index", "material_index"):
            if attr in self.has:
                setattr(out, attr, f32(getattr(self, attr)))
        env, ind = self.environment / n, self.indirect / n
        out.environment, out.indirect = f32(env), f32(ind)
        out.direct = f32(np.maximum(combined[:, :3] - env - ind, 0.0))
        out.shadow_rays = f32(self.rays)
        out.lights = f32(self.lights)
        out.cut_size = f32(self.cut / n[:, 0])
        err = self.error()
        out.error = f32(np.where(np.isfinite(err), err, UNKNOWN_ERROR))
        out.samples = f32(self.n)
        return out


def neighbourhood_max(values, width):
    """The largest of each pixel's 3x3 neighbourhood (clipped at the edges) of `values` (n,),
    pixels in rows of `width`."""
    h = len(values) // width
    v = np.asarray(values, np.float64).reshape(h, width)
    p = np.pad(v, 1, mode='edge')
    out = v.copy()
    for dy in range(3):
        for dx in range(3):
            np.maximum(out, p[dy:dy + h, dx:dx + width], out=out)
    return out.ravel()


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
