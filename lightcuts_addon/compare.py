"""Compare Lightcuts with Cycles: same scene, camera and resolution; accuracy against time.

Renders a converged Cycles reference, Lightcuts with the scene's settings, and Cycles at the
same wall time as the Lightcuts render, then writes both images, their differences (x1 and
x16), a false-colour shadow-ray image, FLIP error maps and a report (Markdown + JSON) with
render times, shadow rays per pixel, RMSE, relative mean error and FLIP. A sweep mode renders
Lightcuts at several error ratios and Cycles at several sample counts and plots error against
time for both on one chart.

Metrics are computed on linear scene-referred values read back from 32-bit float EXRs, never
on PNGs; only the viewing PNGs of the renders go through the scene's view transform.

Command line (from the repository root, with the .venv python; installs the extension built
in dist/ into a private user directory first, like tools/blender_env.py):

    python -m lightcuts_addon.compare scene.blend [--out DIR] [--reference-samples N | --reference-seconds S]
                                      [--sweep] [--percent P] [--no-equal-time]

Inside Blender: Render Properties > Lightcuts > Compare with Cycles (operators.py).
"""
import argparse
import json
import math
import os
import pathlib
import struct
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------------------------
# Metrics (pure numpy; images are (h, w, 3) linear RGB, top row first)
# --------------------------------------------------------------------------------------------

MEAN_TOLERANCE = 0.01  # |relative error of the image mean| above this is reported as a mismatch


def rmse(img, ref):
    """Root mean square of the difference over every pixel and RGB channel."""
    d = np.asarray(img, np.float64) - np.asarray(ref, np.float64)
    return float(np.sqrt(np.mean(d * d)))


def relative_rmse(img, ref):
    """RMSE divided by the mean of the reference (scale-free)."""
    m = float(np.mean(ref))
    return rmse(img, ref) / m if m > 0 else float("nan")


def relative_mean_error(img, ref):
    """Signed relative error of the image mean: (mean(img) - mean(ref)) / mean(ref). A light
    10% too bright shows as about +0.1; noise averages out."""
    m = float(np.mean(ref))
    return (float(np.mean(img)) - m) / m if m > 0 else float("nan")


def relative_mean_abs_error(img, ref):
    """Mean absolute difference over the mean of the reference (per pixel and channel)."""
    m = float(np.mean(ref))
    return float(np.mean(np.abs(np.asarray(img, np.float64) - ref))) / m if m > 0 else float("nan")


def p99_relative_error(img, ref):
    """99th percentile of the per-pixel relative error of the channel mean; pixels darker than
    1% of the image mean are measured against that floor (as bench/common.py)."""
    a, b = np.asarray(img, np.float64).mean(-1), np.asarray(ref, np.float64).mean(-1)
    floor = max(0.01 * float(b.mean()), 1e-12)
    return float(np.percentile(np.abs(a - b) / np.maximum(b, floor), 99))


def flip_available():
    try:
        import flip_evaluator  # noqa: F401
        return True
    except Exception:  # noqa: BLE001 (missing wheel or broken binary: FLIP is skipped)
        return False


def flip_hdr(img, ref):
    """HDR-FLIP (Andersson et al. 2021, the `flip-evaluator` package) on linear values:
    (mean FLIP, error map (h, w, 3) in [0, 1] with the magma colour map), or (None, None)
    when flip_evaluator is not available. HDR-FLIP tone-maps both images itself (ACES, at
    exposures chosen from the reference's range) and takes the largest LDR-FLIP over them;
    67 pixels per degree (its default viewing condition)."""
    try:
        import flip_evaluator
    except Exception:  # noqa: BLE001
        return None, None
    ref32 = np.ascontiguousarray(np.maximum(ref, 0.0), np.float32)
    img32 = np.ascontiguousarray(np.maximum(img, 0.0), np.float32)
    if not np.any(ref32 > 0):
        # HDR-FLIP picks exposures from the reference; an all-black reference has none.
        same = bool(np.allclose(ref32, img32))
        return (0.0 if same else 1.0), np.zeros(ref32.shape, np.float32)
    err_map, mean, _params = flip_evaluator.evaluate(ref32, img32, "HDR", applyMagma=True)
    return float(mean), np.asarray(err_map, np.float32)


def image_metrics(img, ref, with_flip=True):
    m = {
        "rmse": rmse(img, ref),
        "relative_rmse": relative_rmse(img, ref),
        "relative_mean_error": relative_mean_error(img, ref),
        "relative_mean_abs_error": relative_mean_abs_error(img, ref),
        "p99_relative_error": p99_relative_error(img, ref),
        "flip": None,
    }
    if with_flip:
        m["flip"] = flip_hdr(img, ref)[0]
    m["mean_matches"] = bool(abs(m["relative_mean_error"]) <= MEAN_TOLERANCE)
    return m


