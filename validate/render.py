"""One render of one validation scene, in its own process (so that a crash is one failed
entry of the report, not the end of the suite): the extension is installed as a user installs
it, the .blend opened, Cycles or Lightcuts set up with the project's comparison code
(lightcuts_addon.compare.cycles), and the render written as a multilayer EXR plus a JSON of its figures.

    python validate/render.py BLEND ENGINE OUT.exr OUT.json [--samples N] [--seed S] [--world keep|off]
                              [--filter point|box]

ENGINE: cycles (direct light, compare's settings; --filter: the pixel centre, the truth of the
1-sample renders, or the pixel's area, the truth of the defaults), reference or lightcuts (the
scene's Lightcuts settings with only the integrator chosen, one sample per pixel at the pixel
centre; --set NAME=VALUE overrides one), or default (the scene's Lightcuts settings as they are:
the add-on's defaults, Stochastic lightcuts with 128 samples and adaptive sampling, what a user
gets). *reference* is POINTS_REFERENCE (every point light of the 2005 integrators, one shadow ray
each), the integrator the suite was built to judge.
"""
import argparse
import importlib
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import blender_env  # noqa: E402
import bpy  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("blend")
    ap.add_argument("engine", choices=["cycles", "reference", "lightcuts", "default"])
    ap.add_argument("exr")
    ap.add_argument("json")
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--world", choices=["keep", "off"], default="off",
                    help="Cycles: keep the scene's world (Lightcuts simulates it) or render without")
    ap.add_argument("--filter", choices=["point", "box"], default="point",
                    help="Cycles: point samples at the pixel centres or a 1-pixel box")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="Lightcuts: override one scene.lightcuts setting (diagnosis; the suite uses none)")
    a = ap.parse_args()

    addon = blender_env.install_extension()
    compare = importlib.import_module(addon.__name__ + ".compare.cycles")  # the installed copy
    bpy.ops.wm.open_mainfile(filepath=str(pathlib.Path(a.blend).resolve()))
    scene = bpy.context.scene
    t0 = time.perf_counter()
    if a.engine == "cycles":
        world = scene.world if a.world == "keep" else None
        _, wall = compare.render_cycles(scene, a.samples, a.seed, a.exr, world=world, bounces=0,
                                        pixel_filter=a.filter.upper())
        info = {"engine": "cycles", "samples": a.samples, "seed": a.seed, "world": a.world, "filter": a.filter}
    else:
        # One sample at the pixel centre against point-filtered Cycles (see the module doc); the
        # defaults as they are.
        overrides = {} if a.engine == "default" else {"samples": 1, "adaptive_threshold": 0.0}
        for item in a.set:
            key, value = item.split("=", 1)
            current = getattr(scene.lightcuts, key)
            overrides[key] = value.lower() in ("1", "true", "on") if isinstance(current, bool) else type(current)(value)
        if a.engine != "default":
            overrides["integrator"] = {"reference": "POINTS_REFERENCE"}.get(a.engine, a.engine.upper())
        # Direct light, as Cycles is asked for above: the imported scenes keep Blender's default
        # Light Paths (4 diffuse bounces), which Lightcuts would simulate as VPLs.
        compare.set_light_paths(scene, 0)
        _, stats, wall = compare.render_lightcuts(scene, a.exr, **overrides)
        info = {"engine": a.engine, **stats,
                "settings": {k: getattr(scene.lightcuts, k) for k in scene.lightcuts.bl_rna.properties.keys()
                             if k != "rna_type"}}
    info["scene"] = {k: (v if isinstance(v, (int, float, str)) else str(v)) for k, v in scene.items()
                     if k.startswith("validate_")}
    info.update(wall_seconds=wall, process_seconds=time.perf_counter() - t0,
                resolution=[scene.render.resolution_x, scene.render.resolution_y],
                blender=bpy.app.version_string)
    pathlib.Path(a.json).write_text(json.dumps(info, indent=2, default=str))
    print(f"{pathlib.Path(a.blend).stem}: {a.engine} in {wall:.1f} s -> {a.exr}", flush=True)
    blender_env.shutdown()


if __name__ == "__main__":
    main()
