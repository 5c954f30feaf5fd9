"""The test farm's scenes, saved by the farm's own Blender (Blender 4.x cannot open files saved by 5.x):

    blender -b --python farm/farm_scenes.py -- --out DIR

runs sample_blends/make_scenes.py's `animated` and `cornell_box` and saves, in DIR:

- animated.blend    frames 1-10, LIGHTCUTS, 96x64 (the frames jobs);
- heavy.blend       the same animation at 288x192 and 49 samples per pixel (~4.5 s): a task that lasts
                    long enough to kill its Worker in the middle of the render;
- still.blend       cornell_box, RECONSTRUCTION at 20 samples, 192x192 (the tiled still): the engine's
                    tiles shrink from tile_size 64 to 57 pixels at 20 samples, the farm tiles follow;
- nocam.blend       animated without a camera (Blender itself refuses to render);
- pano.blend        animated with a panoramic camera (Lightcuts refuses: perspective or orthographic only).

and prints `FARM_SCENES {json}` with each file's scene name, resolution and tile size.
"""
import json
import pathlib
import sys

import bpy

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "sample_blends"))
import make_scenes  # noqa: E402  (imports blender_env: the extension must be installed)


def save(scene, path):
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
    r = scene.render
    return dict(path=str(path), scene=scene.name, frame_start=scene.frame_start, frame_end=scene.frame_end,
                resolution=[r.resolution_x * r.resolution_percentage // 100,
                            r.resolution_y * r.resolution_percentage // 100],
                integrator=scene.lightcuts.integrator, samples=scene.lightcuts.samples,
                tile_size=scene.lightcuts.tile_size, camera=scene.camera.data.type if scene.camera else None)


def main(argv):
    out = pathlib.Path(argv[argv.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    info = {}
    sc = make_scenes.animated()
    info["animated"] = save(sc, out / "animated.blend")
    sc.render.resolution_percentage = 300
    sc.lightcuts.samples = 49
    info["heavy"] = save(sc, out / "heavy.blend")
    sc.render.resolution_percentage = 100
    sc.lightcuts.samples = 1
    sc.camera.data.type = 'PANO'
    info["pano"] = save(sc, out / "pano.blend")
    cams = [ob for ob in sc.objects if ob.type == 'CAMERA']
    for ob in cams:
        bpy.data.objects.remove(ob)
    sc.camera = None
    info["nocam"] = save(sc, out / "nocam.blend")
    sc = make_scenes.cornell_box()
    sc.render.resolution_percentage = 75
    sc.lightcuts.integrator = 'RECONSTRUCTION'
    sc.lightcuts.samples = 20
    sc.lightcuts.adaptive_threshold = 0.0  # every pixel its 20 samples, as the tiles were sized for
    info["still"] = save(sc, out / "still.blend")
    print("FARM_SCENES " + json.dumps(info), flush=True)


main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
