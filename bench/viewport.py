"""Viewport timings without a window (the bpy module): the same sync and render thread as Rendered
shading, through the scene camera at a viewport-sized region. Per sample scene: time to the first
(coarse) image and to the final image from the first sync, and the latency from moving a light to
the first image of the new state (median over several moves, each abandoning the previous one's
refinement, as a drag does), split into Blender's depsgraph evaluation and our part.

No GPU here: "image" means published by the render thread; drawing it costs a few ms more in a
real window (`make test-viewport` measures that path, under Xvfb and software OpenGL).

usage: .venv/bin/python bench/viewport.py [--size 640x480] [--moves 5] [--first-only] [scenes...]
Writes bench/results/viewport.csv (viewport_first.csv with --first-only: no final images).
"""
import argparse
import csv
import statistics
import threading
import time
from types import SimpleNamespace

from common import RESULTS, addon, blender_env, bpy, open_scene

#: The light each scene moves (as tools/viewport_run.py) and by how much.
LIGHTS = {"cornell_box": ("AreaLight", (0.45, 0.25, -0.3)), "spot_and_sun": ("Bulb", (1.6, 0.8, -0.6)),
          "many_lights": ("P03440", (0.0, 1.5, 1.0)), "sun_sky": ("Sun", None), "hdri_objects": (None, None)}


def wait(ev, cond, timeout=1800):
    t0 = time.perf_counter()
    while not cond():
        ev.wait(1.0)
        ev.clear()
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError("no image")


def bench_scene(lc, name, w, h, moves, first_only=False):
    sc = open_scene(name)
    sc.render.resolution_x, sc.render.resolution_y = w, h
    seen = []

    @bpy.app.handlers.persistent
    def record(scene, depsgraph):
        seen.extend(SimpleNamespace(id=u.id, is_updated_transform=u.is_updated_transform,
                                    is_updated_geometry=u.is_updated_geometry,
                                    is_updated_shading=u.is_updated_shading) for u in depsgraph.updates)

    bpy.app.handlers.depsgraph_update_post.append(record)
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    cam = sc.camera.evaluated_get(dg)
    view = lc.viewport.session.View(tuple(map(tuple, cam.matrix_world.inverted())),
                                    tuple(map(tuple, cam.calc_matrix_camera(dg, x=w, y=h))), w, h)
    ev = threading.Event()
    session = lc.viewport.session.Session(ev.set)
    sync = lc.viewport.sync.SceneSync()
    row = {"scene": name, "size": f"{w}x{h}"}
    try:
        t0 = time.perf_counter()
        sync.full(dg)
        row["sync_s"] = time.perf_counter() - t0
        session.post(snapshot=sync.snapshot(), view=view)
        t = session.timings[session.generation]
        wait(ev, lambda: t.first_image is not None)
        row["first_image_s"] = t.first_image - t0
        row["world"] = "cached bake" if sync.world.cached else sync.world.kind.lower()
        if sync.world_job is not None:
            # As the viewport does: the in-process stand-in first, Cycles' bake on a thread of its own.
            job = sync.world_job
            baker = threading.Thread(target=job.run)
            baker.start()
            baker.join()
            sync.world_baked(job, sync.world_from_bake(job))
            session.post(snapshot=sync.snapshot(), what="world baked")
            row["world"] = f"stand-in, baked after {time.perf_counter() - t0:.1f} s"
            t = session.timings[session.generation]
        if not first_only:
            wait(ev, lambda: t.final_image is not None)
            row["final_s"] = t.final_image - t0
        row["lights"] = session.renderer.light_count
        row["levels"] = " ".join(f"{ps}x:{s:.2f}" for _lvl, ps, s, _c in t.levels)
        light, delta = LIGHTS.get(name, (None, None))
        ob = bpy.data.objects.get(light) if light else None
        if ob is not None:
            latencies, ours, depsgraph = [], [], []
            for i in range(moves):
                seen.clear()
                t_move = time.perf_counter()
                if delta is None:
                    ob.rotation_euler.z += 0.15
                else:
                    ob.location.x += delta[0] * (-1) ** i
                    ob.location.y += delta[1] * (-1) ** i
                    ob.location.z += delta[2] * (-1) ** i
                bpy.context.view_layer.update()  # Blender's own evaluation of the edit
                t_eval = time.perf_counter()
                sync.update(dg, list(seen))
                session.post(snapshot=sync.snapshot(), what="light")
                t = session.timings[session.generation]
                wait(ev, lambda t=t: t.first_image is not None)
                latencies.append(t.first_image - t_move)
                ours.append(t.first_image - t_eval)
                depsgraph.append(t_eval - t_move)
            row["light_move_s"] = statistics.median(latencies)
            row["light_move_ours_s"] = statistics.median(ours)
            row["light_move_depsgraph_s"] = statistics.median(depsgraph)
            row["light_move_max_s"] = max(latencies)
            if not first_only:
                wait(ev, lambda: t.final_image is not None)
                row["light_move_final_s"] = t.final_image - t_move
            row["rebuilds"] = " ".join(f"{k}={v}" for k, v in session.rebuilds.items())
    finally:
        session.close()
        bpy.app.handlers.depsgraph_update_post.remove(record)
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="*", default=["cornell_box", "spot_and_sun", "many_lights", "hdri_objects",
                                                  "sun_sky"])
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--moves", type=int, default=5)
    ap.add_argument("--first-only", action="store_true",
                    help="time the first images only (no wait for the final level); writes viewport_first.csv")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    lc = addon()
    rows = []
    for name in a.scenes:
        r = bench_scene(lc, name, w, h, a.moves, a.first_only)
        rows.append(r)
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()), flush=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / ("viewport_first.csv" if a.first_only else "viewport.csv"), "w", newline="") as f:
        wr = csv.DictWriter(f, keys)
        wr.writeheader()
        wr.writerows(rows)
    blender_env.shutdown()


if __name__ == "__main__":
    main()
