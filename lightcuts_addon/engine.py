"""The RenderEngine: reads Blender, calls export/ and the pipeline, writes passes back."""
import json
import math
import time
import traceback

import bpy
import numpy as np

from . import passes as passes_mod
from .errors import RenderError, core_module
from .export import lights as lights_mod
from .export.camera import camera_rays, render_region
from .export.emission import emissive_lights
from .export.lights import export_lights
from .export.mesh import export_meshes
from .export.world import export_world
from .pipeline import Cancelled, Renderer, SceneArrays, Settings

#: Statistics of the last finished render (also printed and stored in the EXR metadata).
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


def indirect_bounces(scene):
    """(bounces, source): Cycles' Light Paths (min of Max Bounces and Diffuse) when the
    toggle is on and Cycles' settings exist, else the engine's own `indirect_bounces`."""
    s = scene.lightcuts
    cy = getattr(scene, "cycles", None)
    if s.use_cycles_bounces and cy is not None and hasattr(cy, "diffuse_bounces"):
        return max(0, min(int(cy.max_bounces), int(cy.diffuse_bounces))), "Cycles light paths"
    return int(s.indirect_bounces), "engine setting"


def simulation_report(lights, world, renderer, wanted, bounce_source="engine setting"):
    """What this render simulates and what it skips, with counts (stats and log)."""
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
    bounces = renderer.settings.indirect_bounces
    if bounces <= 0:
        out["indirect light"] = f"skipped, no bounces ({bounce_source})"
    elif vpls is None:
        out["indirect light"] = "skipped, no lights or no geometry"
    else:
        out["indirect light"] = (f"{len(vpls.lights)} VPLs from {vpls.paths} light paths, {bounces} "
                                 f"bounce{'s' if bounces != 1 else ''} ({bounce_source}; per bounce "
                                 f"{', '.join(map(str, vpls.per_bounce))}), clamp distance "
                                 f"{renderer.settings.vpl_clamp_distance:g}, {vpls.rays} rays, {vpls.seconds:.3f} s")
    out["passes"] = ", ".join(wanted)
    return out


def reconstruction_stats(st, npix, spp):
    """Fractions of the reconstruction cuts' node decisions and per-pixel / per-eye-ray counts."""
    g = lambda k: getattr(st, "recon_" + k, 0)  # noqa: E731
    nodes = max(g("interpolated") + g("discarded") + g("recursed") + g("shadow_rayed"), 1)
    eye = max(npix * spp, 1)
    return {
        "interpolated": g("interpolated") / nodes, "discarded": g("discarded") / nodes,
        "recursed": g("recursed") / nodes, "shadow_rayed": g("shadow_rayed") / nodes,
        "own_lightcut_eye_rays": g("own_lightcut") / eye,
        "corners": g("corners"), "blocks": g("blocks"), "corner_shadow_rays": g("corner_rays"),
        "eye_rays_per_pixel": spp, "corner_eye_rays_per_pixel": g("corners") / max(npix, 1),
        "shadow_rays_per_eye_ray": (st.shadow_rays - g("corner_rays")) / eye,
        "shadow_rays_per_pixel": st.shadow_rays / max(npix, 1),
    }


