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

from . import indirect
from .errors import RenderError
from .export import lights as lights_mod
from .tracer import Tracer, thread_pool

#: Depth Blender writes where a ray hits nothing.
BACKGROUND_DEPTH = 1e10


def _core():
    from .errors import core_module
    return core_module()


@dataclass
class Settings:
    """What the pipeline needs from `scene.lightcuts` (plain values, no bpy)."""
    integrator: str = "REFERENCE"
    error_ratio: float = 0.02
    max_cut_size: int = 1000
    seed: int = 0
    threads: int = 0
    rays_per_batch: int = 1 << 20
    #: Diffuse bounces of indirect light (instant radiosity); 0 = none, no VPLs at all.
    indirect_bounces: int = 0
    #: VPLs to aim for (photon paths = vpl_count / indirect_bounces).
    vpl_count: int = 10000
    #: VPL 1/d^2 clamp distance, scene units (see core ShadingParams::vpl_min_distance).
    vpl_clamp_distance: float = 0.1
    #: VPL glossy clamp, in multiples of a white diffuse surface's material term 1/pi
    #: (core ShadingParams::vpl_max_material); values below 1 count as 1, 0 = off.
    vpl_glossy_clamp: float = 16.0
    #: Pixel filter: 'BOX' or 'BLACKMAN_HARRIS' (width in pixels; see `filter_weights`).
    pixel_filter: str = "BOX"
    filter_width: float = 1.5
    #: Thresholds of the reconstruction cuts (`reconstruction.ReconstructionSettings`; None = defaults).
    reconstruction: object = None


@dataclass
class Stats:
    shadow_rays: int = 0
    eye_rays: int = 0
    trace_seconds: float = 0.0
    core_seconds: float = 0.0
    batches: int = 0
    build_seconds: float = 0.0
    tree_seconds: float = 0.0
    tree_nodes: int = 0
    tree_bytes_per_light: float = 0.0
    vpls: int = 0
    vpl_paths: int = 0
    vpl_rays: int = 0
    vpl_seconds: float = 0.0

    def as_dict(self):
        return dict(self.__dict__)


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


@dataclass
class SceneArrays:
    """The exported scene, as the pipeline consumes it."""
    mesh: object  # export.mesh.MeshExport
    lights: object  # export.lights.LightExport
    world: object = None  # export.world.WorldExport (None: black)
    film_transparent: bool = False
    warnings: list = field(default_factory=list)


class Cancelled(Exception):
    pass


