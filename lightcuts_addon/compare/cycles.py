"""Rendering the two engines for a comparison (bpy): Cycles set to what Lightcuts computes,
the scene's settings saved and restored, Cycles' time against samples per pixel."""
import time

import numpy as np

from .images import read_exr

CYCLES_CHANGED = ("device", "samples", "seed", "use_animated_seed", "use_denoising", "use_adaptive_sampling",
                  "time_limit", "filter_width", "pixel_filter_type", "max_bounces", "diffuse_bounces",
                  "glossy_bounces", "transmission_bounces", "volume_bounces", "transparent_max_bounces",
                  "min_light_bounces", "min_transparent_bounces", "use_guiding", "use_light_tree",
                  "sample_clamp_direct", "sample_clamp_indirect", "film_exposure")


class SceneState:
    """Record the settings the comparison changes and put them back afterwards."""
    RENDER = ("engine", "filepath", "resolution_percentage")
    IMAGE = ("media_type", "file_format", "color_depth", "exr_codec")

    def __init__(self, scene):
        self.scene = scene

    def __enter__(self):
        sc = self.scene
        self.render = {k: getattr(sc.render, k) for k in self.RENDER if hasattr(sc.render, k)}
        self.image = {k: getattr(sc.render.image_settings, k) for k in self.IMAGE
                      if hasattr(sc.render.image_settings, k)}
        self.cycles = {k: getattr(sc.cycles, k) for k in CYCLES_CHANGED if hasattr(sc.cycles, k)}
        self.lightcuts = {k: getattr(sc.lightcuts, k) for k in ("integrator", "error_ratio")}
        self.world = sc.world
        return self

    def __exit__(self, *exc):
        sc = self.scene
        sc.world = self.world
        for k, v in self.cycles.items():
            try:
                setattr(sc.cycles, k, v)
            except (AttributeError, TypeError, ValueError):
                pass
        for k, v in self.lightcuts.items():
            setattr(sc.lightcuts, k, v)
        # media_type first: it decides which file formats are valid.
        for k, v in self.image.items():
            try:
                setattr(sc.render.image_settings, k, v)
            except (AttributeError, TypeError, ValueError):
                pass
        for k, v in self.render.items():
            setattr(sc.render, k, v)
        return False


def _exr_settings(scene, path):
    s = scene.render.image_settings
    if hasattr(s, "media_type"):
        s.media_type = 'MULTI_LAYER_IMAGE'
    s.file_format = 'OPEN_EXR_MULTILAYER'
    s.color_depth = '32'
    scene.render.filepath = str(path)


def _save_view_png(scene, path):
    """The last render through the scene's view transform, as PNG (for viewing only)."""
    import bpy
    s = scene.render.image_settings
    saved = {k: getattr(s, k) for k in ("media_type", "file_format", "color_depth") if hasattr(s, k)}
    try:
        if hasattr(s, "media_type"):
            s.media_type = 'IMAGE'
        s.file_format = 'PNG'
        s.color_depth = '8'
        bpy.data.images['Render Result'].save_render(str(path), scene=scene)
    finally:
        for k, v in saved.items():
            try:
                setattr(s, k, v)
            except (TypeError, ValueError):
                pass


def _render(scene, exr_path, png_path=None):
    import bpy
    _exr_settings(scene, exr_path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    wall = time.perf_counter() - t0
    if png_path is not None:
        _save_view_png(scene, png_path)
    return read_exr(exr_path), wall


def _engine_module():
    """The installed add-on's engine module (its LAST_STATS are the ones that get updated)."""
    from .. import engine
    return engine


def set_light_paths(scene, bounces=0):
    """Light Paths (scene.cycles) asking for direct light plus `bounces` diffuse bounces, read by
    Cycles and by Lightcuts alike (its indirect light follows them), so that both engines are
    asked for the same light."""
    c = scene.cycles
    # Transparent bounces stay as the scene has them: Lightcuts passes see-through surfaces as many
    # times (transparency.py); min_transparent_bounces at the bound: no Russian roulette.
    for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                 "volume_bounces", "min_light_bounces"):
        if hasattr(c, attr):
            setattr(c, attr, 0)
    if hasattr(c, "min_transparent_bounces"):
        c.min_transparent_bounces = c.transparent_max_bounces
    if bounces:
        c.max_bounces = c.diffuse_bounces = int(bounces)
        # Lightcuts gathers VPL light at any receiver, glossy ones too: in Cycles' terms the
        # camera ray's first scatter on a glossy surface is a glossy bounce.
        c.glossy_bounces = 1


