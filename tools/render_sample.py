"""Render a .blend with the installed Lightcuts extension; write a multilayer EXR, a PNG
(through the scene's view transform) and the render statistics as JSON.

usage: python tools/render_sample.py SCENE.blend OUT_DIR [--integrator NAME] [--percent N] [--samples N]
"""
import argparse
import json
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import blender_env  # noqa: E402
import bpy  # noqa: E402


def render(blend, out_dir, integrator=None, percent=None, samples=None):
    addon = blender_env.install_extension()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    sc = bpy.context.scene
    sc.render.engine = 'LIGHTCUTS'
    if integrator:
        sc.lightcuts.integrator = integrator
    if percent:
        sc.render.resolution_percentage = percent
    if samples:
        sc.lightcuts.samples = samples
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = out_dir / pathlib.Path(blend).stem
    blender_env.compat.set_file_format(sc.render.image_settings, 'OPEN_EXR_MULTILAYER')
    sc.render.filepath = str(stem) + ".exr"
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    wall = time.perf_counter() - t0
    blender_env.compat.set_file_format(sc.render.image_settings, 'PNG')
    bpy.data.images['Render Result'].save_render(str(stem) + ".png", scene=sc)
    stats = dict(addon.engine.LAST_STATS, wall_seconds=wall, blend=str(blend))
    (pathlib.Path(str(stem) + "_stats.json")).write_text(json.dumps(stats, indent=2))
    n, kind = (stats["emitters"], "emitter") if stats.get("emitters") else (stats["point_lights"], "point light")
    lights = f"{n} {kind}{'s' if n != 1 else ''}"
    print(f"{pathlib.Path(blend).name}: {stats['integrator']} {stats['resolution']} in {wall:.2f} s, "
          f"{lights}, {stats['shadow_rays_per_pixel']:.1f} shadow rays/pixel, "
          f"{stats['shadow_rays_per_second'] / 1e6:.2f} M rays/s -> {stem}.exr, {stem}.png")
    return stats


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("blend")
    ap.add_argument("out_dir")
    ap.add_argument("--integrator", choices=["STOCHASTIC", "LIGHTCUTS", "RECONSTRUCTION", "REFERENCE",
                                             "POINTS_REFERENCE"])
    ap.add_argument("--percent", type=int)
    ap.add_argument("--samples", type=int)
    a = ap.parse_args()
    render(a.blend, a.out_dir, a.integrator, a.percent, a.samples)
    blender_env.shutdown()