# --------------------------------------------------------------------------------------------
# Images (pure numpy + zlib, so they work inside Blender without extra packages)
# --------------------------------------------------------------------------------------------

def srgb_encode(linear):
    """Linear [0, 1] -> sRGB-encoded [0, 1] (the standard sRGB curve, no view transform)."""
    x = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def to_uint8(x):
    return (np.clip(np.asarray(x, np.float64), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def write_png(path, img):
    """Write an (h, w), (h, w, 3) or (h, w, 4) image (uint8, or float in [0, 1]) as PNG."""
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = to_uint8(img)
    if img.ndim == 2:
        img = img[..., None]
    h, w, c = img.shape
    colour_type = {1: 0, 3: 2, 4: 6}[c]
    rows = np.ascontiguousarray(img).reshape(h, w * c)
    raw = b"".join(b"\x00" + rows[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    pathlib.Path(path).write_bytes(png)


def difference_image(img, ref, scale=1.0):
    """|img - ref| per channel, times `scale`, sRGB-encoded and clipped (linear difference,
    shown with the plain sRGB curve so x1 and x16 are comparable across engines)."""
    return srgb_encode(np.abs(np.asarray(img, np.float64) - ref) * scale)


# Stops of a dark-to-bright false-colour ramp (black, purple, red, orange, pale yellow).
_RAMP = np.array([[0.0, 0.0, 0.0], [0.28, 0.07, 0.47], [0.73, 0.21, 0.33],
                  [0.98, 0.55, 0.04], [0.99, 1.0, 0.64]])


def false_colour(values, vmax=None):
    """(h, w) values -> (h, w, 3) colours in [0, 1]: 0 is black, `vmax` (default: the
    maximum) the brightest stop, linear in between."""
    v = np.asarray(values, np.float64)
    vmax = float(np.max(v)) if vmax is None else float(vmax)
    t = np.clip(v / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(v)
    pos = t * (len(_RAMP) - 1)
    i = np.minimum(pos.astype(int), len(_RAMP) - 2)
    f = (pos - i)[..., None]
    return _RAMP[i] * (1.0 - f) + _RAMP[i + 1] * f


def colour_bar(width=256, height=12):
    return false_colour(np.tile(np.linspace(0.0, 1.0, width), (height, 1)), 1.0)


def read_exr(path):
    """{pass name: array (h, w, channels) float64} from a (multi-part) multilayer EXR."""
    import OpenEXR
    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            groups = {}
            for full, ch in part.channels.items():
                bits = full.split(".")  # "ViewLayer.Combined.R"; single-layer files: "R"
                pname = ".".join(bits[1:-1]) if len(bits) >= 3 else (bits[0] if len(bits) == 2 else "Combined")
                groups.setdefault(pname, {})[bits[-1]] = ch.pixels
            for pname, chs in groups.items():
                order = [c for c in "RGBAXYZ" if c in chs] + sorted(set(chs) - set("RGBAXYZ"))
                out[pname] = np.stack([np.asarray(chs[c], np.float64) for c in order], axis=-1)
    return out


# --------------------------------------------------------------------------------------------
# Rendering (bpy)
# --------------------------------------------------------------------------------------------

CYCLES_SETTINGS_TEXT = (
    "Cycles: CPU, {light_paths}, "
    "world {world}, no denoising, no adaptive sampling, no path guiding, no clamping, light tree on, "
    "film exposure 1, fixed seeds (reference seed {ref_seed}, other Cycles renders seed {seed}), "
    "pixel filter {filter}. Lightcuts: the scene's settings ({lc}). Both: the scene's camera and "
    "resolution; metrics on linear scene-referred RGB from 32-bit float EXRs; viewing PNGs of the renders "
    "through the scene's view transform ({view}), difference images with the plain sRGB curve.")


@dataclass
class Options:
    out_dir: str = ""
    reference_samples: int = 1024
    reference_seconds: float = 0.0   # > 0: a time budget for the reference instead of a sample count
    reference_seed: int = 0
    cycles_seed: int = 1             # equal-time and sweep renders: a seed other than the reference's
    equal_time: bool = True
    sweep: bool = False
    sweep_ratios: tuple = (0.005, 0.01, 0.02, 0.05, 0.1)
    sweep_samples: tuple = (1, 2, 4, 8, 16, 32, 64, 128, 256)
    percent: int = 0                 # > 0: override the scene's resolution percentage
    flip: bool = True
    chart: bool = True


def _print_progress(frac, msg):
    print(f"[compare {100 * frac:5.1f}%] {msg}", flush=True)


CYCLES_CHANGED = ("device", "samples", "seed", "use_animated_seed", "use_denoising", "use_adaptive_sampling",
                  "time_limit", "filter_width", "pixel_filter_type", "max_bounces", "diffuse_bounces",
                  "glossy_bounces", "transmission_bounces", "volume_bounces", "transparent_max_bounces",
                  "min_light_bounces", "min_transparent_bounces", "use_guiding", "use_light_tree",
                  "sample_clamp_direct", "sample_clamp_indirect", "film_exposure")


class _SceneState:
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
    from . import engine
    return engine


def configure_cycles(scene, samples, seed, world=None, bounces=0):
    """Cycles set to what Lightcuts computes: direct light plus `bounces` diffuse bounces (the
    indirect light Lightcuts simulated with VPLs), no denoising; `world` is the world Cycles
    sees (None: black, for engines that do not simulate world light)."""
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = int(samples)
    c.seed = int(seed)
    c.use_animated_seed = False
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.time_limit = 0.0
    if scene.lightcuts.samples <= 1:
        c.filter_width = 0.01       # point samples at pixel centres, like 1-spp Lightcuts
    else:
        c.pixel_filter_type = 'BOX'  # Lightcuts' jittered strata are box filtered
        c.filter_width = 1.0
    for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                 "volume_bounces", "transparent_max_bounces", "min_light_bounces", "min_transparent_bounces"):
        if hasattr(c, attr):
            setattr(c, attr, 0)
    if bounces:
        c.max_bounces = c.diffuse_bounces = int(bounces)
        # Lightcuts gathers VPL light at any receiver, glossy ones too: in Cycles' terms the
        # camera ray's first scatter on a glossy surface is a glossy bounce.
        c.glossy_bounces = 1
    for attr in ("use_guiding", "use_light_tree"):
        if hasattr(c, attr):
            setattr(c, attr, attr == "use_light_tree")
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    if hasattr(c, "film_exposure"):
        c.film_exposure = 1.0
    scene.world = world


def render_cycles(scene, samples, seed, exr_path, png_path=None, world=None, bounces=0):
    """(linear RGB (h, w, 3), wall seconds)."""
    configure_cycles(scene, samples, seed, world, bounces)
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
    issues = []
    for ob in scene.objects:
        if ob.type == 'LIGHT' and not ob.hide_render:
            L = ob.data
            if getattr(L, "use_nodes", False) and L.node_tree is not None and len(L.node_tree.nodes) > 2:
                issues.append(f"light '{ob.name}': its shader nodes are ignored by Lightcuts")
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


def _timestamp():
    return time.strftime("%Y-%m-%d %H:%M:%S")


def compare(scene, opts, progress=_print_progress):
    """Run the comparison on `scene` (its camera and resolution) and write every artefact to
    opts.out_dir. Returns the report dict (also written as report.json). The scene's settings
    are restored afterwards."""
    import bpy
    out = pathlib.Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix="lc-compare-"))
    name = pathlib.Path(bpy.data.filepath).stem or scene.name
    # Steps for the progress fraction: warm-up, probe, reference, lightcuts, equal time (x2), sweep.
    n_sweep = (len(opts.sweep_ratios) + len(opts.sweep_samples)) if opts.sweep else 0
    total = 5 + (2 if opts.equal_time else 0) + n_sweep
    step = [0]

    def tick(msg):
        progress(min(step[0] / total, 1.0), msg)
        step[0] += 1

    with _SceneState(scene):
        if opts.percent:
            scene.render.resolution_percentage = int(opts.percent)
        res = [scene.render.resolution_x * scene.render.resolution_percentage // 100,
               scene.render.resolution_y * scene.render.resolution_percentage // 100]
        issues = scene_issues(scene)
        lc_settings = {k: getattr(scene.lightcuts, k) for k in
                       ("integrator", "error_ratio", "max_cut_size", "samples", "area_light_samples",
                        "soft_light_samples", "seed")}
        timing = CyclesTiming()

        # Warm-up: the first render of a process pays one-off costs (kernels, imports, thread pools).
        tick(f"{name}: warm-up renders at {res[0]}x{res[1]}")
        _, warm_stats, _ = render_lightcuts(scene, work / "warm_lc.exr")
        world, world_issue = world_for_cycles(scene, warm_stats)
        if world_issue:
            issues.append(world_issue)
        # Cycles gets the diffuse bounces Lightcuts simulated as VPLs (0: direct light only).
        bounces = int(warm_stats.get("indirect_bounces") or 0)
        render_cycles(scene, 1, opts.cycles_seed, work / "warm.exr", world=world, bounces=bounces)
        tick("Cycles timing probes (1 and 4 samples)")
        for spp in (1, 4):
            timing.add(spp, render_cycles(scene, spp, opts.cycles_seed, work / "probe.exr", world=world,
                                          bounces=bounces)[1])

        ref_samples = int(opts.reference_samples)
        if opts.reference_seconds and opts.reference_seconds > 0:
            ref_samples = timing.samples_for(opts.reference_seconds, lo=16)
        tick(f"Cycles reference: {ref_samples} samples")
        ref, ref_wall = render_cycles(scene, ref_samples, opts.reference_seed, out / "cycles_reference.exr",
                                      out / "cycles_reference.png", world, bounces=bounces)
        timing.add(ref_samples, ref_wall)

        tick(f"Lightcuts: {lc_settings['integrator'].lower()}, error ratio {lc_settings['error_ratio']:g}")
        lc_passes, lc_stats, lc_wall = render_lightcuts(scene, out / "lightcuts.exr", out / "lightcuts.png")
        lc = lc_passes["Combined"][..., :3]
        issues += [w for w in lc_stats.get("warnings", []) if w not in issues]

        tick("metrics and images")
        with_flip = opts.flip and flip_available()
        lc_m = image_metrics(lc, ref, with_flip)
        _write_comparison_images(out, "lightcuts", lc, ref, with_flip)
        rays = lc_passes.get("LC Shadow Rays")
        rays_max = None
        if rays is not None:
            rays = rays[..., 0]
            rays_max = float(rays.max())
            write_png(out / "shadow_rays.png", false_colour(rays, rays_max))
            write_png(out / "shadow_rays_scale.png", colour_bar())

        entries = {
            "cycles_reference": dict(samples=ref_samples, seed=opts.reference_seed, wall_seconds=ref_wall),
            "lightcuts": dict(settings=lc_settings, wall_seconds=lc_wall,
                              render_seconds=lc_stats.get("render_seconds"),
                              shadow_rays_per_pixel=lc_stats.get("shadow_rays_per_pixel"),
                              point_lights=lc_stats.get("point_lights"),
                              shadow_rays_max_per_pixel=rays_max, metrics=lc_m),
        }

        if opts.equal_time:
            n = timing.samples_for(lc_wall)
            tick(f"Cycles at Lightcuts' wall time {lc_wall:.2f} s: {n} samples")
            tried = {}
            while True:
                eq, eq_wall = render_cycles(scene, n, opts.cycles_seed, work / f"eq_{n}.exr",
                                            work / f"eq_{n}.png", world, bounces=bounces)
                timing.add(n, eq_wall)
                tried[n] = (eq, eq_wall)
                if abs(eq_wall - lc_wall) <= 0.1 * lc_wall or len(tried) >= 3:
                    break
                n2 = timing.samples_for(lc_wall)
                if n2 in tried:
                    break
                tick(f"  {n} samples took {eq_wall:.2f} s; again with {n2} samples")
                n = n2
            n = min(tried, key=lambda k: abs(tried[k][1] - lc_wall))  # the closest in time
            eq, eq_wall = tried[n]
            tries = len(tried)
            for ext in ("exr", "png"):
                (work / f"eq_{n}.{ext}").replace(out / f"cycles_equal_time.{ext}")
            step[0] = max(step[0], 5 + 2)
            eq_m = image_metrics(eq, ref, with_flip)
            _write_comparison_images(out, "cycles_equal_time", eq, ref, with_flip)
            a, b = timing.fit()
            # Cycles' error against a reference of another seed is noise of both: sigma^2 (1/n + 1/N).
            mse = eq_m["rmse"] ** 2
            ref_noise = math.sqrt(mse / (1.0 + ref_samples / n)) if n < ref_samples else None
            entries["cycles_equal_time"] = dict(
                samples=n, seed=opts.cycles_seed, wall_seconds=eq_wall, renders_to_match=tries,
                cycles_seconds_fit={"constant": a, "per_sample": b},
                matched=bool(abs(eq_wall - lc_wall) <= 0.15 * lc_wall),
                note=("" if abs(eq_wall - lc_wall) <= 0.15 * lc_wall else
                      f"Cycles cannot match {lc_wall:.2f} s: one sample already takes {eq_wall:.2f} s."
                      if n == 1 and eq_wall > lc_wall else
                      f"The closest of {tries} sample counts tried; Cycles' time moves in steps of "
                      f"about {b:.2f} s per sample here."),
                metrics=eq_m)
            entries["cycles_reference"]["estimated_noise_rmse"] = ref_noise

        sweep = None
        if opts.sweep:
            sweep = _sweep(scene, opts, ref, ref_samples, work, with_flip, tick, world, bounces)
            entries["sweep"] = sweep

    report = {
        "scene": name,
        "blend": bpy.data.filepath,
        "resolution": res,
        "date": _timestamp(),
        "blender": bpy.app.version_string,
        "machine": _machine(),
        "settings_text": CYCLES_SETTINGS_TEXT.format(
            light_paths=(f"direct light and {bounces} diffuse bounce{'s' if bounces != 1 else ''} (max and diffuse "
                         f"bounces {bounces}, glossy, transmission, volume and transparent 0)" if bounces else
                         "direct light only (max, diffuse, glossy, transmission, volume and transparent bounces 0)"),
            ref_seed=opts.reference_seed, seed=opts.cycles_seed,
            world=(f"'{world.name}' as in the scene (Lightcuts simulates it)" if world is not None else "off (black)"),
            filter="point samples at pixel centres (width 0.01)" if lc_settings["samples"] <= 1 else "box, 1 pixel",
            lc=", ".join(f"{k} {v}" for k, v in lc_settings.items()),
            view=f"{scene.view_settings.view_transform}, exposure {scene.view_settings.exposure:g}"),
        "faithful": not issues,
        "lightcuts_simulated": lc_stats.get("simulated"),
        "issues": issues,
        "flip": "HDR-FLIP (flip-evaluator) on linear RGB, 67 ppd" if with_flip else
                "skipped: flip_evaluator is not available",
        **entries,
    }
    chart = None
    if sweep is not None:
        chart = plot_sweep({name: report}, out / "sweep.png") if opts.chart else "skipped by option"
        report["chart"] = chart
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json_default))
    (out / "report.md").write_text(markdown_report(report))
    progress(1.0, f"done: {out / 'report.md'}")
    return report


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def _machine():
    cores = os.cpu_count()
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    except (ValueError, OSError, AttributeError):
        mem = float("nan")
    return f"{cores} cores, {mem:.0f} GiB, CPU only"


def _write_comparison_images(out, stem, img, ref, with_flip):
    write_png(out / f"diff_{stem}.png", difference_image(img, ref, 1.0))
    write_png(out / f"diff_{stem}_x16.png", difference_image(img, ref, 16.0))
    if with_flip:
        fmap = flip_hdr(img, ref)[1]
        if fmap is not None:
            write_png(out / f"flip_{stem}.png", fmap)


def _sweep(scene, opts, ref, ref_samples, work, with_flip, tick, world, bounces=0):
    rows = []
    for r in opts.sweep_ratios:
        tick(f"sweep: Lightcuts error ratio {r:g}")
        passes, st, wall = render_lightcuts(scene, work / "sweep_lc.exr", integrator='LIGHTCUTS', error_ratio=r)
        m = image_metrics(passes["Combined"][..., :3], ref, with_flip)
        rows.append(dict(engine="lightcuts", error_ratio=r, samples=None, wall_seconds=wall,
                         shadow_rays_per_pixel=st.get("shadow_rays_per_pixel"), **m))
    for n in opts.sweep_samples:
        if n * 4 > ref_samples:  # the error against the reference would be mostly the reference's own noise
            continue
        tick(f"sweep: Cycles {n} samples")
        img, wall = render_cycles(scene, n, opts.cycles_seed, work / "sweep_cy.exr", world=world, bounces=bounces)
        m = image_metrics(img, ref, with_flip)
        rows.append(dict(engine="cycles", error_ratio=None, samples=n, wall_seconds=wall,
                         shadow_rays_per_pixel=None, **m))
    return rows


def plot_sweep(reports, path):
    """Error against wall time for Lightcuts (error ratios) and Cycles (samples), one panel per
    scene, RMSE relative to the reference mean on top and FLIP below. Returns the path, or a
    text saying why the chart was skipped."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception as e:  # noqa: BLE001
        return f"skipped: matplotlib is not available ({e.__class__.__name__})"
    names = [n for n, r in reports.items() if r.get("sweep")]
    has_flip = any(row.get("flip") is not None for n in names for row in reports[n]["sweep"])
    nrows = 2 if has_flip else 1
    fig, axes = plt.subplots(nrows, len(names), figsize=(4.2 * len(names), 3.4 * nrows), squeeze=False)
    for j, name in enumerate(names):
        rep = reports[name]
        rows = rep["sweep"]
        for i, (key, label) in enumerate([("relative_rmse", "RMSE / reference mean"), ("flip", "mean FLIP")][:nrows]):
            ax = axes[i][j]
            for engine, colour, marker in (("lightcuts", "tab:orange", "o"), ("cycles", "tab:blue", "s")):
                pts = [(r["wall_seconds"], r[key], r["error_ratio"] if engine == "lightcuts" else r["samples"])
                       for r in rows if r["engine"] == engine and r.get(key) is not None and r[key] > 0]
                if not pts:
                    continue
                pts.sort()
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=marker, color=colour,
                        label="Lightcuts (error ratio)" if engine == "lightcuts" else "Cycles (samples)")
                for x, y, lab in pts:
                    ax.annotate(f"{lab:g}", (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7,
                                color=colour)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel(label)
            if i == 0:
                ref = rep["cycles_reference"]
                ax.set_title(f"{name} {rep['resolution'][0]}x{rep['resolution'][1]} "
                             f"(ref. Cycles {ref['samples']} spp, {ref['wall_seconds']:.0f} s)", fontsize=9)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(str(path), dpi=100)
    plt.close(fig)
    return str(path)


def _fmt(v, spec=".4g"):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return format(v, spec)


def _pct(v):
    return "-" if v is None else f"{100 * v:+.2f}%"


def summary_row(rep):
    """Cells of the one-line summary of a scene (README table and report)."""
    lc, ref = rep["lightcuts"], rep["cycles_reference"]
    eq = rep.get("cycles_equal_time")
    cells = [rep["scene"], f"{rep['resolution'][0]}x{rep['resolution'][1]}",
             f"{ref['samples']} spp, {ref['wall_seconds']:.1f} s",
             f"{lc['wall_seconds']:.2f} s", _fmt(lc["shadow_rays_per_pixel"], ".1f"),
             _fmt(lc["metrics"]["relative_rmse"], ".4f"), _pct(lc["metrics"]["relative_mean_error"]),
             _fmt(lc["metrics"]["flip"], ".4f")]
    if eq:
        cells += [f"{eq['samples']} spp, {eq['wall_seconds']:.2f} s", _fmt(eq["metrics"]["relative_rmse"], ".4f"),
                  _pct(eq["metrics"]["relative_mean_error"]), _fmt(eq["metrics"]["flip"], ".4f"),
                  _closer(lc["metrics"], eq["metrics"])]
    else:
        cells += ["-"] * 5
    cells.append("yes" if rep["faithful"] else "no: " + "; ".join(rep["issues"]))
    return cells


SUMMARY_HEADER = ["scene", "pixels", "Cycles reference", "Lightcuts time", "LC shadow rays/px",
                  "LC rel. RMSE", "LC mean error", "LC FLIP", "Cycles equal time", "Cy rel. RMSE",
                  "Cy mean error", "Cy FLIP", "closer at equal time", "faithful"]


def _closer(lc_m, eq_m):
    key = "flip" if lc_m["flip"] is not None and eq_m["flip"] is not None else "rmse"
    return ("Lightcuts" if lc_m[key] < eq_m[key] else "Cycles") + f" ({'FLIP' if key == 'flip' else 'RMSE'})"


def markdown_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def markdown_report(rep):
    lc, ref = rep["lightcuts"], rep["cycles_reference"]
    eq = rep.get("cycles_equal_time")
    img = '<img src="{0}" width="{1}" style="image-rendering: pixelated" title="{0}">'
    w = max(256, rep["resolution"][0])
    L = [f"# Lightcuts against Cycles: {rep['scene']}", "",
         f"{rep['date']}, Blender {rep['blender']}, {rep['machine']}, {rep['resolution'][0]}x{rep['resolution'][1]} "
         "pixels.", ""]
    if rep["issues"]:
        L += ["**Not a faithful comparison.** Lightcuts does not render these parts of the scene as Cycles does:", ""]
        L += [f"- {i}" for i in rep["issues"]] + [""]
    else:
        L += ["Faithful: every material and light of the scene is one Lightcuts renders as Cycles does.", ""]
    L += ["## Settings", "", rep["settings_text"], "", f"Perceptual metric: {rep['flip']}.", ""]
    if rep.get("lightcuts_simulated"):
        L += ["What the Lightcuts render simulated: "
              + "; ".join(f"{k}: {v}" for k, v in rep["lightcuts_simulated"].items()) + ".", ""]
    metric_rows = [["Lightcuts", f"{lc['wall_seconds']:.2f}", _fmt(lc["shadow_rays_per_pixel"], ".1f"),
                    *_metric_cells(lc["metrics"])]]
    if eq:
        metric_rows.append([f"Cycles {eq['samples']} spp (equal time)", f"{eq['wall_seconds']:.2f}", "-",
                            *_metric_cells(eq["metrics"])])
    L += ["## Against the Cycles reference", "",
          f"Reference: Cycles {ref['samples']} samples/pixel, seed {ref['seed']}, {ref['wall_seconds']:.1f} s"
          + (f"; its own noise is about RMSE {ref['estimated_noise_rmse']:.3g} (estimated from the equal-time "
             "render's error)" if ref.get("estimated_noise_rmse") else "") + ".", "",
          markdown_table(["render", "wall s", "shadow rays/px", "RMSE", "RMSE/mean", "mean error",
                          "mean abs error/mean", "p99 rel. error", "FLIP", "mean within 1%"], metric_rows), ""]
    if eq:
        L += [f"Equal time: Lightcuts took {lc['wall_seconds']:.2f} s; Cycles with {eq['samples']} samples took "
              f"{eq['wall_seconds']:.2f} s ({eq['renders_to_match']} render(s) to match; fit "
              f"{eq['cycles_seconds_fit']['constant']:.2f} s + {eq['cycles_seconds_fit']['per_sample'] * 1000:.1f} ms"
              f"/sample). {eq['note']}".rstrip() + f" Closer to the reference: {_closer(lc['metrics'], eq['metrics'])}.",
              ""]
    L += ["## Images", "", "| Cycles reference | Lightcuts | " + ("Cycles equal time |" if eq else ""),
          "|---|---|" + ("---|" if eq else ""),
          f"| {img.format('cycles_reference.png', w)} | {img.format('lightcuts.png', w)} | "
          + (f"{img.format('cycles_equal_time.png', w)} |" if eq else ""),
          "| | difference | " + ("difference |" if eq else ""),
          f"| | {img.format('diff_lightcuts.png', w)} | "
          + (f"{img.format('diff_cycles_equal_time.png', w)} |" if eq else ""),
          "| | difference x16 | " + ("difference x16 |" if eq else ""),
          f"| | {img.format('diff_lightcuts_x16.png', w)} | "
          + (f"{img.format('diff_cycles_equal_time_x16.png', w)} |" if eq else "")]
    if rep["flip"].startswith("HDR"):
        L += ["| | FLIP | " + ("FLIP |" if eq else ""),
              f"| | {img.format('flip_lightcuts.png', w)} | "
              + (f"{img.format('flip_cycles_equal_time.png', w)} |" if eq else "")]
    L += [""]
    if lc.get("shadow_rays_max_per_pixel") is not None:
        L += ["Shadow rays per pixel (Lightcuts), black = 0, pale yellow = "
              f"{lc['shadow_rays_max_per_pixel']:.0f}, mean {lc['shadow_rays_per_pixel']:.1f}:", "",
              img.format("shadow_rays.png", w), "", img.format("shadow_rays_scale.png", w), ""]
    if rep.get("sweep"):
        L += ["## Sweep: error against time", ""]
        if str(rep.get("chart", "")).endswith(".png"):
            L += ["![error against time](sweep.png)", ""]
        else:
            L += [f"Chart {rep.get('chart')}.", ""]
        rows = [[r["engine"], _fmt(r["error_ratio"]), _fmt(r["samples"]), f"{r['wall_seconds']:.2f}",
                 _fmt(r["shadow_rays_per_pixel"], ".1f"), *_metric_cells(r)] for r in rep["sweep"]]
        L += [markdown_table(["engine", "error ratio", "samples", "wall s", "shadow rays/px", "RMSE", "RMSE/mean",
                              "mean error", "mean abs error/mean", "p99 rel. error", "FLIP", "mean within 1%"], rows),
              ""]
    L += ["Files: `*.exr` are the renders (linear, 32-bit float), `report.json` every figure.", ""]
    return "\n".join(L)


def _metric_cells(m):
    return [_fmt(m["rmse"]), _fmt(m["relative_rmse"], ".4f"), _pct(m["relative_mean_error"]),
            _fmt(m["relative_mean_abs_error"], ".4f"), _fmt(m["p99_relative_error"], ".4f"), _fmt(m["flip"], ".4f"),
            "yes" if m["mean_matches"] else "**no**"]


def write_summary(reports, out_dir, readme=None):
    """The table and chart of several scenes (README section); with `readme`, replace the
    text between the compare markers in that file."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = markdown_table(SUMMARY_HEADER, [summary_row(r) for r in reports.values()])
    chart = plot_sweep(reports, out_dir / "compare_cycles.png") if any(r.get("sweep") for r in reports.values()) \
        else "skipped: no sweep"
    first = next(iter(reports.values()))
    text = (f"Measured {first['date']} on {first['machine']}, Blender {first['blender']}.\n\n{table}\n")
    (out_dir / "compare_cycles.md").write_text(text)
    (out_dir / "compare_cycles.json").write_text(json.dumps(reports, indent=2, default=_json_default))
    if readme:
        p = pathlib.Path(readme)
        src = p.read_text()
        a, b = "<!-- compare-cycles:begin -->", "<!-- compare-cycles:end -->"
        if a in src and b in src:
            head, rest = src.split(a, 1)
            _, tail = rest.split(b, 1)
            p.write_text(head + a + "\n" + text + b + tail)
    return table, chart


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _floats(s):
    return tuple(float(x) for x in s.split(",") if x)


def _ints(s):
    return tuple(int(x) for x in s.split(",") if x)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m lightcuts_addon.compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("blends", nargs="+", help=".blend file(s)")
    ap.add_argument("--out", help="output folder (default out/compare/<scene>/)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--reference-samples", type=int, default=1024, help="Cycles reference samples (default 1024)")
    g.add_argument("--reference-seconds", type=float, default=0.0, help="Cycles reference time budget instead")
    ap.add_argument("--no-equal-time", action="store_true", help="skip Cycles at Lightcuts' wall time")
    ap.add_argument("--sweep", action="store_true", help="error against time for both engines, with a chart")
    ap.add_argument("--sweep-ratios", type=_floats, default=Options.sweep_ratios)
    ap.add_argument("--sweep-samples", type=_ints, default=Options.sweep_samples)
    ap.add_argument("--percent", type=int, default=0, help="resolution percentage (default: the scene's)")
    ap.add_argument("--summary", help="with several scenes: write compare_cycles.{md,png,json} to this folder")
    ap.add_argument("--readme", help="with --summary: replace the table between the markers in this file")
    ap.add_argument("--zip", help="extension zip to install (default: the newest in dist/)")
    return ap.parse_args(argv)


def main(argv=None):
    """Entry point once bpy runs with the extension installed (this module is then the
    installed copy, bl_ext.user_default.lightcuts.compare)."""
    import bpy
    a = parse_args(sys.argv[1:] if argv is None else argv)
    reports = {}
    for blend in a.blends:
        blend = pathlib.Path(blend).resolve()
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        scene = bpy.context.scene
        out = pathlib.Path(a.out) / blend.stem if a.out and len(a.blends) > 1 else \
            pathlib.Path(a.out or pathlib.Path("out") / "compare" / blend.stem)
        opts = Options(out_dir=str(out), reference_samples=a.reference_samples,
                       reference_seconds=a.reference_seconds, equal_time=not a.no_equal_time, sweep=a.sweep,
                       sweep_ratios=a.sweep_ratios, sweep_samples=a.sweep_samples, percent=a.percent)
        rep = compare(scene, opts)
        reports[rep["scene"]] = rep
        print(markdown_table(SUMMARY_HEADER, [summary_row(rep)]), flush=True)
    if a.summary:
        table, chart = write_summary(reports, a.summary, a.readme)
        print(f"summary: {pathlib.Path(a.summary) / 'compare_cycles.md'}; chart: {chart}")
    return reports


def _bootstrap(argv):
    """`python -m lightcuts_addon.compare`: run bpy with a private user directory, install the
    built extension from dist/ as a user would, and run the installed copy of this module."""
    if "BLENDER_USER_RESOURCES" not in os.environ and os.environ.get("LIGHTCUTS_COMPARE_CHILD") != "1":
        # The package's __init__ has imported bpy already, which reads the variable at start-up:
        # start again with it set (no extension lands in the user's own Blender folders).
        env = dict(os.environ, BLENDER_USER_RESOURCES=tempfile.mkdtemp(prefix="lightcuts-user-"),
                   LIGHTCUTS_COMPARE_CHILD="1")
        os.execve(sys.executable, [sys.executable, "-m", "lightcuts_addon.compare", *argv], env)
    import importlib
    import bpy
    a = parse_args(argv)
    root = pathlib.Path(__file__).resolve().parent.parent
    if a.zip:
        zip_path = pathlib.Path(a.zip).resolve()
    else:
        zips = sorted((root / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
        if not zips:
            raise SystemExit("no extension zip in dist/: run `make extension`")
        zip_path = zips[-1]
    module = "bl_ext.user_default.lightcuts"
    if module not in sys.modules:
        r = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                     enable_on_install=True)
        if r != {'FINISHED'}:
            raise SystemExit(f"installing {zip_path} failed: {r}")
    if not hasattr(bpy.types.Scene, "lightcuts"):
        bpy.ops.preferences.addon_enable(module=module)
    print(f"[compare] extension {zip_path.name} installed into {os.environ.get('BLENDER_USER_RESOURCES')}",
          flush=True)
    importlib.import_module(module + ".compare").main(argv)


if __name__ == "__main__":
    _bootstrap(sys.argv[1:])
