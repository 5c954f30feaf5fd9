"""The RenderEngine: reads Blender (settings.py, export/), runs the pipeline tile by tile,
writes the passes back, and reports what it simulated and what it measured (stats.py)."""
import json
import math
import time
import traceback

import bpy
import numpy as np

from . import compat, preview, viewport
from . import passes as passes_mod
from .errors import RenderError, core_module
from .export import emitters as emitters_mod
from .export import lights as lights_mod
from .export.camera import camera_rays, render_region
from .export.emission import emissive_lights
from .export.lights import export_lights
from .export.mesh import export_meshes
from .export.unsupported import named_features
from .export.world import export_world
from .pipeline import Renderer, SceneArrays
from .settings import Settings
from .stats import RenderStats
from .wavefront import Cancelled

#: The statistics of the last finished or failed render (`RenderStats.as_dict()`; a failed
#: render holds only {"error": message}). Also printed as `Lightcuts stats: {json}` and stored
#: in the EXR's metadata (field "Lightcuts").
LAST_STATS = {}

#: Eye samples rendered at once, at most: tiles shrink at high sample counts so that memory stays
#: bounded (1-5 KB per sample in flight, measured by bench/memory.py: camera rays, shading points,
#: the core's cut state).
MAX_SAMPLES_PER_TILE = 1 << 16