class Renderer:
    """Everything built once per render: Embree scenes, core light set, scale."""

    def __init__(self, scene: SceneArrays, settings: Settings):
        t0 = time.perf_counter()
        self.scene = scene
        self.settings = settings
        self.stats = Stats()
        mesh = scene.mesh
        self.pool = thread_pool(settings.threads or None)
        # One thread that hands shadow-ray batches to the pool, so tracing overlaps the core.
        self._dispatch = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lightcuts-dispatch")
        threads = settings.threads or None
        self.camera_tracer = Tracer.subset(mesh.vertices, mesh.triangles, mesh.visible_camera, threads, self.pool)
        if mesh.casts_shadow.all():
            self.shadow_tracer = (self.camera_tracer if mesh.visible_camera.all()
                                  else Tracer(mesh.vertices, mesh.triangles, threads, self.pool))
        else:
            self.shadow_tracer = Tracer.subset(mesh.vertices, mesh.triangles, mesh.casts_shadow, threads, self.pool)
        lx = scene.lights
        core = _core()
        # Scene scale sets the ray offsets and the 1/d^2 clamp (from the robust extent of the
        # geometry: one stray vertex far away must not make them 10^6 times too large), and the
        # length of rays to infinity (from everything). VPLs lie on the geometry.
        self.diagonal, self.far, self.extent = scene_scale(mesh.vertices, mesh.triangles, lx.position[lx.kind != 2])
        self.ray_epsilon = 1e-6 * self.diagonal
        self.min_distance = 1e-5 * self.diagonal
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
        if settings.integrator in ("LIGHTCUTS", "RECONSTRUCTION") and self.light_count:
            self.tree = core.LightTree(self.lights, seed=settings.seed, threads=settings.threads)
            self.stats.tree_seconds = self.tree.build_seconds
            self.stats.tree_nodes = self.tree.node_count
            self.stats.tree_bytes_per_light = self.tree.bytes_per_light
        self.stats.build_seconds = time.perf_counter() - t0

    def close(self):
        self._dispatch.shutdown(wait=True)
        self.pool.shutdown(wait=False)

    # -- shading points -------------------------------------------------------------------
    def shading_points(self, cam):
        """Hit points of the eye rays: positions, viewer-facing normals, albedo."""
        mesh = self.scene.mesh
        t0 = time.perf_counter()
        prim, u, v, t = self.camera_tracer.intersect(cam.origins, cam.directions, cam.tfar)
        self.stats.trace_seconds += time.perf_counter() - t0
        self.stats.eye_rays += len(prim)
        hit = prim >= 0
        p = prim[hit]
        tri = mesh.triangles[p]
        v0, v1, v2 = (mesh.vertices[tri[:, k]].astype(np.float64) for k in range(3))
        uu, vv = u[hit, None].astype(np.float64), v[hit, None].astype(np.float64)
        ww = 1.0 - uu - vv
        # Barycentric position is more accurate than o + t d far from the camera.
        pos = ww * v0 + uu * v1 + vv * v2
        ng = np.cross(v1 - v0, v2 - v0)
        ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-300)
        cn = mesh.corner_normals[p].astype(np.float64)
        ns = ww * cn[:, 0] + uu * cn[:, 1] + vv * cn[:, 2]
        nlen = np.linalg.norm(ns, axis=1, keepdims=True)
        ns = np.where(nlen > 1e-12, ns / np.maximum(nlen, 1e-300), ng)
        d = cam.directions[hit].astype(np.float64)
        # Two-sided surfaces as in Cycles: flip both normals towards the viewer.
        flip = np.sum(ng * d, axis=1) > 0
        ng[flip] *= -1.0
        ns[flip] *= -1.0
        mat = mesh.material[p]
        albedo = mesh.albedo[mat] if len(mesh.albedo) else np.zeros((len(p), 3), np.float32)
        emitted = np.zeros((len(p), 3), np.float32)
        textured = [m for m, info in enumerate(mesh.materials) if info.albedo_texture is not None or
                    info.emission_texture is not None]
        need_uv = bool(textured) and len(p)
        uv = None
        if need_uv:
            tuv = mesh.uvs[p].astype(np.float64)
            uv = ww * tuv[:, 0] + uu * tuv[:, 1] + vv * tuv[:, 2]
            albedo = albedo.copy()
        # Glossy materials: per-point kind and parameters for the core (None: all diffuse).
        material = None
        if len(mesh.material_kind) and mesh.material_kind.max() > 0:
            material = (np.ascontiguousarray(-d, np.float32), mesh.material_kind[mat].copy(),
                        mesh.material_params[mat].copy())
        for m in textured:
            sel = mat == m
            if not sel.any():
                continue
            info = mesh.materials[m]
            if info.albedo_texture is not None:
                base = np.clip(info.albedo_texture.sample(uv[sel]), 0.0, 1.0)
                if info.kind == 0:
                    albedo[sel] = base
                else:
                    material[2][sel, :3] = base
                    metallic = info.params[3] if info.kind == 1 else 1.0
                    albedo[sel] = base * (1.0 - metallic)
        # Emission seen directly by the camera, on the sides the material emits from.
        if len(mesh.emission) and mesh.emission.max() > 0:
            em = mesh.emission[mat].astype(np.float32)
            for m in textured:
                info = mesh.materials[m]
                sel = mat == m
                if info.emission_texture is not None and sel.any():
                    em[sel] *= info.emission_texture.sample(uv[sel])
            sides = np.array([{'FRONT': 1, 'BACK': -1}.get(i.emission_sides, 2) for i in mesh.materials])[mat]
            # Front = the side Blender's normal points to; `flip` marks hits from that side.
            front = np.sum(cn.sum(1) * d, axis=1) < 0
            emitted = np.where(((sides == 2) | ((sides == 1) & front) | ((sides == -1) & ~front))[:, None], em, 0.0)
        return hit, t, (np.ascontiguousarray(pos, np.float32), np.ascontiguousarray(ns, np.float32),
                        np.ascontiguousarray(ng, np.float32), np.ascontiguousarray(albedo, np.float32)), \
            emitted.astype(np.float32), material

    def _integrator(self, pos, ns, ng, albedo, material=None):
        core = _core()
        s = self.settings
        params = core.ShadingParams(min_distance=self.min_distance, ray_epsilon=self.ray_epsilon, far=self.far,
                                    vpl_clamp_distance=float(s.vpl_clamp_distance),
                                    vpl_glossy_clamp=indirect.vpl_glossy_clamp(s.vpl_glossy_clamp))
        extra = {}
        if material is not None:
            extra.update(view=material[0], material_kind=material[1], material_params=material[2])
        points = core.ShadingInput(pos, ns, ng, albedo, **extra)
        if s.integrator == "LIGHTCUTS":
            return core.Integrator.lightcuts(self.tree, points, params, error_ratio=s.error_ratio,
                                             max_cut_size=s.max_cut_size, threads=s.threads)
        return core.Integrator.reference(self.lights, points, params, threads=s.threads)

    # -- the wavefront loop ---------------------------------------------------------------
    #: Shading points per group below which a region runs as one group (no pipelining).
    PIPELINE_MIN_POINTS = 2048

    def _trace(self, batch):
        t0 = time.perf_counter()
        o, d, tf = batch
        vis = ~self.shadow_tracer.occluded(o, d, tf)
        self.stats.trace_seconds += time.perf_counter() - t0
        return vis

    def _run_wavefront(self, pos, ns, ng, albedo, material, should_stop, on_progress):
        """Drive the core's integrators to completion with Embree visibility.

        The points are split in two groups whose waves alternate: while Embree traces one
        group's batch (on the pool, dispatched from a helper thread), the core builds the
        other group's next batch. Both release the GIL. Each group's result depends only on
        its own rays, so the output is the same whatever the timing."""
        n = len(pos)
        groups = 2 if n >= 2 * self.PIPELINE_MIN_POINTS else 1
        cuts = np.linspace(0, n, groups + 1).astype(np.int64)
        integs = [self._integrator(pos[a:b], ns[a:b], ng[a:b], albedo[a:b],
                                   None if material is None else tuple(np.ascontiguousarray(x[a:b]) for x in material))
                  for a, b in zip(cuts[:-1], cuts[1:])]
        budget = max(1, self.settings.rays_per_batch // groups)
        inflight = {}

        def launch(i):
            t0 = time.perf_counter()
            batch = integs[i].next_rays(budget)
            self.stats.core_seconds += time.perf_counter() - t0
            if batch is not None:
                inflight[i] = (self._dispatch.submit(self._trace, batch), len(batch[2]))

        for i in range(groups):
            launch(i)
        while inflight:
            for i in sorted(inflight):
                fut, k = inflight.pop(i)
                vis = fut.result()
                t0 = time.perf_counter()
                integs[i].set_visibility(vis)
                self.stats.core_seconds += time.perf_counter() - t0
                self.stats.shadow_rays += k
                self.stats.batches += 1
                launch(i)
            on_progress(float(np.mean([g.progress() for g in integs])))
            if should_stop():
                for fut, _ in inflight.values():
                    fut.result()  # let Embree finish the batches in flight before unwinding
                raise Cancelled()
        parts = [g.result() + (g.environment(), g.indirect()) for g in integs]
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(6))

    # -- one region -----------------------------------------------------------------------
    def render(self, cam, npixels, spp, should_stop=lambda: False, on_progress=lambda f: None, wanted=None,
               width=None):
        """Shade every eye ray of `cam` and reduce the samples to `npixels` pixels.

        `wanted`: pass names to compute (None = all); the others are not computed.
        Raises Cancelled when `should_stop()` turns true (checked after every batch)."""
        want = (lambda name: True) if wanted is None else (lambda name: name in wanted)
        hit, t, (pos, ns, ng, albedo), emitted, material = self.shading_points(cam)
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
            rad, sr, ln, cs, env, ind = self._run_wavefront(pos, ns, ng, albedo, material, should_stop, on_progress)
        if len(pos) and self.light_count:
            radiance[hit] = rad
            environment[hit] = env
            indirect_s[hit] = ind
            rays[hit], lights[hit], cut[hit] = sr, ln, cs
        radiance[hit] += emitted
        world = self.scene.world
        if world is not None and world.kind != 'BLACK' and not self.scene.film_transparent and (~hit).any():
            # The world seen where eye rays leave the scene (Cycles' background).
            bg = world.radiance(cam.directions[~hit])
            radiance[~hit] += bg
            environment[~hit] += bg
        for a in (radiance, environment, indirect_s):
            if not np.isfinite(a).all():
                # Never let a NaN/Inf reach a pixel; a bug upstream must not poison the compositor.
                # Inputs are saturated (lights.MAX_INTENSITY), so an overflow is an extremely bright
                # pixel: it stays the largest float32, not black.
                np.nan_to_num(a, copy=False, nan=0.0, posinf=np.finfo(np.float32).max, neginf=0.0)
        # Samples of a pixel are contiguous: reduce with a reshape (box filter).
        rs = lambda a: a.reshape((npixels, spp) + a.shape[1:])  # noqa: E731
        alpha = rs(hit.astype(np.float32)).mean(1) if self.scene.film_transparent else np.ones(npixels, np.float32)
        combined = np.empty((npixels, 4), np.float32)
        fw = filter_weights(self.settings.pixel_filter, self.settings.filter_width, spp, self.settings.seed)
        combined[:, :3] = rs(radiance).mean(1) if fw is None else np.einsum('s,psc->pc', fw, rs(radiance))
        combined[:, 3] = alpha
        out = TilePasses(combined=combined)
        if want("Depth"):
            # Planar depth of the nearest sample, as Blender's Depth pass.
            depth = rs(np.where(hit, (t + cam.t_offset) * cam.view_z, np.inf)).min(1)
            out.depth = np.where(np.isfinite(depth), depth, BACKGROUND_DEPTH).astype(np.float32)
        if want("Normal"):
            normal_s = np.zeros((n_samples, 3), np.float32)
            normal_s[hit] = ns
            out.normal = rs(normal_s).mean(1)
        if want("DiffCol"):
            dcol_s = np.zeros((n_samples, 3), np.float32)
            dcol_s[hit] = albedo
            out.diffuse_color = rs(dcol_s).mean(1)
        if want("LC Environment") or want("LC Direct") or want("LC Indirect"):
            env_px = rs(environment).mean(1)
            ind_px = rs(indirect_s).mean(1)
            out.environment = env_px
            out.indirect = ind_px
            out.direct = np.maximum(combined[:, :3] - env_px - ind_px, 0.0)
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

    # -- reconstruction cuts (integrator 'RECONSTRUCTION') ---------------------------------
    def _reconstruction(self, cam, npixels, spp, width, hit, t, pts, material, should_stop, on_progress):
        """Reconstruction-cut shading (`reconstruction.shade`); counts its decisions in stats."""
        from . import reconstruction as recon_mod
        if width is None:
            width = int(round(np.sqrt(npixels)))
            if width * width != npixels:
                raise ValueError("render(width=...) is needed for the RECONSTRUCTION integrator")
        rs = self.settings.reconstruction or recon_mod.ReconstructionSettings()
        (rad, sr, ln, cs, env, ind), corner_rays, dec, info = recon_mod.shade(
            self, cam, width, spp, hit, t, pts, material, rs, should_stop, on_progress, Cancelled)
        st = self.stats
        for k, name in enumerate(("recon_interpolated", "recon_discarded", "recon_recursed", "recon_shadow_rayed",
                                  "recon_own_lightcut")):
            setattr(st, name, getattr(st, name, 0) + int(dec[:, k].sum()))
        for k, v in info.items():
            setattr(st, "recon_" + k, getattr(st, "recon_" + k, 0) + v)
        st.recon_corner_rays = getattr(st, "recon_corner_rays", 0) + int(corner_rays.sum())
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
    from .export.camera import stratified_offsets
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