def configure_cycles(scene, samples, seed, world=None, bounces=0, pixel_filter=None):
    """Cycles set to what Lightcuts computes: direct light plus `bounces` diffuse bounces (the
    indirect light Lightcuts simulated with VPLs), no denoising; `world` is the world Cycles
    sees (None: black, for engines that do not simulate world light). `pixel_filter`: 'POINT'
    (the pixel centre, the truth of a 1-sample render) or 'BOX' (the pixel's area); None picks
    the one that matches the scene's own Lightcuts samples."""
    if pixel_filter is None:
        pixel_filter = 'POINT' if scene.lightcuts.samples <= 1 else 'BOX'
    if pixel_filter not in ('POINT', 'BOX'):
        raise ValueError(f"pixel_filter must be 'POINT' or 'BOX', not {pixel_filter!r}")
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = int(samples)
    c.seed = int(seed)
    c.use_animated_seed = False
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.time_limit = 0.0
    if pixel_filter == 'POINT':
        # Point samples at pixel centres, like 1-spp Lightcuts. Not a narrow Box: Cycles' sync
        # forces a Box filter's width to 1 pixel whatever filter_width says.
        c.pixel_filter_type = 'GAUSSIAN'
        c.filter_width = 0.01
    else:
        c.pixel_filter_type = 'BOX'  # Lightcuts' jittered strata are box filtered
        c.filter_width = 1.0
    set_light_paths(scene, bounces)
    for attr in ("use_guiding", "use_light_tree"):
        if hasattr(c, attr):
            setattr(c, attr, attr == "use_light_tree")
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    if hasattr(c, "film_exposure"):
        c.film_exposure = 1.0
    scene.world = world


def render_cycles(scene, samples, seed, exr_path, png_path=None, world=None, bounces=0, pixel_filter=None):
    """(linear RGB (h, w, 3), wall seconds)."""
    configure_cycles(scene, samples, seed, world, bounces, pixel_filter)
    passes, wall = _render(scene, exr_path, png_path)
    return passes["Combined"][..., :3], wall


def render_lightcuts(scene, exr_path, png_path=None, **settings):
    """(passes dict, engine stats dict, wall seconds) with the scene's Lightcuts settings
    overridden by `settings`."""
    scene.render.engine = 'LIGHTCUTS'
    for k, v in settings.items():
        setattr(scene.lightcuts, k, v)
    passes, wall = _render(scene, exr_path, png_path)
    return passes, dict(_engine_module().LAST_STATS), wall


class CyclesTiming:
    """Wall time of Cycles against samples per pixel, t = a + b * spp, fitted on the renders
    made so far (sync, BVH and file writing are the constant part)."""

    def __init__(self):
        self.points = []

    def add(self, spp, seconds):
        self.points.append((float(spp), float(seconds)))

    def fit(self):
        if len(self.points) < 2 or len({p[0] for p in self.points}) < 2:
            s, t = self.points[-1]
            return 0.0, t / max(s, 1.0)
        s = np.array([p[0] for p in self.points])
        t = np.array([p[1] for p in self.points])
        b, a = np.polyfit(s, t, 1)
        b = max(b, 1e-6)
        return max(a, 0.0), b

    def samples_for(self, seconds, lo=1, hi=1 << 16):
        """Samples expected to take `seconds`: interpolated between the two measured renders
        around it (Cycles' time is not quite linear at a few samples), else the line fit."""
        pts = sorted(self.points)
        for (s0, t0), (s1, t1) in zip(pts, pts[1:]):
            if t0 <= seconds <= t1 and t1 > t0 and s1 > s0:
                return int(np.clip(round(s0 + (seconds - t0) * (s1 - s0) / (t1 - t0)), lo, hi))
        a, b = self.fit()
        return int(np.clip(round((seconds - a) / b), lo, hi))


def scene_issues(scene):
    """Things in the scene Lightcuts does not render as Cycles does (the engine's own export
    warnings are added after its render)."""
    import bpy

    from ..export.unsupported import named_features
    view_layer = bpy.context.view_layer if bpy.context.scene == scene else scene.view_layers[0]
    issues = named_features(scene, view_layer, [ob for ob in view_layer.objects if not ob.hide_render])
    c = scene.cycles
    if abs(getattr(c, "film_exposure", 1.0) - 1.0) > 1e-6:
        issues.append(f"Cycles film exposure {c.film_exposure:g} is a Cycles-only setting: compared at 1")
    return issues


def world_for_cycles(scene, lc_stats):
    """(world Cycles renders with, issue text or None). The world stays when the Lightcuts
    render simulated it; otherwise it is switched off in Cycles too and named."""
    world = scene.world
    if world is None:
        return None, None
    info = lc_stats.get("world")
    if info is not None:  # an engine that exports the world reports what it made of it
        if info.get("kind") in ("CONSTANT", "MAP"):
            return world, None
        if info.get("kind") == "BLACK":
            return None, None
        return None, (f"world '{world.name}': not simulated by Lightcuts ({info.get('description')}), "
                      "switched off in Cycles too")
    black = getattr(_engine_module(), "_world_is_black", lambda w: True)(world)
    if black:
        return None, None
    return None, (f"world '{world.name}' emits light: Lightcuts does not simulate world light, "
                  "so it is switched off in Cycles for this comparison (both images lack it)")