def tile_side(tile_size, spp):
    """The tile side for `spp` samples per pixel: `tile_size`, or less when its samples would not fit."""
    return max(1, min(int(tile_size), int(math.isqrt(MAX_SAMPLES_PER_TILE // max(1, spp)))))


def _tiles(region, size):
    x0, y0, w, h = region
    for ty in range(y0, y0 + h, size):
        for tx in range(x0, x0 + w, size):
            yield tx, ty, min(size, x0 + w - tx), min(size, y0 + h - ty)


_LIGHT_LABELS = {'POINT': "point lights", 'SPOT': "spot lights", 'AREA': "area lights", 'SUN': "sun lights",
                 'EMISSIVE_MESH': "emissive meshes", 'WORLD': "environment"}


def _emitter_report(ex, world, renderer):
    """The light part of `simulation_report` for the emitter integrators: what they sample."""
    out = {}
    regions = int(renderer.emitters.env_region_count) if renderer.emitters is not None else 0
    for key, label in _LIGHT_LABELS.items():
        sources, n = ex.counts.get(key, (0, 0))
        if key == 'WORLD':
            if world is None or world.kind == 'BLACK':
                out[label] = f"skipped, {world.description if world is not None else 'no world'}"
                continue
            h, w = (ex.env.shape[:2] if ex.env is not None else (0, 0))
            what = f"{regions} regions of a {w}x{h} map ({world.description}{', cached map' if world.cached else ''})"
            if n:
                what += f", and its sun disc as {n} directions"
            out[label] = what + ", sampled per shading point"
        elif key == 'EMISSIVE_MESH':
            out[label] = (f"{n} emitting triangle sides from {sources} material{'s' if sources != 1 else ''}, "
                          f"sampled per shading point") if n else "skipped, no emitting material"
        elif n:
            out[label] = f"{n} emitter{'s' if n != 1 else ''}, sampled per shading point"
    tree = renderer.tree
    if tree is not None:
        out["light trees"] = (f"{tree.tree_count} over {len(renderer.emitters)} emitters, {tree.node_count} nodes, "
                              f"{tree.build_seconds:.3f} s")
    else:
        out["light trees"] = "none (reference integrator)" if renderer.light_count else "none, no lights"
    return out


def simulation_report(lights, world, renderer, wanted, settings):
    """What this render simulates and what it skips, with counts (stats and log)."""
    if settings.uses_emitters and getattr(renderer, "emitter_export", None) is not None:
        out = _emitter_report(renderer.emitter_export, world, renderer)
        extended = int(renderer.emitters.extended_count) if renderer.emitters is not None else 0
        if not settings.bsdf_sampling:
            out["glossy reflections"] = "light samples only (BSDF Sampling off)"
        elif extended:
            out["glossy reflections"] = ("light samples, one BSDF sample per glossy shading point and one cosine "
                                         "sample per shading point with a diffuse part near an emitter or under "
                                         f"the world, by multiple importance sampling ({extended} emitters with an "
                                         "extent)")
        else:
            out["glossy reflections"] = "light samples only (every emitter is a point or a sun of angle 0)"

        return _report_rest(out, renderer, wanted, settings)
    out = {}
    for key, label in _LIGHT_LABELS.items():
        if key in lights.counts:
            sources, points = lights.counts[key]
            unit = "directions" if key in {'SUN', 'WORLD'} else "points"
            what = f"{points} {unit}"
            if key == 'WORLD':
                what += f" ({world.description}{', cached map' if world.cached else ''})"
            elif key == 'EMISSIVE_MESH':
                what += f" from {sources} material{'s' if sources != 1 else ''}"
            else:
                what += f" from {sources}"
            out[label] = what
        elif key == 'WORLD':
            out[label] = f"skipped, {world.description}"
        elif key == 'EMISSIVE_MESH':
            out[label] = "skipped, no emitting material"
    tree = renderer.tree
    kinds = [("omni", 0), ("oriented", 1), ("directional", 2)]
    present = [name for name, k in kinds if lights.kind.size and (lights.kind == k).any()]
    vpls = renderer.vpls
    if vpls is not None and len(vpls.lights):
        present.append("indirect oriented")
    if tree is not None:
        out["light trees"] = f"{tree.tree_count} ({', '.join(present)}), {tree.node_count} nodes, " \
                             f"{tree.build_seconds:.3f} s"
    else:
        out["light trees"] = "none (reference integrator)" if len(lights) else "none, no lights"
    return _report_rest(out, renderer, wanted, settings)


def _report_rest(out, renderer, wanted, settings):
    vpls = renderer.vpls
    bounces = settings.indirect_bounces
    if bounces <= 0:
        out["indirect light"] = f"skipped, no bounces ({settings.bounce_source})"
    elif vpls is None:
        out["indirect light"] = "skipped, no lights or no geometry"
    else:
        out["indirect light"] = (f"{len(vpls.lights)} VPLs from {vpls.paths} light paths, {bounces} "
                                 f"bounce{'s' if bounces != 1 else ''} ({settings.bounce_source}; per bounce "
                                 f"{', '.join(map(str, vpls.per_bounce))}), clamp distance "
                                 f"{settings.vpl_clamp_distance:g}, {vpls.rays} rays, {vpls.seconds:.3f} s")
    out["passes"] = ", ".join(wanted)
    return out


class LightcutsRenderEngine(bpy.types.RenderEngine):
    bl_idname = "LIGHTCUTS"
    bl_label = "Lightcuts"
    bl_use_preview = True  # material, light and world thumbnails (preview.py)
    bl_use_eevee_viewport = True  # Material Preview shading draws with EEVEE
    bl_use_postprocess = True
    bl_use_shading_nodes_custom = False

    # Rendered shading in the 3D viewport (viewport/).
    def view_update(self, context, depsgraph):
        viewport.view_update(self, context, depsgraph)

    def view_draw(self, context, depsgraph):
        viewport.view_draw(self, context, depsgraph)

    def __del__(self):
        try:
            viewport.free(self)
        except ReferenceError:
            pass

    def update_render_passes(self, scene=None, renderlayer=None):
        for name, (ch, chanid, typ) in passes_mod.enabled_passes(renderlayer).items():
            self.register_pass(scene, renderlayer, compat.pass_name(name), ch, chanid, typ)

    def _cancel_requested(self):
        """Esc in Blender (`test_break`). One place, so tests can stand in for the user."""
        return self.test_break()

    def _report_all(self, level, messages):
        for m in messages:
            self.report({level}, "Lightcuts: " + m)
            print(f"Lightcuts {level.lower()}: {m}")

    def render(self, depsgraph):
        """Blender's entry point. Nothing may escape it (see errors.py): a failed render is
        reported as an error, so that Blender writes no frame and `bpy.ops.render.render`
        raises; an unexpected exception is a bug, reported the same way with its traceback
        printed to the console."""
        global LAST_STATS
        try:
            LAST_STATS = self._render(depsgraph).as_dict()
        except RenderError as e:
            LAST_STATS = {"error": str(e)}
            self._fail(str(e))
        except Exception as e:  # noqa: BLE001 (a bug must not crash Blender or save a wrong frame)
            traceback.print_exc()
            msg = f"internal error ({type(e).__name__}: {e}); the traceback is in the console, please report it"
            LAST_STATS = {"error": msg}
            self._fail(msg)

    def _fail(self, message):
        print(f"Lightcuts error: {message}")
        self.error_set("Lightcuts: " + message)
        self.report({'ERROR'}, "Lightcuts: " + message)

    def _render(self, depsgraph):
        """Render and return the RenderStats; raises RenderError when it cannot."""
        scene = depsgraph.scene
        view_layer = depsgraph.view_layer
        if scene.camera is None:
            raise RenderError("the scene has no active camera")
        if scene.camera.type != 'CAMERA' or scene.camera.data.type not in {'PERSP', 'ORTHO'}:
            raise RenderError(f"the active camera '{scene.camera.name}' must be a Perspective or Orthographic camera")
        core_module()
        settings = Settings.from_scene(scene)
        if self.is_preview:
            settings = preview.thumbnail_settings(settings)
        t_start = time.perf_counter()
        size_x, size_y = self.resolution_x, self.resolution_y
        region = render_region(scene, size_x, size_y)
        wanted = passes_mod.enabled_passes(view_layer)
        if self.is_preview:  # a thumbnail shows Combined only
            wanted = {"Combined": wanted["Combined"]}
        for name, (ch, chanid, _typ) in wanted.items():
            if name != "Combined":
                self.add_pass(compat.pass_name(name), ch, chanid, layer=view_layer.name)

        self.update_stats("Lightcuts", "Exporting scene")
        t0 = time.perf_counter()
        mesh = export_meshes(depsgraph)
        blender_lights = export_lights(depsgraph, settings, seed=settings.seed)
        emitters = emissive_lights(mesh, settings.emission_samples, seed=settings.seed)
        self.update_stats("Lightcuts", "Exporting world")
        # View Layer > Override > World replaces the scene's world, as in Cycles.
        scene_world = getattr(view_layer, "world_override", None) or scene.world
        try:
            world, world_lights = export_world(scene_world, scene.frame_current, settings.environment_lights,
                                               settings.environment_resolution,
                                               bake=preview.bake if self.is_preview else None)
        except RuntimeError as e:
            raise RenderError(f"world '{scene_world.name}': {e}") from e
        lights = lights_mod.concatenate([blender_lights, emitters, world_lights])
        emitter_export = None
        if settings.uses_emitters:
            # The emitters themselves; the point lights above still emit the photons of VPLs.
            emitter_export = emitters_mod.concatenate([emitters_mod.blender_lights(depsgraph),
                                                       emitters_mod.mesh_emitters(mesh),
                                                       emitters_mod.world_emitters(world)])
        t_export = time.perf_counter() - t0
        warnings = list(mesh.warnings) + list(lights.warnings) + list(world.warnings) + \
            named_features(scene, view_layer, depsgraph.objects)
        self._report_all('WARNING', warnings)
        if mesh.triangle_count == 0:
            self._report_all('WARNING', ["nothing to render: no visible geometry"])
        if len(lights) == 0:
            self._report_all('WARNING', ["the scene has no lights: the image is black"])

        self.update_stats("Lightcuts", "Building ray tracing scene, indirect light (VPLs) and light trees")
        renderer = Renderer(SceneArrays(mesh=mesh, lights=lights, world=world, emitters=emitter_export,
                                        film_transparent=settings.film_transparent,
                                        transparent_max_bounces=settings.transparent_max_bounces,
                                        mist=passes_mod.mist_settings(scene_world)), settings)
        self._report_all('WARNING', renderer.warnings)
        warnings += renderer.warnings
        simulated = simulation_report(lights, world, renderer, wanted, settings)
        if renderer.transparency is not None:
            simulated["see-through surfaces"] = renderer.transparency.describe()
            if settings.indirect_bounces > 0:
                late = ["indirect light: photons treat see-through surfaces as opaque (VPLs on them are not "
                        "weighted by their alpha)"]
                warnings += late
                self._report_all('WARNING', late)
        print("Lightcuts simulated: " + "; ".join(f"{k}: {v}" for k, v in simulated.items()))
        spp = settings.spp
        # Every view of the render (stereo: 'left' and 'right'; mono: one view ''), its tiles in turn.
        # Adaptive passes shade at most the largest pass at once (the rest of the samples follow).
        views = self._views()
        tiles = [(view,) + tile for view in views for tile in _tiles(region, tile_side(settings.tile_size, spp))]
        done = 0
        cancelled = False
        t_render0 = time.perf_counter()

        def stats_now(tiles_done):
            return RenderStats(
                integrator=settings.integrator, resolution=[size_x, size_y], region=list(region),
                samples_per_pixel=spp, threads=renderer.threads, point_lights=len(lights),
                lights_by_type={k: {"sources": v[0], "points": v[1]} for k, v in lights.counts.items()},
                triangles=int(mesh.triangle_count), indirect_bounces=settings.indirect_bounces,
                vpl_clamp_distance=settings.vpl_clamp_distance, vpl_glossy_clamp=settings.vpl_glossy_clamp,
                error_ratio=settings.error_ratio if settings.uses_tree else 0.0,
                max_cut_size=settings.max_cut_size if settings.uses_tree else renderer.light_count,
                export_seconds=t_export, render_seconds=time.perf_counter() - t_start, tiles_done=tiles_done,
                tiles=len(tiles), cancelled=cancelled, warnings=warnings, simulated=simulated,
                world={"kind": world.kind, "description": world.description, "bake_seconds": world.bake_seconds,
                       "cached": world.cached},
                counters=renderer.stats,
                emitters=renderer.light_count if settings.uses_emitters else 0,
                reconstruction=(renderer.stats.reconstruction.summary(renderer.stats.shadow_rays,
                                                                      region[2] * region[3], spp)
                                if settings.integrator == 'RECONSTRUCTION' else None))

        # The evaluated camera: `blender -b -f N` does not move the original objects to frame N.
        camera = scene.camera.evaluated_get(depsgraph)
        view_camera = {}
        try:
            for i, (view, tx, ty, tw, th) in enumerate(tiles):
                if self._cancel_requested():
                    cancelled = True
                    break
                if view not in view_camera:
                    view_camera[view] = self._view_camera(camera, view)
                matrix, shift_x = view_camera[view]
                base = i / len(tiles)

                def progress(f, base=base):
                    self.update_progress(base + f / len(tiles))

                el = max(time.perf_counter() - t_render0, 1e-9)
                self.update_stats("Lightcuts", f"Tile {i + 1}/{len(tiles)} | {renderer.light_count} "
                                  f"{'emitters' if settings.uses_emitters else 'point lights'} | "
                                  f"{renderer.stats.shadow_rays / el / 1e6:.2f} M shadow rays/s")
                try:
                    if settings.adaptive:
                        def rays_for(pixels, n, offset, tile=(tx, ty, tw, th)):
                            return camera_rays(scene, camera, size_x, size_y, tile, spp=n, seed=settings.seed,
                                               pixels=pixels, sample_offset=offset, progressive=True,
                                               matrix=matrix, shift_x=shift_x)
                        tile = renderer.render_adaptive(rays_for, tw * th, should_stop=self._cancel_requested,
                                                        on_progress=progress, wanted=wanted, width=tw)
                    else:
                        cam = camera_rays(scene, camera, size_x, size_y, (tx, ty, tw, th), spp=spp,
                                          seed=settings.seed, matrix=matrix, shift_x=shift_x)
                        tile = renderer.render(cam, tw * th, spp, should_stop=self._cancel_requested,
                                               on_progress=progress, wanted=wanted, width=tw)
                except Cancelled:
                    cancelled = True
                    break
                self._write_tile(tx - region[0], ty - region[1], tw, th, view_layer.name, wanted, tile, view)
                done += 1
        finally:
            renderer.close()
        stats = stats_now(done)
        as_json = json.dumps(stats.as_dict())
        print("Lightcuts stats: " + as_json)
        # The statistics in the image's metadata (EXR header "lightcuts.stats"), for farms and scripts:
        # engines add stamp data to the whole image's result (as Cycles does).
        full = self.get_result()
        if full is not None:
            full.stamp_data_add_field("lightcuts.stats", as_json)
        if cancelled:
            self.report({'INFO'}, f"Lightcuts: cancelled after {done}/{len(tiles)} tiles")
        npix = max(region[2] * region[3], 1)
        self.update_stats("Lightcuts", f"Done in {stats.render_seconds:.2f} s | "
                                       f"{renderer.stats.shadow_rays / npix:.1f} shadow rays/pixel")
        return stats

    def _views(self):
        """The views Blender made the render result with: ['left', 'right'] for stereo, [''] mono."""
        result = self.begin_result(0, 0, 1, 1)
        try:
            names = [v.name for v in result.views]
        finally:
            self.end_result(result, cancel=True)
        return names or [""]

    def _view_camera(self, camera, view):
        """(camera matrix or None, shift x or None) of one view: the stereo eye's own camera
        (`camera_model_matrix`, `camera_shift_x`), or the camera's own for a mono render."""
        if not view:
            return None, None
        self.active_view_set(view)
        spherical = bool(self.use_spherical_stereo(camera))
        matrix = np.array(self.camera_model_matrix(camera, use_spherical_stereo=spherical), np.float64)
        return matrix, float(self.camera_shift_x(camera, use_spherical_stereo=spherical))

    def _write_tile(self, x, y, w, h, layer_name, wanted, tile, view=""):
        result = self.begin_result(x, y, w, h, layer=layer_name, view=view)
        try:
            layer = result.layers[0]
            arrays = passes_mod.pass_arrays(tile)
            for name in wanted:
                p = layer.passes.find_by_name(compat.pass_name(name), "")
                if p is None or arrays[name] is None:
                    continue
                data = np.ascontiguousarray(arrays[name], dtype=np.float32)
                p.rect.foreach_set(data.ravel())
        finally:
            self.end_result(result)