class LightcutsRenderEngine(bpy.types.RenderEngine):
    bl_idname = "LIGHTCUTS"
    bl_label = "Lightcuts"
    bl_use_preview = False
    bl_use_postprocess = True
    bl_use_shading_nodes_custom = False

    def update_render_passes(self, scene=None, renderlayer=None):
        for name, (ch, chanid, typ) in passes_mod.enabled_passes(renderlayer).items():
            self.register_pass(scene, renderlayer, name, ch, chanid, typ)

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
            self._render(depsgraph)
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
        global LAST_STATS
        scene = depsgraph.scene
        view_layer = depsgraph.view_layer
        s = scene.lightcuts
        if scene.camera is None:
            raise RenderError("the scene has no active camera")
        if scene.camera.type != 'CAMERA' or scene.camera.data.type not in {'PERSP', 'ORTHO'}:
            raise RenderError(f"the active camera '{scene.camera.name}' must be a Perspective or Orthographic camera")
        core_module()
        t_start = time.perf_counter()
        size_x, size_y = self.resolution_x, self.resolution_y
        region = render_region(scene, size_x, size_y)
        wanted = passes_mod.enabled_passes(view_layer)
        for name, (ch, chanid, _typ) in wanted.items():
            if name != "Combined":
                self.add_pass(name, ch, chanid, layer=view_layer.name)

        self.update_stats("Lightcuts", "Exporting scene")
        t0 = time.perf_counter()
        mesh = export_meshes(depsgraph)
        blender_lights = export_lights(depsgraph, s, seed=s.seed)
        emitters = emissive_lights(mesh, s.emission_samples, seed=s.seed)
        self.update_stats("Lightcuts", "Exporting world")
        try:
            world, world_lights = export_world(scene.world, scene.frame_current, s.environment_lights,
                                               s.environment_resolution)
        except RuntimeError as e:
            raise RenderError(f"world '{scene.world.name}': {e}") from e
        lights = lights_mod.concatenate([blender_lights, emitters, world_lights])
        t_export = time.perf_counter() - t0
        warnings = list(mesh.warnings) + list(lights.warnings) + list(world.warnings)
        self._report_all('WARNING', warnings)
        if mesh.triangle_count == 0:
            self._report_all('WARNING', ["nothing to render: no visible geometry"])
        if len(lights) == 0:
            self._report_all('WARNING', ["the scene has no lights: the image is black"])

        bounces, bounce_source = indirect_bounces(scene)
        settings = Settings(integrator=s.integrator, error_ratio=s.error_ratio, max_cut_size=s.max_cut_size,
                            seed=s.seed, threads=s.threads, indirect_bounces=bounces, vpl_count=s.vpl_count,
                            vpl_clamp_distance=s.vpl_clamp_distance, vpl_glossy_clamp=s.vpl_glossy_clamp)
        settings.pixel_filter, settings.filter_width = s.pixel_filter, s.filter_width
        if s.integrator == 'RECONSTRUCTION':
            from .reconstruction import ReconstructionSettings
            settings.reconstruction = ReconstructionSettings(
                similarity=s.recon_similarity, glossy_coherence=s.recon_glossy_coherence,
                normal_angle=s.recon_normal_angle, depth_ratio=s.recon_depth_ratio,
                shadow_difference=s.recon_shadow_difference, min_corners=s.recon_min_corners,
                verify_fraction=s.recon_verify_fraction)
        self.update_stats("Lightcuts", "Building ray tracing scene, indirect light (VPLs) and light trees")
        renderer = Renderer(SceneArrays(mesh=mesh, lights=lights, world=world,
                                        film_transparent=scene.render.film_transparent), settings)
        simulated = simulation_report(lights, world, renderer, wanted, bounce_source)
        print("Lightcuts simulated: " + "; ".join(f"{k}: {v}" for k, v in simulated.items()))
        spp = max(1, s.samples)
        tiles = list(_tiles(region, tile_side(s.tile_size, spp)))
        done = 0
        cancelled = False
        t_render0 = time.perf_counter()
        try:
            for i, (tx, ty, tw, th) in enumerate(tiles):
                if self._cancel_requested():
                    cancelled = True
                    break
                # The evaluated camera: `blender -b -f N` does not move the original objects to frame N.
                cam = camera_rays(scene, scene.camera.evaluated_get(depsgraph), size_x, size_y, (tx, ty, tw, th),
                                  spp=spp, seed=s.seed)
                base = i / len(tiles)

                def progress(f, base=base):
                    self.update_progress(base + f / len(tiles))

                def stop():
                    return self._cancel_requested()

                el = max(time.perf_counter() - t_render0, 1e-9)
                self.update_stats("Lightcuts", f"Tile {i + 1}/{len(tiles)} | {renderer.light_count} point lights | "
                                  f"{renderer.stats.shadow_rays / el / 1e6:.2f} M shadow rays/s")
                try:
                    tile = renderer.render(cam, tw * th, spp, should_stop=stop, on_progress=progress, wanted=wanted,
                                           width=tw)
                except Cancelled:
                    cancelled = True
                    break
                self._write_tile(tx - region[0], ty - region[1], tw, th, view_layer.name, wanted, tile)
                done += 1
        finally:
            renderer.close()
        t_total = time.perf_counter() - t_start
        st = renderer.stats
        npix = region[2] * region[3]
        LAST_STATS = {
            "integrator": s.integrator,
            "resolution": [size_x, size_y],
            "region": list(region),
            "samples_per_pixel": spp,
            "point_lights": len(lights),
            "vpls": st.vpls,
            "vpl_paths": st.vpl_paths,
            "vpl_rays": st.vpl_rays,
            "vpl_seconds": st.vpl_seconds,
            "indirect_bounces": bounces,
            "vpl_clamp_distance": s.vpl_clamp_distance,
            "vpl_glossy_clamp": s.vpl_glossy_clamp,
            "lights_by_type": {k: {"sources": v[0], "points": v[1]} for k, v in lights.counts.items()},
            "triangles": int(mesh.triangle_count),
            "export_seconds": t_export,
            "render_seconds": t_total,
            "setup_seconds": st.build_seconds,
            "tree_seconds": st.tree_seconds,
            "tree_nodes": st.tree_nodes,
            "tree_bytes_per_light": st.tree_bytes_per_light,
            "error_ratio": s.error_ratio if s.integrator in {'LIGHTCUTS', 'RECONSTRUCTION'} else 0.0,
            "max_cut_size": s.max_cut_size if s.integrator in {'LIGHTCUTS', 'RECONSTRUCTION'} else renderer.light_count,
            "shadow_rays": st.shadow_rays,
            "shadow_rays_per_pixel": st.shadow_rays / max(npix, 1),
            "trace_seconds": st.trace_seconds,
            "core_seconds": st.core_seconds,
            "shadow_rays_per_second": st.shadow_rays / max(st.trace_seconds, 1e-9),
            "tiles_done": done,
            "tiles": len(tiles),
            "cancelled": cancelled,
            "warnings": warnings,
            "simulated": simulated,
            "world": {"kind": world.kind, "description": world.description, "bake_seconds": world.bake_seconds,
                      "cached": world.cached},
        }
        if s.integrator == 'RECONSTRUCTION':
            LAST_STATS["reconstruction"] = reconstruction_stats(st, npix, spp)
        print("Lightcuts stats: " + json.dumps(LAST_STATS))
        if cancelled:
            self.report({'INFO'}, f"Lightcuts: cancelled after {done}/{len(tiles)} tiles")
        self.update_stats("Lightcuts", f"Done in {t_total:.2f} s | {st.shadow_rays / max(npix, 1):.1f} shadow rays/pixel")

    def _write_tile(self, x, y, w, h, layer_name, wanted, tile):
        result = self.begin_result(x, y, w, h, layer=layer_name)
        try:
            layer = result.layers[0]
            arrays = passes_mod.pass_arrays(tile)
            for name in wanted:
                p = layer.passes.find_by_name(name, "")
                if p is None or arrays[name] is None:
                    continue
                data = np.ascontiguousarray(arrays[name], dtype=np.float32)
                p.rect.foreach_set(data.ravel())
            try:
                result.stamp_data_add_field("Lightcuts", f"{len(wanted)} passes")
            except (AttributeError, RuntimeError):
                pass
        finally:
            self.end_result(result)
