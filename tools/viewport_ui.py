"""The viewport test's startup script: runs inside a real Blender with a real window (Xvfb, Mesa's
llvmpipe), driven by a timer so that Blender's own event loop draws between the steps, as it does
for a user. Started by tools/viewport_run.py:

    blender -p 0 0 W H FIRST.blend --python tools/viewport_ui.py -- SPEC.json

For each scene of the spec: the 3D viewport full-screen (no header, overlays or gizmos), looking
along the scene camera; Rendered shading switched on; wait until the image is refined (and a
world baked); screenshot of the X framebuffer (xwd); a light moved; wait; screenshot; then the
final renders (F12, Lightcuts) of both states through a camera built from the region's own view
and window matrices, as PNG through the scene's view transform. Then Material Preview (EEVEE)
once, and thumbnails of a material, a light and a world. Writes SPEC's `out`/ui.json with the
geometry of every screenshot and the timings the viewport recorded, then quits.
"""
import faulthandler
import json
import os
import subprocess
import sys
import time
import traceback

import bpy
from mathutils import Vector

faulthandler.enable(all_threads=True)  # a crash prints every thread's Python stack to the log
SPEC = json.load(open(sys.argv[sys.argv.index("--") + 1]))
OUT = SPEC["out"]
RESULT = {"blender": bpy.app.version_string, "scenes": [], "thumbnails": {}, "errors": []}
MODULE = "bl_ext.user_default.lightcuts"


def log(*a):
    print("VIEWPORT-UI", *a, flush=True)


def vp():
    return sys.modules[MODULE + ".viewport"]


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == 'VIEW_3D'), key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == 'WINDOW')
    return win, area, region, area.spaces.active


def geometry():
    win, area, region, _ = view3d()
    return {"window": [win.x, win.y, win.width, win.height], "region": [region.x, region.y, region.width,
                                                                       region.height]}


def screenshot(name):
    path = os.path.join(OUT, name + ".xwd")
    subprocess.run(["xwd", "-root", "-silent", "-out", path], check=True)
    return dict(geometry(), file=name + ".xwd")


def wait(cond, timeout, what):
    """Generator: yields to Blender's event loop until `cond()` is true."""
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError(f"{what}: not within {timeout} s")
        yield 0.05


def refined():
    st = vp().status()
    if not st or st["error"]:
        if st and st["error"]:
            raise RuntimeError(f"viewport error: {st['error']}")
        return False
    t = st["timings"].get(st["generation"])
    return (st["frame"] is not None and st["frame"]["final"] and st["frame"]["generation"] == st["generation"]
            and not st["world_baking"] and t is not None and t["final_drawn"] is not None)


def generation_after(t):
    """The first change posted after perf_counter time `t`, and its timing."""
    st = vp().status()
    later = sorted((g, x) for g, x in st["timings"].items() if x["posted"] >= t)
    return later[0] if later else (None, None)


def setup_ui():
    win, area, region, space = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.screen.screen_full_area(use_hide_panels=True)
    win, area, region, space = view3d()
    space.overlay.show_overlays = False
    space.show_gizmo = False
    space.shading.type = 'SOLID'


def look_through_camera(scene):
    """A free perspective view from the scene camera (not the camera view: the region is the image)."""
    win, area, region, space = view3d()
    cam = scene.camera
    r3d = space.region_3d
    r3d.view_perspective = 'PERSP'
    r3d.view_matrix = cam.matrix_world.inverted()
    space.lens = cam.data.lens
    space.clip_start, space.clip_end = cam.data.clip_start, cam.data.clip_end


