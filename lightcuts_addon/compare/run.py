"""One comparison of a scene: the Cycles reference, Lightcuts, Cycles at equal time, an
optional sweep of both engines, metrics and images; writes the artefacts and the report."""
import json
import math
import os
import pathlib
import shutil
import tempfile
import time
from dataclasses import dataclass

from .cycles import CyclesTiming, SceneState, render_cycles, render_lightcuts, scene_issues, world_for_cycles
from .images import colour_bar, difference_image, false_colour, write_png
from .metrics import flip_available, flip_hdr, image_metrics
from .report import CYCLES_SETTINGS_TEXT, json_default, markdown_report, plot_sweep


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


def print_progress(frac, msg):
    print(f"[compare {100 * frac:5.1f}%] {msg}", flush=True)


def _timestamp():
    return time.strftime("%Y-%m-%d %H:%M:%S")


def compare(scene, opts, progress=print_progress):
    """Run the comparison on `scene` (its camera and resolution) and write every artefact to
    opts.out_dir. Returns the report dict (also written as report.json). The scene's settings
    are restored afterwards."""
    steps = compare_steps(scene, opts, progress)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def compare_steps(scene, opts, progress=print_progress):
    """The comparison as a generator: it yields (fraction done, message) before each render,
    so that a caller (the modal operator) can give Blender's UI back between renders, and
    cancel by closing it (the scene's settings are restored and the temporary files removed
    either way). Its return value (StopIteration.value) is the report dict."""
    work = pathlib.Path(tempfile.mkdtemp(prefix="lc-compare-"))
    try:
        return (yield from _compare(scene, opts, progress, work))
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _compare(scene, opts, progress, work):
    import bpy
    out = pathlib.Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = pathlib.Path(bpy.data.filepath).stem or scene.name
    # Steps for the progress fraction: warm-up, probe, reference, lightcuts, equal time (x2), sweep.
    n_sweep = (len(opts.sweep_ratios) + len(opts.sweep_samples)) if opts.sweep else 0
    total = 5 + (2 if opts.equal_time else 0) + n_sweep
    step = [0]

    def tick(msg):
        frac = min(step[0] / total, 1.0)
        progress(frac, msg)
        step[0] += 1
        yield frac, msg

    with SceneState(scene):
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
        yield from tick(f"{name}: warm-up renders at {res[0]}x{res[1]}")
        _, warm_stats, _ = render_lightcuts(scene, work / "warm_lc.exr")
        world, world_issue = world_for_cycles(scene, warm_stats)
        if world_issue:
            issues.append(world_issue)
        # Cycles gets the diffuse bounces Lightcuts simulated as VPLs (0: direct light only).
        bounces = int(warm_stats.get("indirect_bounces") or 0)
        render_cycles(scene, 1, opts.cycles_seed, work / "warm.exr", world=world, bounces=bounces)
        yield from tick("Cycles timing probes (1 and 4 samples)")
        for spp in (1, 4):
            timing.add(spp, render_cycles(scene, spp, opts.cycles_seed, work / "probe.exr", world=world,
                                          bounces=bounces)[1])

        ref_samples = int(opts.reference_samples)
        if opts.reference_seconds and opts.reference_seconds > 0:
            ref_samples = timing.samples_for(opts.reference_seconds, lo=16)
        yield from tick(f"Cycles reference: {ref_samples} samples")
        ref, ref_wall = render_cycles(scene, ref_samples, opts.reference_seed, out / "cycles_reference.exr",
                                      out / "cycles_reference.png", world, bounces=bounces)
        timing.add(ref_samples, ref_wall)

        yield from tick(f"Lightcuts: {lc_settings['integrator'].lower()}, error ratio {lc_settings['error_ratio']:g}")
        lc_passes, lc_stats, lc_wall = render_lightcuts(scene, out / "lightcuts.exr", out / "lightcuts.png")
        lc = lc_passes["Combined"][..., :3]
        issues += [w for w in lc_stats.get("warnings", []) if w not in issues]

        yield from tick("metrics and images")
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
            yield from tick(f"Cycles at Lightcuts' wall time {lc_wall:.2f} s: {n} samples")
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
                yield from tick(f"  {n} samples took {eq_wall:.2f} s; again with {n2} samples")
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
            sweep = yield from _sweep(scene, opts, ref, ref_samples, work, with_flip, tick, world, bounces)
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
                         f"bounces {bounces}, glossy, transmission and volume 0; transparent as in the scene)"
                         if bounces else "direct light only (max, diffuse, glossy, transmission and volume bounces 0; "
                                         "transparent as in the scene)"),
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
    (out / "report.json").write_text(json.dumps(report, indent=2, default=json_default))
    (out / "report.md").write_text(markdown_report(report))
    progress(1.0, f"done: {out / 'report.md'}")
    return report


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
        yield from tick(f"sweep: Lightcuts error ratio {r:g}")
        passes, st, wall = render_lightcuts(scene, work / "sweep_lc.exr", integrator='LIGHTCUTS', error_ratio=r)
        m = image_metrics(passes["Combined"][..., :3], ref, with_flip)
        rows.append(dict(engine="lightcuts", error_ratio=r, samples=None, wall_seconds=wall,
                         shadow_rays_per_pixel=st.get("shadow_rays_per_pixel"), **m))
    for n in opts.sweep_samples:
        if n * 4 > ref_samples:  # the error against the reference would be mostly the reference's own noise
            continue
        yield from tick(f"sweep: Cycles {n} samples")
        img, wall = render_cycles(scene, n, opts.cycles_seed, work / "sweep_cy.exr", world=world, bounces=bounces)
        m = image_metrics(img, ref, with_flip)
        rows.append(dict(engine="cycles", error_ratio=None, samples=n, wall_seconds=wall,
                         shadow_rays_per_pixel=None, **m))
    return rows