def view_camera(scene):
    """A camera object whose F12 render traces the region's rays (from its view and window matrices)."""
    win, area, region, space = view3d()
    r3d = space.region_3d
    P = r3d.window_matrix
    if abs(P[0][2]) > 1e-6 or abs(P[1][2]) > 1e-6 or abs(P[3][3]) > 1e-6:
        raise RuntimeError("the test expects a centred perspective view")
    data = bpy.data.cameras.get("LC_ViewCam") or bpy.data.cameras.new("LC_ViewCam")
    data.type = 'PERSP'
    data.sensor_fit = 'HORIZONTAL'
    data.sensor_width = 36.0
    data.lens = P[0][0] * data.sensor_width / 2.0
    data.shift_x = data.shift_y = 0.0
    data.clip_start = P[2][3] / (P[2][2] - 1.0)
    data.clip_end = P[2][3] / (P[2][2] + 1.0)
    ob = bpy.data.objects.get("LC_ViewCam") or bpy.data.objects.new("LC_ViewCam", data)
    if ob.name not in scene.collection.objects:
        scene.collection.objects.link(ob)
    ob.matrix_world = r3d.view_matrix.inverted()
    scene.camera = ob
    ps = int(scene.render.preview_pixel_size) if scene.render.preview_pixel_size != 'AUTO' else 1
    scene.render.resolution_x, scene.render.resolution_y = -(-region.width // ps), -(-region.height // ps)
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.use_border = False
    return ob


def final_render(scene, name):
    view_camera(scene)
    scene.render.engine = 'LIGHTCUTS'
    s = scene.render.image_settings
    s.file_format = 'PNG'
    s.color_mode = 'RGBA'
    s.color_depth = '8'
    scene.render.filepath = os.path.join(OUT, name + ".png")
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return {"file": name + ".png", "seconds": time.perf_counter() - t0}


def set_shading(kind):
    win, area, region, space = view3d()
    space.shading.type = kind


def scene_steps(item):
    name = item["name"]
    log("scene", name)
    bpy.ops.wm.open_mainfile(filepath=item["blend"], load_ui=False)
    yield 1.0
    scene = bpy.context.scene
    scene.render.engine = 'LIGHTCUTS'
    scene.render.dither_intensity = 0.0  # the screenshots and the PNG renders compare pixel for pixel
    for k, v in item.get("settings", {}).items():
        setattr(scene.lightcuts, k, v)
    scene.render.preview_pixel_size = str(item.get("pixel_size", 1))  # Viewport > Pixel Size
    look_through_camera(scene)
    yield 0.5
    res = {"name": name, "settings": item.get("settings", {}), "pixel_size": item.get("pixel_size", 1)}
    t_on = time.perf_counter()
    set_shading('RENDERED')
    # This viewport's engine (a previous file's may not be freed yet), then its first image.
    yield from wait(lambda: vp().status() is not None and vp().status()["created"] >= t_on
                    and vp().status()["frame"] is not None, 120, "first image")
    yield from wait(refined, item.get("timeout", 600), f"{name}: refinement")
    t_done = time.perf_counter()
    st = vp().status()
    first = st["timings"][min(st["timings"])]
    res["first_image_s"] = first["first_drawn"] - t_on
    # Where the time to the first image goes: Blender starting the engine, the first sync (export),
    # the first view_draw posting the view, the render thread's first level, Blender drawing it.
    res["first_image_parts_s"] = {"engine_created": st["created"] - t_on,
                                  "first_sync": st["first_update"][1] - st["first_update"][0],
                                  "view_posted": first["posted"] - t_on,
                                  "image_ready": first["first_image"] - t_on, "drawn": first["first_drawn"] - t_on}
    res["final_s"] = st["timings"][st["generation"]]["final_drawn"] - t_on
    res["refined_wall_s"] = t_done - t_on
    res["first_sync_s"] = st["last_update_seconds"] if st["updates"] == 1 else None
    res["levels"] = st["timings"][st["generation"]]["levels"]
    res["world_baked_during_run"] = any(t["what"] == "world baked" for t in st["timings"].values())
    yield 0.3
    res["shot_before"] = screenshot(f"{name}_viewport_before")
    light = bpy.data.objects.get(item["light"]) if item.get("light") else None
    if light is not None:
        move, turn = Vector(item.get("move", (0, 0, 0))), Vector(item.get("rotate", (0, 0, 0)))
        t_move = time.perf_counter()
        light.location = light.location + move
        light.rotation_euler = Vector(light.rotation_euler) + turn
        yield from wait(lambda: generation_after(t_move)[1] is not None
                        and generation_after(t_move)[1]["first_drawn"] is not None, 120, f"{name}: update")
        gen, t = generation_after(t_move)
        res["light_move"] = {"light": light.name, "by": list(move), "turn": list(turn),
                             "image_ready_s": t["first_image"] - t_move,
                             "first_image_s": t["first_drawn"] - t_move,
                             "posted_s": t["posted"] - t_move, "what": t["what"]}
        yield from wait(refined, item.get("timeout", 600), f"{name}: refinement after the move")
        st = vp().status()
        res["light_move"]["final_s"] = st["timings"][st["generation"]]["final_drawn"] - t_move
        res["light_move"]["rebuilds"] = st["rebuilds"]
        res["light_move"]["work"] = st["work"]
        yield 0.3
        res["shot_after"] = screenshot(f"{name}_viewport_after")
    res["main_thread"] = vp().status()["main_thread"]
    if item.get("material_preview"):
        set_shading('MATERIAL')
        t0 = time.perf_counter()
        yield item.get("material_preview_wait", 30.0)
        res["material_preview"] = dict(screenshot(f"{name}_material_preview"), waited_s=time.perf_counter() - t0)
    set_shading('SOLID')
    yield 0.5
    res["viewports_alive_after_solid"] = len(vp().states())
    if item.get("compare", True):
        if light is not None:
            res["render_after"] = final_render(scene, f"{name}_final_after")
            light.location = light.location - move
            light.rotation_euler = Vector(light.rotation_euler) - turn
        res["render_before"] = final_render(scene, f"{name}_final_before")
    RESULT["scenes"].append(res)
    log("done", name, json.dumps({k: v for k, v in res.items() if k.endswith("_s")}))


def thumbnail(idb, name):
    eng = sys.modules[MODULE + ".engine"]
    before = dict(eng.LAST_STATS)
    t0 = time.perf_counter()
    with bpy.context.temp_override(id=idb):
        bpy.ops.ed.lib_id_generate_preview()

    def ready():
        p = idb.preview
        return p is not None and len(p.image_pixels_float) and max(p.image_pixels_float[:]) > 0 and \
            eng.LAST_STATS != before
    yield from wait(ready, 120, f"thumbnail {name}")
    p = idb.preview
    w, h = p.image_size
    img = bpy.data.images.new("thumb_" + name, w, h, alpha=True)
    img.pixels.foreach_set(p.image_pixels_float[:])
    img.filepath_raw = os.path.join(OUT, f"thumbnail_{name}.png")
    img.file_format = 'PNG'
    img.save()
    st = eng.LAST_STATS
    RESULT["thumbnails"][name] = {"file": f"thumbnail_{name}.png", "size": [w, h], "wall_s": time.perf_counter() - t0,
                                  "render_s": st.get("render_seconds"), "error_ratio": st.get("error_ratio"),
                                  "world": st.get("world"), "point_lights": st.get("point_lights")}


def thumbnail_steps(item):
    bpy.ops.wm.open_mainfile(filepath=item["blend"], load_ui=False)
    yield 1.0
    bpy.context.scene.render.engine = 'LIGHTCUTS'
    for kind, name in item["ids"]:
        idb = bpy.context.scene.world if kind == "worlds" and name is None else getattr(bpy.data, kind)[name]
        yield from thumbnail(idb, f"{kind}_{idb.name}")


def steps():
    setup_ui()
    yield 0.5
    import gpu
    RESULT["gpu"] = {"renderer": gpu.platform.renderer_get(), "version": gpu.platform.version_get()}
    RESULT["region"] = geometry()
    for item in SPEC["scenes"]:
        try:
            yield from scene_steps(item)
        except Exception as e:  # noqa: BLE001 (report and go on with the next scene)
            traceback.print_exc()
            RESULT["errors"].append(f"{item['name']}: {type(e).__name__}: {e}")
            set_shading('SOLID')
            yield 0.5
    for item in SPEC.get("thumbnails", []):
        try:
            yield from thumbnail_steps(item)
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            RESULT["errors"].append(f"thumbnails {item['blend']}: {type(e).__name__}: {e}")


_GEN = steps()


def tick():
    try:
        return next(_GEN)
    except StopIteration:
        pass
    except Exception as e:  # noqa: BLE001
        traceback.print_exc()
        RESULT["errors"].append(f"{type(e).__name__}: {e}")
    with open(os.path.join(OUT, "ui.json"), "w") as f:
        json.dump(RESULT, f, indent=1)
    bpy.ops.wm.quit_blender()
    return None


bpy.context.preferences.view.show_splash = False
bpy.app.timers.register(tick, first_interval=2.0, persistent=True)
